// The linbtf viewer: state, layout and the scriptable interface window.linbtfViewer.
// Data comes from the classic scripts data/*.js (window.LINBTF), written by `linbtf view`.

import { PairInterpolator, SmoothPairInterpolator, fromAngles, toAngles } from "linbtf-viewer/directions.js";
import { shapeCamera, shapePixels } from "linbtf-viewer/geometry.js";
import { Renderer } from "linbtf-viewer/renderer.js";
import { METHODS, MODES, formatHash, normalise, parseHash } from "linbtf-viewer/state.js";
import { HemisphereWidget } from "linbtf-viewer/widgets.js";

const $ = (id) => document.getElementById(id);
const PATCH_SIDE = 512;  // canvas pixels of the tiled patch
const SHAPE_SIDE = 320;  // canvas pixels of the sphere and cylinder
const COMPARE_SIDE = 320;  // at most, per panel of the comparison
const SIDE_WIDTH = 440 + 16 + 24 + 16;  // the controls column, the gap, the page padding, a scroll bar
const GAP = 8;  // canvas pixels between the panels of the comparison

function decodeBase64(text) {
  const bin = atob(text);
  const out = new Uint8Array(bin.length);
  for (let i = 0; i < bin.length; i++) out[i] = bin.charCodeAt(i);
  return out;
}

// Inverse of the azimuthal-equidistant projection.
function unproject([x, y]) {
  const theta = Math.hypot(x, y);
  if (theta === 0) return [0, 0, 1];
  const s = Math.sin(theta) / theta;
  return [x * s, y * s, Math.cos(theta)];
}

class Viewer {
  constructor(data) {
    const meta = data.meta;
    this.meta = meta;
    const d = meta.interpolator;
    // The measured directions of every row, recovered from the projected points.
    const n = meta.sampling.n;
    this.lightDir = new Array(n);
    this.viewDir = new Array(n);
    d.view_rows.forEach((rows, j) => {
      const v = unproject(d.views.points[j]);
      const lights = d.lights[d.view_light_set[j]].points;
      rows.forEach((r, k) => { this.lightDir[r] = unproject(lights[k]); this.viewDir[r] = v; });
    });
    this.interp = new PairInterpolator(d, this.lightDir, this.viewDir);
    this.smooth = meta.smooth ? new SmoothPairInterpolator(this.interp, meta.smooth) : null;
    // One view (photographs): the image as it is, untiled, and no sphere or cylinder to wrap it on.
    this.photograph = d.view_rows.length === 1;
    this.canvas = $("view");
    this.renderer = new Renderer(this.canvas, meta, {
      basis: decodeBase64(data.basis), coef: decodeBase64(data.coef),
      reference: data.reference ? decodeBase64(data.reference) : null,
      mask: data.mask ? decodeBase64(data.mask) : null,
    });
    this.defaults = { light: meta.defaults.light, view: meta.defaults.view, rank: meta.rank,
      exposure: meta.defaults.exposure, mode: "patch", method: meta.defaults.method || "interpolate", diffGain: 4 };
    this.state = { ...this.defaults };
    this.waiters = [];
    this.buildUI();
  }

  // -- state -------------------------------------------------------------------------------
  set(partial) {
    let next;
    try {
      next = normalise({ ...this.state, ...partial }, this.defaults, this.meta.rank);
      if (next.mode === "compare" && !this.meta.reference) {
        throw new Error("mode=compare needs a reference: write the viewer with --reference FILE");
      }
      if (next.method === "smooth" && !this.smooth) {
        throw new Error("method=smooth is not in this page: its light sets are too large to carry the smooth " +
          "model (over linbtf.view.packing.MAX_SMOOTH_LIGHTS lights); use interpolate or nearest");
      }
      if (this.photograph && (next.mode === "sphere" || next.mode === "cylinder")) {
        throw new Error(`mode=${next.mode} wraps a tileable material; this capture has one view (a photograph): ` +
          "use patch, texture or compare");
      }
    } catch (err) {
      this.showError(err.message);
      return Promise.reject(err);
    }
    this.state = next;
    history.replaceState(null, "", formatHash(next));
    return this.schedule();
  }

