// Drives the `homer view` page in headless Chromium (Debian's /usr/bin/chromium, WebGL through
// SwiftShader) with playwright-core: opens the page, waits for the first frame with splats, counts
// the canvas's lit pixels, screenshots the frame, presses the before/after toggle, waits for the
// photograph, screenshots again, toggles back, then shows the photograph again and steps to the next
// pose. Started by tests/view_browser.rs, which checks what this prints.
//
// Usage: node view_page.js URL SCREENSHOT_PREFIX [MODE]
//   MODE: full (the default: all of the above), load (open, wait for the first frame, count lit
//   pixels), text (open a page without WebGL, a NeRF's, and report what it says).
// Env: PLAYWRIGHT_CORE (the playwright-core folder), CHROMIUM (the browser binary).
// Prints one JSON line: load times, lit pixels, and mean differences between the screenshots and
// the photograph (0..255 per channel).
"use strict";

const { chromium } = require(process.env.PLAYWRIGHT_CORE);

const [url, prefix, mode = "full"] = process.argv.slice(2);
const TIMEOUT = 90000;

async function main() {
  const browser = await chromium.launch({
    executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
    headless: true,
    // WebGL 2 on the CPU: SwiftShader, allowed explicitly (Chromium no longer falls back to it).
    args: [
      "--headless", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
      "--ignore-gpu-blocklist", "--disable-background-networking", "--disable-component-update",
      "--disable-sync", "--no-first-run", "--disable-quic",
    ],
  });
  const result = { errors: [], requests: [] };
  try {
    const page = await browser.newPage({ viewport: { width: 800, height: 640 } });
    page.setDefaultTimeout(TIMEOUT);
    page.on("pageerror", (e) => result.errors.push(String(e)));
    page.on("console", (m) => { if (m.type() === "error") result.errors.push(m.text()); });
    page.on("request", (r) => result.requests.push(r.url()));
    const opened = Date.now();
    await page.goto(url);
    await page.waitForFunction(() => document.body.dataset.ready === "1" || document.body.dataset.failed);
    result.load_ms = Date.now() - opened;
    result.failed = await page.evaluate(() => document.body.dataset.failed || null);
    if (result.failed) return result;
    if (mode === "text") {
      result.text = await page.$eval("#frame", (f) => f.textContent.trim());
      result.video_shown = await page.$eval("#video", (v) => !v.hidden).catch(() => false);
      return result;
    }
    Object.assign(result, await page.evaluate(() => ({
      page_first_frame_ms: window.homerView.firstFrameMs,
      page_model_ms: window.homerView.loadMs,
      canvas: window.homerView.canvasPixels(),
      views: window.homerView.views,
      pose: window.homerView.pose,
    })));
    if (mode === "load") return result;
    // The canvas's area of the page (the photograph lies exactly over it when shown).
    const clip = await page.$eval("#canvas", (c) => {
      const r = c.getBoundingClientRect();
      return { x: r.left, y: r.top, width: r.width, height: r.height };
    });
    result.clip = clip;
    const shot = async (name) => {
      const png = await page.screenshot({ path: `${prefix}${name}.png`, clip });
      return png.toString("base64");
    };
    const render = await shot("render");
    await page.click("#toggle");
    await page.waitForFunction(() => {
      const p = document.getElementById("photo");
      return !p.hidden && p.complete && p.naturalWidth > 0;
    });
    result.shown = await page.evaluate(() => window.homerView.shown);
    result.status_photo = await page.$eval("#status", (s) => s.textContent);
    const photoShot = await shot("photo");
    await page.click("#toggle");
    await page.waitForFunction(() => document.getElementById("photo").hidden);
    const back = await shot("back");
    // Decoded in the page: mean absolute differences between the screenshots, and each against
    // the photograph itself (fetched and scaled to the frame), and the lit share of each.
    Object.assign(result, await page.evaluate(async ([a, b, c, photoUrl]) => {
      const pixels = async (src) => {
        const img = new Image();
        img.src = src;
        await img.decode();
        return img;
      };
      const [ia, ib, ic, ip] = await Promise.all([
        pixels(`data:image/png;base64,${a}`), pixels(`data:image/png;base64,${b}`),
        pixels(`data:image/png;base64,${c}`), pixels(photoUrl),
      ]);
      const w = ia.naturalWidth, h = ia.naturalHeight;
      const data = (img) => {
        const g = document.createElement("canvas");
        g.width = w; g.height = h;
        const x = g.getContext("2d");
        x.drawImage(img, 0, 0, w, h);
        return x.getImageData(0, 0, w, h).data;
      };
      const [da, db, dc, dp] = [ia, ib, ic, ip].map(data);
      const diff = (p, q) => { let s = 0; for (let i = 0; i < p.length; i += 4) s += Math.abs(p[i] - q[i]) + Math.abs(p[i + 1] - q[i + 1]) + Math.abs(p[i + 2] - q[i + 2]); return s / (3 * w * h); };
      const lit = (p) => { let n = 0; for (let i = 0; i < p.length; i += 4) if (p[i] + p[i + 1] + p[i + 2] > 24) n += 1; return n / (w * h); };
      return {
        shot_size: [w, h],
        lit_render: lit(da), lit_photo_shot: lit(db),
        diff_render_vs_toggled: diff(da, db), diff_toggled_vs_photo: diff(db, dp),
        diff_render_vs_photo: diff(da, dp), diff_render_vs_back: diff(da, dc),
      };
    }, [render, photoShot, back, `/photo?view=${result.shown}`]));
    // With the photograph shown, the next training pose (]) shows that pose's photograph.
    await page.click("#toggle");
    await page.keyboard.press("]");
    await page.waitForFunction((k) => window.homerView.pose !== k && window.homerView.shown === window.homerView.pose, result.pose);
    result.next_pose = await page.evaluate(() => ({ pose: window.homerView.pose, shown: window.homerView.shown }));
  } finally {
    await browser.close();
  }
  return result;
}

main().then((r) => console.log(JSON.stringify(r))).catch((e) => {
  console.error(`view_page.js: ${e.stack || e}`);
  process.exit(1);
});
