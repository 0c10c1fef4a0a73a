// Drives the `homer prompt` page in headless Chromium (Debian's /usr/bin/chromium) with
// playwright-core, as a person would: drag a box, click a point on the object, right-click a
// keep point and undo it, wait for the mask overlay after each change, press Propagate, wait
// for every view's mask thumbnail, press Save, press Remove and wait for before/after, take a
// screenshot. Started by
// tests/prompt_browser.rs, which checks the saved prompt file and the masks it produces.
//
// Usage: node prompt_page.js URL MARKS_JSON SCREENSHOT
//   MARKS_JSON: {"view": NAME, "box": [x0, y0, x1, y1], "point": [x, y], "keep": [x, y], "extra_clicks": N}
//   in the view's image coordinates (continuous pixels, as in the prompt file).
// Env: PLAYWRIGHT_CORE (the playwright-core folder), CHROMIUM (the browser binary).
// Prints one JSON line with what it saw (overlay latencies, mask counts) on stdout.
"use strict";

const { chromium } = require(process.env.PLAYWRIGHT_CORE);

const [url, marksJson, screenshot] = process.argv.slice(2);
const marks = JSON.parse(marksJson);
const TIMEOUT = 90000;

function fail(message) {
  console.error(`prompt_page.js: ${message}`);
  process.exit(1);
}

