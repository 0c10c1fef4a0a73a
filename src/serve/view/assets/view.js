// homer view: the trained splats in 3D (Spark on three.js, served from the set-up cache), the
// camera starting at a training pose, orbit and fly controls, and a before/after toggle that shows
// the captured photograph at the nearest training pose over the render. A NeRF model plays its
// path video instead. Test hooks: body[data-ready] once the first frame with splats is drawn,
// window.homerView (timings, the first frames' times, the shown camera, a pixel count of the canvas).
import * as THREE from "three";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";
import { SparkRenderer, SplatMesh } from "@sparkjsdev/spark";

const $ = (id) => document.getElementById(id);
const state = { photo: false, shown: -1, frames: 0, frameTimes: [] };
window.homerView = state;

function status(text, error = false) {
  $("status").textContent = text;
  $("status").classList.toggle("error", error);
}

async function main() {
  const info = await fetch("/api/view").then((r) => r.ok ? r.json() : r.json().then((e) => Promise.reject(new Error(e.error))));
  const views = info.views;
  state.views = views.map((v) => v.name);
  if (info.model.kind === "nerf") return showVideo(info);

  const start = views[info.start];
  const canvas = $("canvas");
  const renderer = new THREE.WebGLRenderer({ canvas, antialias: false, preserveDrawingBuffer: true });
  renderer.setClearColor(0x000000, 1);
  renderer.setPixelRatio(1);
  const camera = new THREE.PerspectiveCamera(start.fov_y_deg, start.aspect, start.focus * 0.01, start.focus * 1000);
  const scene = new THREE.Scene();
  scene.add(new SparkRenderer({ renderer }));
  const controls = new OrbitControls(camera, canvas);
  controls.enableDamping = false;

  // The frame keeps the starting pose's aspect, so the photograph lies exactly over the render.
  const fit = () => {
    const box = $("stage").getBoundingClientRect();
    const aspect = start.aspect;
    let w = box.width, h = box.width / aspect;
    if (h > box.height) { h = box.height; w = h * aspect; }
    w = Math.max(16, Math.floor(w)); h = Math.max(16, Math.floor(h));
    $("frame").style.width = `${w}px`; $("frame").style.height = `${h}px`;
    renderer.setSize(w, h, false);
    camera.aspect = aspect;
    camera.updateProjectionMatrix();
  };
  // The stage's size settles after the header and footer are laid out (fonts included).
  new ResizeObserver(fit).observe($("stage"));
  fit();

  // A training pose: its exact matrix, the orbit centre `focus` ahead, orbiting about its own
  // image-up (so the first frame is the training view, roll included).
  const goTo = (k) => {
    const v = views[k];
    const m = new THREE.Matrix4().fromArray(v.matrix);
    m.decompose(camera.position, camera.quaternion, new THREE.Vector3());
    camera.up.set(v.matrix[4], v.matrix[5], v.matrix[6]);
    camera.fov = v.fov_y_deg;
    camera.updateProjectionMatrix();
    const f = new THREE.Vector3(...v.forward);
    controls.target.copy(camera.position).addScaledVector(f, v.focus);
    controls.update();
    state.pose = k;
    if (state.photo) showPhoto();
    if (state.wake) state.wake();
  };

  // Nearest training pose to the camera: centre distance in units of that pose's focus, plus how
  // far the viewing directions differ.
  const nearest = () => {
    const c = camera.position;
    const f = new THREE.Vector3();
    camera.getWorldDirection(f);
    let best = 0, bestScore = Infinity;
    views.forEach((v, k) => {
      const d = c.distanceTo(new THREE.Vector3(...v.center)) / Math.max(v.focus, 1e-6);
      const turn = 1 - f.dot(new THREE.Vector3(...v.forward));
      const score = d + 2 * turn + (v.split === "train" ? 0 : 1e-3);
      if (score < bestScore) { bestScore = score; best = k; }
    });
    return best;
  };
  const showPhoto = () => {
    const k = nearest();
    if (k !== state.shown) {
      state.shown = k;
      $("photo").src = views[k].photo;
    }
    $("photo").hidden = false;
    status(`before: the photograph of ${views[k].name} (the nearest ${views[k].split} pose)`);
  };
  const toggle = () => {
    if (!info.photos) return;
    state.photo = !state.photo;
    $("toggle").setAttribute("aria-pressed", String(state.photo));
    $("toggle").textContent = state.photo ? "After: render" : "Before: photo";
    if (state.photo) showPhoto();
    else { $("photo").hidden = true; status(`after: the trained model (${views[nearest()].name} is the nearest pose)`); }
  };
  $("toggle").onclick = toggle;
  $("toggle").disabled = !info.photos;
  if (!info.photos) $("toggle").title = "start homer view with --scene DIR to compare with the photographs";
  const step = (d) => {
    const train = views.map((v, k) => k).filter((k) => views[k].split === "train");
    const list = train.length ? train : views.map((v, k) => k);
    const at = list.indexOf(state.pose);
    goTo(list[(at + d + list.length) % list.length]);
  };
  $("prev").onclick = () => step(-1);
  $("next").onclick = () => step(1);
  $("reset").onclick = () => goTo(info.start);
  $("prev").disabled = $("next").disabled = views.length < 2;

  // Fly: W/S along the view, A/D sideways, Q/E along the pose's up; the orbit centre moves along.
  const keys = new Set();
  window.addEventListener("keydown", (e) => {
    if (e.target.tagName === "INPUT") return;
    const k = e.key.toLowerCase();
    if (k === "b") toggle();
    else if (k === "[") step(-1);
    else if (k === "]") step(1);
    else if (k === "r") goTo(info.start);
    else keys.add(k);
  });
  window.addEventListener("keyup", (e) => { keys.delete(e.key.toLowerCase()); if (state.wake) state.wake(); });
  const fly = (dt) => {
    if (!keys.size) return;
    const f = new THREE.Vector3(); camera.getWorldDirection(f);
    const r = new THREE.Vector3().crossVectors(f, camera.up).normalize();
    const move = new THREE.Vector3();
    if (keys.has("w")) move.add(f); if (keys.has("s")) move.sub(f);
    if (keys.has("d")) move.add(r); if (keys.has("a")) move.sub(r);
    if (keys.has("e")) move.add(camera.up); if (keys.has("q")) move.sub(camera.up);
    if (!move.lengthSq()) return;
    move.normalize().multiplyScalar(views[state.pose].focus * 0.5 * dt);
    camera.position.add(move); controls.target.add(move);
  };

  const t0 = performance.now();
  const mesh = new SplatMesh({ url: info.model.url });
  scene.add(mesh);
  goTo(info.start);
  // Frames are drawn while something moves and for a while after (Spark's sort of the splats for
  // a new viewpoint arrives a few frames later), not for ever: with WebGL on the CPU (SwiftShader)
  // an idle page drawing 60 frames a second would take the machine.
  let last = performance.now();
  let activeUntil = Infinity;
  // Until the first frame with splats, it draws regardless (a wake then must not cut that short).
  const wake = () => { if (activeUntil !== Infinity) activeUntil = Math.max(activeUntil, performance.now() + 1500); };
  state.wake = wake;
  controls.addEventListener("change", wake);
  // With the photograph shown, moving the camera shows the photograph of the pose now nearest.
  controls.addEventListener("change", () => { if (state.photo) showPhoto(); });
  new ResizeObserver(wake).observe($("stage"));
  renderer.setAnimationLoop((now) => {
    fly(Math.min(0.1, (now - last) / 1000)); last = now;
    controls.update();
    if (now > activeUntil && !keys.size) return;
    renderer.render(scene, camera);
    state.frames += 1;
    if (state.frameTimes.length < 100) state.frameTimes.push(Math.round(performance.now()));
  });
  await mesh.initialized;
  state.loadMs = performance.now() - t0;
  $("info").textContent = `${info.model_path} · ${info.model.splats} splats (${info.model.format}) · ` +
    (info.scene ? `${views.length} poses of ${info.scene}` : "no scene (start with --scene DIR for its poses and photographs)");
  // Spark sorts the splats in a worker after the load: the first frame with splats comes a few
  // frames later. It is what the load time counts (performance.now() runs from the navigation).
  const until = performance.now() + 30000;
  while (state.canvasPixels().lit === 0 && performance.now() < until) {
    await new Promise((r) => setTimeout(r, 50));
  }
  state.firstFrameMs = performance.now();
  activeUntil = performance.now() + 1500;
  status(`loaded in ${(state.firstFrameMs / 1000).toFixed(2)} s (model ${(state.loadMs / 1000).toFixed(2)} s), starting at ${start.name}`);
  document.body.dataset.ready = "1";
}