  schedule() {
    document.body.dataset.ready = "0";
    const done = new Promise((resolve, reject) => this.waiters.push([resolve, reject]));
    if (!this.frameRequested) {
      this.frameRequested = true;
      requestAnimationFrame(() => this.frame());
    }
    return done;
  }

  frame() {
    this.frameRequested = false;
    const waiters = this.waiters.splice(0);
    try {
      this.render();
      this.showError("");
      document.body.dataset.ready = "1";
      waiters.forEach(([resolve]) => resolve({ ...this.state }));
    } catch (err) {
      this.showError(err.message);
      waiters.forEach(([, reject]) => reject(err));
    }
  }

  showError(text) {
    $("error").textContent = text;
    if (text) document.body.dataset.error = text;
    else delete document.body.dataset.error;
  }

  // -- rendering ---------------------------------------------------------------------------
  directions() {
    return [fromAngles(...this.state.light), fromAngles(...this.state.view)];
  }

  /** [rows, weights] of a (light, view) pair under a method (linbtf.render.direction_weights). */
  terms(light, view, method) {
    if (method === "nearest") return [[this.interp.nearest(light, view)], [1]];
    if (method === "smooth") return this.smooth.weights(light, view);
    return this.interp.weights(light, view);
  }

  /**
   * Per-pixel terms of the sphere and cylinder (geometry.js shapePixels): up to 9 rows and weights, and for
   * the smooth model's RBF light sets the views whose light weights the GPU computes (renderer.js).
   */
  shapeTerms(method) {
    const none = { views: [0, 0, 0], viewWeights: [0, 0, 0] };
    if (method === "smooth") {
      this.renderer.prepareSmooth(this.smooth);
      return (l, v) => this.smooth.shapeTerms(l, v);
    }
    if (method === "nearest") {
      const rows = new Array(9).fill(0), weights = [1, 0, 0, 0, 0, 0, 0, 0, 0];
      return (l, v) => { rows[0] = this.interp.nearest(l, v); return { rows, weights, ...none }; };
    }
    return (l, v) => { const [rows, weights] = this.interp.weights(l, v); return { rows, weights, ...none }; };
  }

  /** The camera of the current sphere or cylinder: pixel -> {light, view, texel} (geometry.js shapeCamera). */
  camera() {
    if (this.state.mode !== "sphere" && this.state.mode !== "cylinder") {
      throw new Error(`a pixel's local light and view need mode=sphere or cylinder, not ${this.state.mode}`);
    }
    const [h, w] = this.meta.shape;
    return shapeCamera(this.state.mode, SHAPE_SIDE, this.state, [w, h]);
  }

  /** Canvas pixels available for the image beside the controls (the controls wrap below when narrower). */
  availableWidth() {
    return Math.max(160, (window.innerWidth || 1280) - SIDE_WIDTH);
  }