async function main() {
  const browser = await chromium.launch({
    executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
    headless: true,
    args: [
      "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
      "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-quic",
    ],
  });
  const result = { overlay_ms: [], errors: [] };
  try {
    const page = await browser.newPage({ viewport: { width: 1400, height: 1000 } });
    page.setDefaultTimeout(TIMEOUT);
    page.on("pageerror", (e) => result.errors.push(String(e)));
    page.on("console", (m) => { if (m.type() === "error") result.errors.push(m.text()); });
    // The segmenter's one-time work per view, as the server reports it.
    result.prepare = [];
    page.on("response", async (r) => {
      if (r.url().endsWith("/api/prepare")) result.prepare.push(await r.json().catch(() => null));
    });
    await page.goto(url);
    await page.waitForFunction(() => document.body.dataset.ready === "1" && document.body.dataset.view);
    if (marks.view) {
      const current = await page.evaluate(() => document.body.dataset.view);
      if (current !== marks.view) {
        await page.click(`.thumb[data-view="${marks.view}"]`);
        await page.waitForFunction((v) => document.body.dataset.view === v, marks.view);
      }
    }
    result.view = await page.evaluate(() => document.body.dataset.view);
    // Every view's thumbnail arrives (a lost request would leave one blank).
    await page.waitForFunction(() => {
      const imgs = [...document.querySelectorAll(".thumb img")];
      return imgs.length > 0 && imgs.every((i) => i.complete && i.naturalWidth > 0);
    }, null, { timeout: 20000 });
    result.view_thumbnails = await page.$$eval(".thumb img", (i) => i.length);
    const geometry = await page.$eval("#canvas", (c) => {
      const r = c.getBoundingClientRect();
      return { left: r.left, top: r.top, width: r.width, height: r.height, cw: c.width, ch: c.height };
    });
    result.canvas = geometry;
    const css = (p) => [geometry.left + (p[0] * geometry.width) / geometry.cw,
      geometry.top + (p[1] * geometry.height) / geometry.ch];

    // Waits until the overlay shows the latest change; returns the page's click-to-overlay time.
    const overlay = async () => {
      await page.waitForFunction(() => document.body.dataset.shown === document.body.dataset.change);
      return page.evaluate(() => window.homerLastOverlay);
    };
    const record = async (what) => {
      const o = await overlay();
      if (!o) fail(`no overlay after ${what}`);
      result.overlay_ms.push({ what, ms: o.ms, prepare_ms: o.timing.prepare_ms, segment_ms: o.timing.segment_ms, cached: o.timing.cached });
    };

    // 1. A box, dragged.
    const a = css([marks.box[0], marks.box[1]]), b = css([marks.box[2], marks.box[3]]);
    await page.mouse.move(a[0], a[1]);
    await page.mouse.down();
    await page.mouse.move((a[0] + b[0]) / 2, (a[1] + b[1]) / 2, { steps: 4 });
    await page.mouse.move(b[0], b[1], { steps: 4 });
    await page.mouse.up();
    await record("box");
    // 2. A point on the object.
    const p = css(marks.point);
    await page.mouse.click(p[0], p[1]);
    await record("point");
    // 3. Extra clicks for timing (each undone, so the saved file keeps one point).
    for (let i = 0; i < (marks.extra_clicks || 0); i++) {
      const e = css([marks.point[0] + ((i % 3) - 1) * 2, marks.point[1] + (Math.floor(i / 3) % 3 - 1) * 2]);
      await page.mouse.click(e[0], e[1]);
      await record(`extra point ${i + 1}`);
      await page.click("#undo");
      await overlay();
    }
    // 4. A keep point by right-click, then Undo: it must not be saved.
    const k = css(marks.keep);
    await page.mouse.click(k[0], k[1], { button: "right" });
    await overlay();
    result.keep_after_right_click = await page.evaluate(() => document.body.dataset.change);
    await page.click("#undo");
    await record("undo");

    result.overlay_pixels = await page.evaluate(() => {
      const c = document.getElementById("canvas");
      return c.width * c.height;
    });
    result.status_after_marks = await page.textContent("#status");

    // 5. Propagate: every view's mask thumbnail appears; flagged views are marked.
    await page.click("#propagate");
    await page.waitForFunction(() => document.body.dataset.propagation);
    await page.waitForFunction(() => {
      const imgs = [...document.querySelectorAll("#masks img")];
      return imgs.length > 0 && imgs.every((i) => i.complete && i.naturalWidth > 0);
    });
    result.mask_thumbnails = await page.$$eval("#masks .mask", (f) => f.length);
    result.flagged = await page.$$eval("#masks .mask.flagged", (f) => f.length);
    result.source_marked = await page.$$eval("#masks .mask.source", (f) => f.length);
    result.status_after_propagate = await page.textContent("#status");
    // A change after propagating marks the masks stale; undoing it makes them current again.
    const staleShown = () => page.evaluate(() => !document.getElementById("stale").hidden);
    result.stale = [await staleShown()];
    await page.mouse.click(p[0] + 3, p[1]);
    await overlay();
    result.stale.push(await staleShown());
    await page.click("#undo");
    await overlay();
    result.stale.push(await staleShown());

    // 6. Save.
    await page.click("#save");
    await page.waitForFunction(() => document.body.dataset.saved);
    result.status_after_save = await page.textContent("#status");

    // 7. Load: Clear all, then Load saved brings the marks back; Open file… loads a file from disk.
    await page.click("#clear");
    await overlay();
    await page.click("#load");
    // The status line moves on to the overlay's timing at once: search the page's status log.
    const statusLike = async (re) => (await page.waitForFunction((src) => {
      const r = new RegExp(src);
      return window.homerStatusLog.find((t) => r.test(t)) || null;
    }, re.source)).jsonValue();
    result.status_after_load = await statusLike(/^loaded the saved/);
    await overlay();
    if (marks.open_file) {
      await page.setInputFiles("#file", marks.open_file);
      result.status_after_open = await statusLike(/^loaded \S+\.json/);
      await overlay();
    }

    // 8. Remove: progress, then before/after of the source view and the report link.
    await page.click("#remove");
    await page.waitForFunction(() => !document.getElementById("compare").hidden, null, { timeout: 4 * TIMEOUT });
    await page.waitForFunction(() => ["before", "after"].every((id) => {
      const i = document.getElementById(id);
      return i.complete && i.naturalWidth > 0;
    }));
    result.compare_views = await page.$$eval("#compare-view option", (o) => o.length);
    result.after_src = await page.getAttribute("#after", "src");
    result.report_href = await page.getAttribute("#report-link", "href");
    result.status_after_remove = await page.textContent("#status");
    result.next_3d = await page.$eval("#next-3d", (p) => (p.hidden ? null : p.textContent));

    await page.screenshot({ path: screenshot, fullPage: true });
  } finally {
    await browser.close();
  }
  console.log(JSON.stringify(result));
}

const guard = setTimeout(() => fail("timed out"), 4 * TIMEOUT);
main().then(() => clearTimeout(guard), (e) => fail(e && e.stack ? e.stack : String(e)));