// Non-background pixels of the canvas (the test's check that splats were drawn).
state.canvasPixels = () => {
  const c = $("canvas");
  const g = document.createElement("canvas");
  g.width = c.width; g.height = c.height;
  const x = g.getContext("2d");
  x.drawImage(c, 0, 0);
  const d = x.getImageData(0, 0, g.width, g.height).data;
  let n = 0;
  for (let i = 0; i < d.length; i += 4) if (d[i] + d[i + 1] + d[i + 2] > 24) n += 1;
  return { lit: n, total: g.width * g.height };
};

function showVideo(info) {
  $("canvas").hidden = true;
  $("toggle").disabled = $("prev").disabled = $("next").disabled = $("reset").disabled = true;
  $("info").textContent = `${info.model_path} · NeRF model: its rendered camera path`;
  $("frame").style.width = "min(96vw, 1280px)";
  $("frame").style.aspectRatio = String(info.views[info.start].aspect || 4 / 3);
  if (info.model.video) {
    $("video").src = info.model.video;
    $("video").hidden = false;
    $("video").addEventListener("loadeddata", () => { document.body.dataset.ready = "1"; }, { once: true });
    status("a NeRF has no web renderer: this is its path video (renders/path.mp4)");
  } else {
    const p = document.createElement("p");
    p.textContent = info.model.hint;
    $("frame").replaceChildren(p);
    status("no path video", true);
    document.body.dataset.ready = "1";
  }
}

main().catch((e) => { status(`homer view: ${e.message}`, true); document.body.dataset.failed = e.message; });