  render() {
    const s = this.state, [h, w] = this.meta.shape, r = this.renderer;
    document.body.classList.toggle("texture-only", s.mode === "texture");
    let [light, view] = this.directions();
    const method = s.method;
    this.compared = null;
    if (s.mode === "compare") {
      // Like with like: the model at the measured pair whose image is shown, so the difference is the model's error.
      const row = this.meta.reference.rows[this.nearestReference(light, view)];
      this.compared = row;
      light = this.lightDir[row];
      view = this.viewDir[row];
    }
    const [rows, weights] = this.terms(light, view, method);
    if (s.mode === "sphere" || s.mode === "cylinder") {
      this.resize(SHAPE_SIDE, SHAPE_SIDE);
      r.drawShape(shapePixels(s.mode, SHAPE_SIDE, s, this.shapeTerms(method), [w, h]), s);
      this.imageRect = [0, 0, SHAPE_SIDE, SHAPE_SIDE];
    } else {
      r.interpolateRow(rows, weights, s);
      if (s.mode === "texture") {
        this.resize(w, h);
        r.drawFlat([{ x: 0, y: 0, w, h, panel: 0 }], s, 1);
        this.imageRect = [0, 0, w, h];
      } else if (s.mode === "patch" && this.photograph) {
        // The photograph once, at a whole zoom (shrunk on screen, not in the canvas, when wider than the page).
        const zoom = Math.max(1, Math.floor(PATCH_SIDE / Math.max(w, h)));
        this.resize(w * zoom, h * zoom);
        r.drawFlat([{ x: 0, y: 0, w: w * zoom, h: h * zoom, panel: 0 }], s, zoom);
        this.imageRect = [0, 0, w * zoom, h * zoom];
      } else if (s.mode === "patch") {
        const zoom = Math.max(1, Math.floor(PATCH_SIDE / (2 * Math.max(w, h))));
        const side = Math.max(PATCH_SIDE, 2 * zoom * Math.max(w, h));
        this.resize(side, side);
        r.drawFlat([{ x: 0, y: 0, w: side, h: side, panel: 0 }], s, zoom);
        this.imageRect = [0, 0, side, side];
      } else {
        // Three panels side by side within the width the controls leave.
        const panelSide = Math.min(COMPARE_SIDE, Math.floor((this.availableWidth() - 2 * GAP) / 3));
        const zoom = Math.max(1, Math.floor(panelSide / Math.max(w, h)));
        const pw = w * zoom, ph = h * zoom;
        this.resize(3 * pw + 2 * GAP, ph);
        const layer = this.meta.reference.rows.indexOf(this.compared);
        r.drawFlat([0, 1, 2].map((panel) => ({ x: panel * (pw + GAP), y: 0, w: pw, h: ph, panel, refLayer: layer })),
          s, zoom);
        this.imageRect = [0, 0, 3 * pw + 2 * GAP, ph];
      }
    }
    r.finish();
    this.showInfo(rows, weights, light, view);
  }

  resize(w, h) {
    if (this.canvas.width !== w || this.canvas.height !== h) {
      this.canvas.width = w;
      this.canvas.height = h;
    }
    // One screen pixel per canvas pixel, shrunk (never enlarged) to the width beside the controls; the
    // texture-only mode keeps one pixel per texel whatever the window.
    const dpr = window.devicePixelRatio || 1;
    const fit = this.state.mode === "texture" ? 1 : Math.min(1, this.availableWidth() / (w / dpr));
    this.canvas.style.width = `${(w / dpr) * fit}px`;
    this.canvas.style.height = `${(h / dpr) * fit}px`;
  }

  nearestReference(light, view) {
    const refRows = this.meta.reference.rows;
    let best = 0, bestDot = -Infinity;
    refRows.forEach((row, i) => {
      const a = this.lightDir[row], b = this.viewDir[row];
      const d = light[0] * a[0] + light[1] * a[1] + light[2] * a[2] + view[0] * b[0] + view[1] * b[1] + view[2] * b[2];
      if (d > bestDot) { bestDot = d; best = i; }
    });
    return best;
  }

  pairLabel(row) {
    const [lt, lp] = toAngles(this.lightDir[row]), [vt, vp] = toAngles(this.viewDir[row]);
    return `row ${row}: light ${lt.toFixed(1)}°, ${lp.toFixed(1)}° · view ${vt.toFixed(1)}°, ${vp.toFixed(1)}°`;
  }

  methodLabel(method, light, view) {
    if (method === "nearest") return "method: nearest (the nearest measured pair)";
    if (method === "interpolate") return "method: interpolate (barycentric over the 2-3 nearest measured directions)";
    const p = this.interp;
    const vi = p.viewRows.length > 1 ? p.views.weights(view) : [[0], [1]];
    const sets = [...new Set(vi[0].filter((_, a) => vi[1][a] > 0).map((j) => p.viewLightSet[j]))];
    const how = sets.map((k) => {
      const h = this.smooth.lights[k];
      return h.kind === "rbf" ? `RBF σ ${h.sigma}, λ ${h.lambda}, ${h.tail} tail, ${h.size} lights` :
        `barycentric (${h.size} lights; leave-one-out chose it, or too few to smooth)`;
    });
    return `method: smooth (the continuous angular model, linbtf.render.angular): ${how.join("; ")}`;
  }

  showInfo(rows, weights, light, view) {
    if (this.state.mode === "texture") return;
    const used = rows.map((row, q) => [row, weights[q]]).filter(([, w]) => w !== 0)
      .sort((a, b) => Math.abs(b[1]) - Math.abs(a[1]));
    const nearest = this.interp.nearest(light, view);
    const method = this.state.method;
    let text = `${this.methodLabel(method, light, view)}\n`;
    text += `nearest measured pair: ${this.pairLabel(nearest)}\n`;
    const top = 9;
    text += `weights (${used.length} measured pairs${used.length > top ? `, the ${top} largest shown` : ""}):\n`;
    text += used.slice(0, top).map(([row, w]) => `  ${w.toFixed(3)} × ${this.pairLabel(row)}`).join("\n");
    if (this.state.mode === "compare") {
      const held = this.meta.reference.rows.length, all = held === this.meta.sampling.n;
      text = `compared at the measured pair ${this.pairLabel(this.compared)}\n  (the nearest to the chosen light` +
        ` and view of ${all ? "all" : "the"} ${held} measured images the page holds${all ? "" : "; write it with fewer " +
        "texels to hold them all"}); left: the model there, middle: the measurement, right: |model − measured| × ` +
        `${this.state.diffGain}\n` + text;
    }
    if (this.state.mode === "sphere" || this.state.mode === "cylinder") {
      text = "per pixel: the local light and view of the surface point.\nat the front point " + text;
    }
    $("info").textContent = text;
    // Widgets: the view set, and the light set of the most weighted view.
    const d = this.meta.interpolator;
    const [vi, vw] = this.interp.views.weights(view);
    const topView = vi[vw.indexOf(Math.max(...vw))];
    const lightSet = d.view_light_set[topView];
    // The lights that take part, dot area ~ |weight|: the smooth model's largest, or the blend's 2-3.
    let active;
    if (method === "smooth") {
      const dense = this.smooth.lights[lightSet].weights(light);
      active = Array.from(dense, (w, index) => ({ index, weight: Math.abs(w) })).filter((a) => a.weight > 0.01);
    } else {
      const [li, lw] = this.interp.lights[lightSet].weights(light);
      active = li.map((index, k) => ({ index, weight: lw[k] })).filter((a) => a.weight > 0);
    }
    this.lightWidget.update(this.state.light, lightSet, active);
    this.viewWidget.update(this.state.view, 0, vi.map((index, k) => ({ index, weight: vw[k] })).filter((a) => a.weight > 0));
    $("rank").value = this.state.rank;
    $("rank-value").textContent = `${this.state.rank} / ${this.meta.rank}`;
    const stops = Math.log2(this.state.exposure);
    $("exposure").value = stops;
    $("exposure-value").textContent = `${stops >= 0 ? "+" : "−"}${Math.abs(stops).toFixed(2)} (× ${this.state.exposure.toPrecision(3)})`;
    $("mode").value = this.state.mode;
    $("method").value = this.state.method;
  }

  /** Milliseconds per frame of the current state (median of n frames, each waited for). */
  frameTime(n = 10) {
    const times = [];
    for (let i = 0; i < n; i++) {
      const t0 = performance.now();
      this.render();
      times.push(performance.now() - t0);
    }
    times.sort((a, b) => a - b);
    return times[Math.floor(n / 2)];
  }

  // -- interface ---------------------------------------------------------------------------
  buildUI() {
    const m = this.meta, d = m.interpolator;
    // Per-channel ranks (e.g. 21/1/1) as the CLI writes them; one number where every channel has it.
    const ranks = m.ranks && new Set(m.ranks).size > 1 ? m.ranks.join("/") : m.rank;
    $("title").textContent = `${m.name} · ${m.shape[1]} × ${m.shape[0]} texels · ${m.sampling.name} ` +
      `(${m.sampling.n} pairs) · rank ${ranks} · colour model ${m.colorModel} · coefficients ${m.coef.format}`;
    this.lightWidget = new HemisphereWidget($("light-widget"), "light", d.lights, (a) => this.set({ light: a }));
    this.viewWidget = new HemisphereWidget($("view-widget"), "view", [d.views], (a) => this.set({ view: a }));
    const rank = $("rank");
    rank.max = m.rank;
    rank.addEventListener("input", () => this.set({ rank: Number(rank.value) }));
    const exposure = $("exposure");
    exposure.addEventListener("input", () => this.set({ exposure: 2 ** Number(exposure.value) }));
    const mode = $("mode");
    for (const name of MODES) {
      if (name === "compare" && !m.reference) continue;
      if (this.photograph && (name === "sphere" || name === "cylinder")) continue;
      mode.add(new Option(name === "patch" && this.photograph ? "image" : name, name));
    }
    const method = $("method");
    for (const name of METHODS) {
      if (name === "smooth" && !this.smooth) continue;
      method.add(new Option(name, name));
    }
    method.addEventListener("change", () => this.set({ method: method.value }));
    $("back").addEventListener("click", () => this.set({ mode: "patch" }));
    window.addEventListener("resize", () => this.schedule());
    // Compare mode draws the model and the measurement at the measured pair nearest the chosen one (render()).
    mode.addEventListener("change", () => this.set({ mode: mode.value }));
    const presets = $("presets");
    m.presets.forEach((row, i) => presets.add(new Option(this.pairLabel(row), String(i))));
    presets.addEventListener("change", () => {
      const row = m.presets[Number(presets.value)];
      this.set({ light: toAngles(this.lightDir[row]), view: toAngles(this.viewDir[row]) });
    });
    // Drag on the image: the light (with shift: the view) follows the pointer.
    let last = null;
    this.canvas.addEventListener("pointerdown", (e) => { last = [e.clientX, e.clientY]; this.canvas.setPointerCapture(e.pointerId); });
    this.canvas.addEventListener("pointerup", () => { last = null; });
    this.canvas.addEventListener("pointermove", (e) => {
      if (!last) return;
      const key = e.shiftKey ? "view" : "light";
      const [t, p] = this.state[key];
      const dx = e.clientX - last[0], dy = e.clientY - last[1];
      last = [e.clientX, e.clientY];
      this.set({ [key]: [Math.min(90, Math.max(0, t + dy * 0.3)), ((p + dx * 0.5 + 540) % 360) - 180] });
    });
    window.addEventListener("hashchange", () => this.set(parseHash(location.hash)).catch(() => {}));
  }
}

function start() {
  let viewer;
  try {
    if (!window.LINBTF || !window.LINBTF.meta) throw new Error("no model data: data/*.js did not load");
    viewer = new Viewer(window.LINBTF);
  } catch (err) {
    $("error").textContent = `the viewer cannot start: ${err.message}`;
    document.body.dataset.error = err.message;
    return;
  }
  window.linbtfViewer = {
    meta: viewer.meta,
    set: (partial) => viewer.set(partial),
    state: () => ({ ...viewer.state }),
    /** RGBA bytes of the image, rows top to bottom: the texture alone in mode=texture. */
    pixels: () => {
      const [x, y, w, h] = viewer.imageRect;
      return { width: w, height: h, data: viewer.renderer.pixels(x, y, w, h) };
    },
    /** Rows and weights of a (light, view) pair given as [theta, phi] degrees (method: default interpolate). */
    weights: (light, view, method = "interpolate") => {
      const [rows, weights] = viewer.terms(fromAngles(...light), fromAngles(...view), method);
      return { rows: Array.from(rows), weights: Array.from(weights) };
    },
    /** The interpolated basis row of the current frame, G x 4 float32 (renderer.js layout). */
    row: () => Array.from(viewer.renderer.rowValues()),
    /** Sphere and cylinder: pixel (px, py)'s local {light, view} (unit vectors) and texel [x, y], or null. */
    shapePixel: (px, py) => viewer.camera()(px, py),
    /** Sphere and cylinder: the basis row of pixel (px, py) in the last frame, G x 4 float32 as row(). */
    shapeRow: (px, py) => Array.from(viewer.renderer.shapeRow(px, py, viewer.state)),
    nearest: (light, view) => viewer.interp.nearest(fromAngles(...light), fromAngles(...view)),
    frameTime: (n) => viewer.frameTime(n),
  };
  let initial;
  try {
    initial = parseHash(location.hash);
  } catch (err) {
    viewer.showError(err.message);  // the page names the bad field and draws nothing
    return;
  }
  viewer.set(initial).catch(() => {});  // the page names the bad field and draws nothing
}

start();
