// WebGL2 evaluation of a linear model: value_c = sum_i u_c,i(light, view) x_c,i(texel).
//
// Textures (layout written by linbtf.view.packing):
//   basis  RGBA16F, BW x BH: angle pair r, channel c, components 4l..4l+3 at texel
//          e = r * G + O_c + l (O_c = meta.layerOffsets[c]: each channel ceil(K_c / 4) layers, G the
//          sum), e -> (e mod BW, e div BW).
//   coef   2D array, w x h x G layers, RGBA8UI / RGBA16UI (x = q * scale + bias per component)
//          or RGBA16F (x = value): layer O_c + l holds components 4l..4l+3 of channel c.
//   quant  RGBA32F, G x 2: row 0 the scales, row 1 the biases of every layer.
//   ref    RGBA16F 2D array, w x h x R: linear RGB of the measured images kept for comparison.
// Pass 1 blends the basis rows of the current (light, view) -- any number of (row, weight) terms,
// from the barycentric, nearest or smooth scheme of directions.js -- into a G x 1 RGBA32F target
// (components at or above the rank set to 0); pass 2 dots it with each texel's coefficients,
// decodes the colour model, applies the exposure and encodes sRGB. The sphere and cylinder
// carry per-pixel rows and weights (computed in JS, directions.js) and do both in one pass; with
// the smooth model they carry the local light and the views, and the pass evaluates the RBF.

import { TAILS } from "linbtf-viewer/directions.js";

const BG = [0.0, 0.0, 0.0];

const HEADER = `#version 300 es
precision highp float;
precision highp int;
precision highp sampler2D;
precision highp sampler2DArray;
precision highp usampler2DArray;
precision highp isampler2DArray;
`;

const VERTEX = `${HEADER}
void main() {
  // One triangle covering the viewport.
  vec2 p = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
  gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0);
}`;

// Shared fragment code: basis lookup, coefficient decoding, colour decoding, sRGB.
function common(meta) {
  const fmt = meta.coef.format;
  const coefSampler = fmt === "f16" ? "sampler2DArray" : "usampler2DArray";
  return `${HEADER}
#define C ${meta.channels.length}
#define G ${meta.layerOffsets[meta.channels.length]}
// Channel c holds layers OFF[c] .. OFF[c + 1] - 1 (each channel its own count: ceil(rank / 4)).
const int OFF[C + 1] = int[C + 1](${meta.layerOffsets.slice(0, meta.channels.length + 1).join(", ")});
#define BW ${meta.basis.width}
#define COLOR_MODEL ${{ rgb: 0, yuv: 1, ubo2014: 2 }[meta.colorModel]}
uniform sampler2D uBasis;
uniform highp ${coefSampler} uCoef;
uniform sampler2D uQuant;
uniform int uRank;
uniform float uExposure;
const float EPS = ${meta.eps.toExponential()};
// linbtf.color.YUV_TO_RGB, row-major there; mat3 takes columns.
const mat3 YUV_TO_RGB = mat3(${transpose(meta.yuvToRgb).flat().join(", ")});

vec4 basisAt(int row, int g) {
  int e = row * G + g;
  return texelFetch(uBasis, ivec2(e % BW, e / BW), 0);
}
vec4 rankMask(int l) {
  ivec4 i = ivec4(4 * l) + ivec4(0, 1, 2, 3);
  return vec4(lessThan(i, ivec4(uRank)));
}
vec4 coefAt(ivec2 texel, int g) {
  vec4 q = vec4(texelFetch(uCoef, ivec3(texel, g), 0));
  return q * texelFetch(uQuant, ivec2(g, 0), 0) + texelFetch(uQuant, ivec2(g, 1), 0);
}
// linbtf.color.decode_rgb: every channel of the model, or its luminance alone (grey).
vec3 decodeRGB(vec3 v) {
#if COLOR_MODEL == 0
  return C == 1 ? vec3(v.x) : v;
#elif COLOR_MODEL == 1
  return YUV_TO_RGB * (C == 1 ? vec3(v.x, 0.0, 0.0) : v);
#else
  float ye = exp(v.x);
  vec3 yuv = C == 1 ? vec3(ye - EPS, 0.0, 0.0) : vec3(ye - EPS, v.y * ye, v.z * ye);
  return YUV_TO_RGB * yuv;
#endif
}
vec3 srgbEncode(vec3 x) {
  x = clamp(x, 0.0, 1.0);
  return mix(1.055 * pow(x, vec3(1.0 / 2.4)) - 0.055, 12.92 * x, vec3(lessThanEqual(x, vec3(0.0031308))));
}
int layersUsed() { return (uRank + 3) / 4; }
// The component group l of layer g within its channel.
int layerOf(int g) {
  int l = g;
  for (int c = 1; c < C; c++) if (g >= OFF[c]) l = g - OFF[c];
  return l;
}
`;
}

// v[c] = sum over the used layers g of channel c: coefficients . ROW (a GLSL vec4 expression of g, l).
function channelSum(row) {
  return `  vec3 v = vec3(0.0);
  int lr = layersUsed();
  for (int c = 0; c < C; c++) {
    float acc = 0.0;
    for (int l = 0; l < min(lr, OFF[c + 1] - OFF[c]); l++) {
      int g = OFF[c] + l;
      acc += dot(coefAt(texel, g), ${row});
    }
    v[c] = acc;
  }`;
}

function transpose(m) {
  return m[0].map((_, j) => m.map((row) => row[j]));
}

// The terms (row, weight) of the current pair, uCount of them, in a uCount x 1 RGBA32F texture:
// 9 for the barycentric blend, 1 for the nearest pair, every light of the blended views for the
// smooth model (whose weights may be negative, so zero is the only weight skipped).
const ROW_PASS = (meta) => `${common(meta)}
uniform sampler2D uTerms;
uniform int uCount;
out vec4 outRow;
void main() {
  int g = int(gl_FragCoord.x);
  vec4 s = vec4(0.0);
  for (int q = 0; q < uCount; q++) {
    vec4 t = texelFetch(uTerms, ivec2(q, 0), 0);
    if (t.y != 0.0) s += t.y * basisAt(int(t.x), g);
  }
  outRow = s * rankMask(layerOf(g));
}`;

// Flat views. uPanel: 0 the model, 1 the measured image, 2 |model - measured| in sRGB x uDiffGain.
const FLAT_PASS = (meta) => `${common(meta)}
uniform sampler2D uRow;
uniform highp sampler2DArray uRef;
uniform int uRefLayer;
uniform ivec2 uSize;      // texture (w, h)
uniform ivec2 uOrigin;    // top-left of the panel in canvas pixels (from the top)
uniform int uCanvasH;
uniform int uZoom;        // canvas pixels per texel
uniform int uPanel;
uniform float uDiffGain;
uniform highp usampler2D uMask;  // masked photographs: 0 outside the object's pixels (shown black)
uniform int uMasked;
out vec4 outColor;

vec3 modelRGB(ivec2 texel) {
${channelSum("texelFetch(uRow, ivec2(g, 0), 0)")}
  return decodeRGB(v);
}
void main() {
  ivec2 pix = ivec2(int(gl_FragCoord.x), uCanvasH - 1 - int(gl_FragCoord.y)) - uOrigin;
  ivec2 texel = (pix / uZoom) % uSize;  // tiled
  if (uMasked == 1 && texelFetch(uMask, texel, 0).r == 0u) { outColor = vec4(0.0, 0.0, 0.0, 1.0); return; }
  vec3 shown;
  if (uPanel == 0) {
    shown = srgbEncode(uExposure * modelRGB(texel));
  } else {
    vec3 ref = srgbEncode(uExposure * texelFetch(uRef, ivec3(texel, uRefLayer), 0).rgb);
    shown = uPanel == 1 ? ref : clamp(uDiffGain * abs(srgbEncode(uExposure * modelRGB(texel)) - ref), 0.0, 1.0);
  }
  outColor = vec4(shown, 1.0);
}`;

// Sphere and cylinder: per pixel the texel, up to 9 blended rows (geometry.js shapePixels) and, for the
// smooth model, up to 3 measured views of RBF light sets with the local light l: their basis row is
// sum_i k_i(l) A_j[i] + sum_q p_q(l) A_j[d + q] with A_j = G_s U[rows of view j] ((d + t) x 4G, the RBF
// coefficients of the basis, Renderer.prepareSmooth), k_i(l) = exp(-|l - x_i|^2 / (2 sigma^2)) and p(l)
// the light set's tail of t terms (TAILS: x^a y^b z^c): the same sum as the weights [k(l), p(l)] @ G of
// directions.js times U, with d + t terms a layer instead of d x (d + t).
function shapeCommon(meta) {
  const D = smoothLights(meta);
  return `${common(meta)}
uniform highp isampler2DArray uPixI;  // layers: rows 0-3, rows 4-7, (row 8, tx, ty, valid), (views 0-2, -)
uniform highp sampler2DArray uPixF;   // layers: weights 0-3, weights 4-7, (weight 8, l), (view weights 0-2, -)
int rows[9];
float w[9];
ivec2 texel;
#define SMOOTH_D ${D}
#if SMOOTH_D > 0
uniform highp sampler2DArray uSmoothA;     // RGBA32F: (i, g, block of view j) = A_j[i, 4g..4g+3]
uniform sampler2D uSmoothDirs;             // RGBA32F: (i, light set) = x_i
uniform highp isampler2D uSmoothViews;     // per view j: (block, light set, d + 65536 * tail, bits of sigma)
float kv[3 * SMOOTH_D];                    // k_i(l) of the pixel's three view slots
int sBlock[3], sD[3], sTail[3];
float sW[3];
vec3 sL;
void smoothSetup(ivec4 views, vec4 vw, vec3 l) {
  sL = l;
  for (int a = 0; a < 3; a++) {
    sW[a] = vw[a];
    sD[a] = 0;
    if (vw[a] == 0.0) continue;
    ivec4 info = texelFetch(uSmoothViews, ivec2(views[a], 0), 0);
    sBlock[a] = info.x;
    sD[a] = info.z & 65535;
    sTail[a] = info.z >> 16;
    float sigma = intBitsToFloat(info.w);
    float s2 = 2.0 * sigma * sigma;
    for (int i = 0; i < sD[a]; i++) {
      // |l - x|^2 rather than 2 - 2 l.x (equal for unit vectors): no cancellation near x in float32.
      vec3 d = l - texelFetch(uSmoothDirs, ivec2(i, info.y), 0).xyz;
      kv[a * SMOOTH_D + i] = exp(-dot(d, d) / s2);
    }
  }
}
vec4 smoothRow(int g) {
  vec4 u = vec4(0.0);
  for (int a = 0; a < 3; a++) {
    int d = sD[a];
    if (d == 0) continue;
    ivec3 e = ivec3(d, g, sBlock[a]);
    vec4 s = vec4(0.0);
${tailGlsl()}
    int o = a * SMOOTH_D;
    for (int i = 0; i < d; i++) s += kv[o + i] * texelFetch(uSmoothA, ivec3(i, g, sBlock[a]), 0);
    u += sW[a] * s;
  }
  return u;
}
#endif
// Reads pixel pix (from the top-left) into the globals; false off the shape.
bool loadPixel(ivec2 pix) {
  ivec4 i2 = texelFetch(uPixI, ivec3(pix, 2), 0);
  if (i2.w == 0) return false;
  ivec4 i0 = texelFetch(uPixI, ivec3(pix, 0), 0), i1 = texelFetch(uPixI, ivec3(pix, 1), 0);
  vec4 f0 = texelFetch(uPixF, ivec3(pix, 0), 0), f1 = texelFetch(uPixF, ivec3(pix, 1), 0);
  vec4 f2 = texelFetch(uPixF, ivec3(pix, 2), 0);
  for (int k = 0; k < 4; k++) { rows[k] = i0[k]; rows[4 + k] = i1[k]; w[k] = f0[k]; w[4 + k] = f1[k]; }
  rows[8] = i2.x; w[8] = f2.x;
  texel = i2.yz;
#if SMOOTH_D > 0
  smoothSetup(texelFetch(uPixI, ivec3(pix, 3), 0), texelFetch(uPixF, ivec3(pix, 3), 0), f2.yzw);
#endif
  return true;
}
// The pixel's basis row, layer g (component group l of its channel). Weights are skipped only where zero:
// nearest and interpolate give 0 to unused slots, the smooth model's barycentric light sets are >= 0.
vec4 shapeRow(int g, int l) {
  vec4 u = vec4(0.0);
  for (int q = 0; q < 9; q++) if (w[q] != 0.0) u += w[q] * basisAt(rows[q], g);
#if SMOOTH_D > 0
  u += smoothRow(g);
#endif
  return u * rankMask(l);
}
`;
}

const SHAPE_PASS = (meta) => `${shapeCommon(meta)}
uniform int uCanvasH;
out vec4 outColor;
void main() {
  ivec2 pix = ivec2(int(gl_FragCoord.x), uCanvasH - 1 - int(gl_FragCoord.y));
  if (!loadPixel(pix)) { outColor = vec4(${BG.join(", ")}, 1.0); return; }
${channelSum("shapeRow(g, l)")}
  outColor = vec4(srgbEncode(uExposure * decodeRGB(v)), 1.0);
}`;

// One pixel's basis row into the G x 1 row target (Renderer.shapeRow): what SHAPE_PASS dots with the texel.
const SHAPE_ROW_PASS = (meta) => `${shapeCommon(meta)}
uniform ivec2 uProbe;
out vec4 outRow;
void main() {
  int g = int(gl_FragCoord.x);
  outRow = loadPixel(uProbe) ? shapeRow(g, layerOf(g)) : vec4(0.0);
}`;

/** The tail names in the order of their index in uSmoothViews (TAILS of directions.js). */
const TAIL_NAMES = Object.keys(TAILS);
const TAIL_TERMS = Math.max(...Object.values(TAILS).map((p) => p.length));

/** GLSL adding sum_q p_q(sL) A_j[d + q] to s, for the tail of slot a (e: the first tail texel). */
function tailGlsl() {
  const term = ([i, j, k]) => [..."x".repeat(i), ..."y".repeat(j), ..."z".repeat(k)].map((c) => `sL.${c}`).join(" * ") || "1.0";
  return TAIL_NAMES.map((name, n) => {
    const body = TAILS[name].map((pw, q) => `s += ${term(pw)} * texelFetch(uSmoothA, e + ivec3(${q}, 0, 0), 0);`);
    return `    ${n ? "else " : ""}if (sTail[a] == ${n}) {  // ${name}\n      ${body.join("\n      ")}\n    }`;
  }).join("\n");
}

/** The largest RBF light set of the page's smooth model (0: none, the shape shaders omit the smooth part). */
function smoothLights(meta) {
  return Math.max(0, ...(meta.smooth || []).filter((h) => h.kind === "rbf").map((h) => h.directions.length));
}

// float16 bits -> value, for the basis rows that prepareSmooth multiplies on the CPU.
let HALF = null;
function halfTable() {
  if (HALF) return HALF;
  HALF = new Float64Array(65536);
  for (let b = 0; b < 65536; b++) {
    const sign = b & 0x8000 ? -1 : 1, e = (b >> 10) & 0x1f, m = b & 0x3ff;
    HALF[b] = sign * (e === 0 ? m * 2 ** -24 : e === 31 ? (m ? NaN : Infinity) : (1 + m / 1024) * 2 ** (e - 15));
  }
  return HALF;
}

export class Renderer {
  constructor(canvas, meta, blobs) {
    const gl = canvas.getContext("webgl2", { preserveDrawingBuffer: true, antialias: false, alpha: false });
    if (!gl) throw new Error("this browser has no WebGL2");
    if (!gl.getExtension("EXT_color_buffer_float")) throw new Error("WebGL2 without EXT_color_buffer_float");
    this.gl = gl;
    this.canvas = canvas;
    this.meta = meta;
    const [h, w] = meta.shape;
    this.w = w;
    this.h = h;
    this.G = meta.layerOffsets[meta.channels.length];
    const maxSide = gl.getParameter(gl.MAX_TEXTURE_SIZE), maxLayers = gl.getParameter(gl.MAX_ARRAY_TEXTURE_LAYERS);
    if (Math.max(w, h, meta.basis.width, meta.basis.height) > maxSide || this.G > maxLayers) {
      throw new Error(`this GPU allows textures of ${maxSide} texels and ${maxLayers} layers; the model needs ` +
        `${Math.max(w, h, meta.basis.width, meta.basis.height)} and ${this.G} (write it with a lower --rank)`);
    }
    this.programs = {
      row: this.program(ROW_PASS(meta)),
      flat: this.program(FLAT_PASS(meta)),
      shape: this.program(SHAPE_PASS(meta)),
      shapeRow: this.program(SHAPE_ROW_PASS(meta)),
    };
    this.smoothTex = null;  // prepareSmooth(), on the first smooth frame of a sphere or cylinder
    this.vao = gl.createVertexArray();
    this.uploadModel(blobs);
    this.rowTex = this.texture2D(gl.RGBA32F, this.G, 1, gl.RGBA, gl.FLOAT, null);
    this.rowFbo = gl.createFramebuffer();
    gl.bindFramebuffer(gl.FRAMEBUFFER, this.rowFbo);
    gl.framebufferTexture2D(gl.FRAMEBUFFER, gl.COLOR_ATTACHMENT0, gl.TEXTURE_2D, this.rowTex, 0);
    if (gl.checkFramebufferStatus(gl.FRAMEBUFFER) !== gl.FRAMEBUFFER_COMPLETE) {
      throw new Error("cannot render to a float texture");
    }
    gl.bindFramebuffer(gl.FRAMEBUFFER, null);
  }

  program(fragment) {
    const gl = this.gl;
    const compile = (type, src) => {
      const s = gl.createShader(type);
      gl.shaderSource(s, src);
      gl.compileShader(s);
      if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(s));
      return s;
    };
    const p = gl.createProgram();
    gl.attachShader(p, compile(gl.VERTEX_SHADER, VERTEX));
    gl.attachShader(p, compile(gl.FRAGMENT_SHADER, fragment));
    gl.linkProgram(p);
    if (!gl.getProgramParameter(p, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(p));
    const uniforms = {};
    const n = gl.getProgramParameter(p, gl.ACTIVE_UNIFORMS);
    for (let i = 0; i < n; i++) {
      const name = gl.getActiveUniform(p, i).name.replace(/\[0\]$/, "");
      uniforms[name] = gl.getUniformLocation(p, name);
    }
    return { p, u: uniforms };
  }

  texture(target, upload) {
    const gl = this.gl;
    const t = gl.createTexture();
    gl.bindTexture(target, t);
    gl.pixelStorei(gl.UNPACK_ALIGNMENT, 1);
    upload();
    nearest(gl, target);
    return t;
  }

  texture2D(internal, w, h, format, type, data) {
    const gl = this.gl;
    return this.texture(gl.TEXTURE_2D, () => gl.texImage2D(gl.TEXTURE_2D, 0, internal, w, h, 0, format, type, data));
  }

  texture3D(internal, w, h, d, format, type, data) {
    const gl = this.gl;
    return this.texture(gl.TEXTURE_2D_ARRAY,
      () => gl.texImage3D(gl.TEXTURE_2D_ARRAY, 0, internal, w, h, d, 0, format, type, data));
  }

  uploadModel(blobs) {
    const gl = this.gl, m = this.meta;
    const b = m.basis;
    this.basisHalf = new Uint16Array(blobs.basis.buffer);
    this.basisTex = this.texture2D(gl.RGBA16F, b.width, b.height, gl.RGBA, gl.HALF_FLOAT, this.basisHalf);
    const fmt = {
      u8: [gl.RGBA8UI, gl.RGBA_INTEGER, gl.UNSIGNED_BYTE, (a) => a],
      u16: [gl.RGBA16UI, gl.RGBA_INTEGER, gl.UNSIGNED_SHORT, (a) => new Uint16Array(a.buffer)],
      f16: [gl.RGBA16F, gl.RGBA, gl.HALF_FLOAT, (a) => new Uint16Array(a.buffer)],
    }[m.coef.format];
    this.coefTex = this.texture3D(fmt[0], this.w, this.h, this.G, fmt[1], fmt[2], fmt[3](blobs.coef));
    const quant = new Float32Array([...m.coef.scale, ...m.coef.bias]);
    this.quantTex = this.texture2D(gl.RGBA32F, this.G, 2, gl.RGBA, gl.FLOAT, quant);
    this.masked = Boolean(blobs.mask);
    this.maskTex = this.texture2D(gl.R8UI, blobs.mask ? this.w : 1, blobs.mask ? this.h : 1, gl.RED_INTEGER,
      gl.UNSIGNED_BYTE, blobs.mask || new Uint8Array([255]));
    const nref = m.reference ? m.reference.rows.length : 0;
    this.refTex = this.texture3D(gl.RGBA16F, nref ? this.w : 1, nref ? this.h : 1, Math.max(nref, 1),
      gl.RGBA, gl.HALF_FLOAT, nref ? new Uint16Array(blobs.reference.buffer) : new Uint16Array(4));
  }

  bind(prog, units) {
    const gl = this.gl;
    gl.useProgram(prog.p);
    Object.entries(units).forEach(([name, [target, tex]], unit) => {
      gl.activeTexture(gl.TEXTURE0 + unit);
      gl.bindTexture(target, tex);
      gl.uniform1i(prog.u[name], unit);
    });
  }

  common(prog, state) {
    const gl = this.gl;
    gl.uniform1i(prog.u.uRank, state.rank);
    gl.uniform1f(prog.u.uExposure, state.exposure);
  }

  modelUnits() {
    const gl = this.gl;
    return { uBasis: [gl.TEXTURE_2D, this.basisTex], uCoef: [gl.TEXTURE_2D_ARRAY, this.coefTex],
      uQuant: [gl.TEXTURE_2D, this.quantTex] };
  }

  /** Pass 1: the interpolated basis row sum_q weights[q] U[rows[q]] of one (light, view) into rowTex. */
  interpolateRow(rows, weights, state) {
    const gl = this.gl, prog = this.programs.row;
    const count = rows.length;
    // Rows are below 2^24, exact in float32; the weights are float32 as the GPU's arithmetic.
    const terms = new Float32Array(4 * count);
    for (let q = 0; q < count; q++) { terms[4 * q] = rows[q]; terms[4 * q + 1] = weights[q]; }
    if (this.termsTex) gl.deleteTexture(this.termsTex);
    this.termsTex = this.texture2D(gl.RGBA32F, Math.max(count, 1), 1, gl.RGBA, gl.FLOAT,
      count ? terms : new Float32Array(4));
    this.bind(prog, { ...this.modelUnits(), uTerms: [gl.TEXTURE_2D, this.termsTex] });
    this.common(prog, state);
    gl.uniform1i(prog.u.uCount, count);
    gl.bindFramebuffer(gl.FRAMEBUFFER, this.rowFbo);
    gl.viewport(0, 0, this.G, 1);
    gl.bindVertexArray(this.vao);
    gl.drawArrays(gl.TRIANGLES, 0, 3);
    gl.bindFramebuffer(gl.FRAMEBUFFER, null);
  }

  /** Flat panels: [{x, y, w, h, panel, refLayer}] in canvas pixels (y from the top), zoom. */
  drawFlat(panels, state, zoom) {
    const gl = this.gl, prog = this.programs.flat;
    this.bind(prog, { ...this.modelUnits(), uRow: [gl.TEXTURE_2D, this.rowTex],
      uRef: [gl.TEXTURE_2D_ARRAY, this.refTex], uMask: [gl.TEXTURE_2D, this.maskTex] });
    this.common(prog, state);
    gl.uniform1i(prog.u.uMasked, this.masked ? 1 : 0);
    gl.uniform2i(prog.u.uSize, this.w, this.h);
    gl.uniform1i(prog.u.uCanvasH, this.canvas.height);
    gl.uniform1i(prog.u.uZoom, zoom);
    gl.uniform1f(prog.u.uDiffGain, state.diffGain);
    this.clear();
    gl.enable(gl.SCISSOR_TEST);
    for (const p of panels) {
      gl.uniform2i(prog.u.uOrigin, p.x, p.y);
      gl.uniform1i(prog.u.uPanel, p.panel);
      gl.uniform1i(prog.u.uRefLayer, p.refLayer ?? 0);
      const y = this.canvas.height - p.y - p.h;
      gl.viewport(p.x, y, p.w, p.h);
      gl.scissor(p.x, y, p.w, p.h);
      gl.drawArrays(gl.TRIANGLES, 0, 3);
    }
    gl.disable(gl.SCISSOR_TEST);
  }

  /**
   * The smooth model's textures for the shape pass, built once: per view j of an RBF light set s, the block
   * A_j = G_s U16[rows of j] ((d + t) x 4G for a tail of t terms, float64 products of the half-float basis
   * the GPU holds, stored as float32, one array layer each, a layer's d + t entries along x), the light
   * sets' directions, tails and sigma.
   *
   * @param smooth  SmoothPairInterpolator of directions.js
   */
  prepareSmooth(smooth) {
    if (this.smoothTex || smoothLights(this.meta) === 0) return;  // built, or no RBF set: nothing for the GPU
    const gl = this.gl, G = this.G, C4 = 4 * G, p = smooth.pairs;
    const D = smoothLights(this.meta), W = D + TAIL_TERMS;
    const half = halfTable(), basis = this.basisHalf;
    const views = p.viewRows.map((_, j) => j).filter((j) => smooth.lights[p.viewLightSet[j]].kind === "rbf");
    const maxLayers = gl.getParameter(gl.MAX_ARRAY_TEXTURE_LAYERS), maxSide = gl.getParameter(gl.MAX_TEXTURE_SIZE);
    if (views.length > maxLayers || Math.max(W, G, p.viewRows.length, smooth.lights.length) > maxSide) {
      throw new Error(`the smooth sphere needs ${views.length} texture layers of ${W} x ${G} and ` +
        `${p.viewRows.length} views; this GPU allows ${maxLayers} layers of ${maxSide} (use interpolate there)`);
    }
    const dirs = new Float32Array(4 * D * smooth.lights.length);
    smooth.lights.forEach((h, k) => {
      if (h.kind === "rbf") h.directions.forEach((x, i) => dirs.set(x, 4 * (k * D + i)));
    });
    const info = new Int32Array(4 * p.viewRows.length), sigmaBits = new Float32Array(1);
    const A = new Float32Array(4 * W * G * Math.max(1, views.length));
    const Uj = new Float64Array(D * C4), acc = new Float64Array(C4);
    views.forEach((j, block) => {
      const h = smooth.lights[p.viewLightSet[j]], rows = p.viewRows[j], d = rows.length;
      sigmaBits[0] = h.sigma;
      const tail = TAIL_NAMES.indexOf(h.tail);
      if (tail < 0) throw new Error(`unknown smooth tail ${JSON.stringify(h.tail)}`);
      info.set([block, p.viewLightSet[j], d + 65536 * tail, new Int32Array(sigmaBits.buffer)[0]], 4 * j);
      for (let k = 0; k < d; k++) {
        const src = rows[k] * C4;
        for (let c = 0; c < C4; c++) Uj[k * C4 + c] = half[basis[src + c]];
      }
      for (let i = 0; i < d + TAILS[h.tail].length; i++) {
        const Gi = h.G[i];
        acc.fill(0);
        for (let k = 0; k < d; k++) {
          const gik = Gi[k], o = k * C4;
          if (gik === 0) continue;
          for (let c = 0; c < C4; c++) acc[c] += gik * Uj[o + c];
        }
        for (let g = 0; g < G; g++) A.set(acc.subarray(4 * g, 4 * g + 4), 4 * ((block * G + g) * W + i));
      }
    });
    this.smoothTex = {
      A: this.texture3D(gl.RGBA32F, W, G, Math.max(1, views.length), gl.RGBA, gl.FLOAT, A),
      dirs: this.texture2D(gl.RGBA32F, D, smooth.lights.length, gl.RGBA, gl.FLOAT, dirs),
      views: this.texture2D(gl.RGBA32I, p.viewRows.length, 1, gl.RGBA_INTEGER, gl.INT, info),
    };
  }

  /** The shape programs' textures: the model, the per-pixel data, and (where the page has RBF sets) the smooth ones. */
  shapeUnits() {
    const gl = this.gl;
    const units = { ...this.modelUnits(), uPixI: [gl.TEXTURE_2D_ARRAY, this.pixTex[0]],
      uPixF: [gl.TEXTURE_2D_ARRAY, this.pixTex[1]] };
    if (smoothLights(this.meta) > 0) {
      // Before prepareSmooth: empty textures, never read (every smooth view weight is 0 then).
      const t = this.smoothTex || (this.smoothEmpty ||= {
        A: this.texture3D(gl.RGBA32F, 1, 1, 1, gl.RGBA, gl.FLOAT, new Float32Array(4)),
        dirs: this.texture2D(gl.RGBA32F, 1, 1, gl.RGBA, gl.FLOAT, new Float32Array(4)),
        views: this.texture2D(gl.RGBA32I, 1, 1, gl.RGBA_INTEGER, gl.INT, new Int32Array(4)),
      });
      Object.assign(units, { uSmoothA: [gl.TEXTURE_2D_ARRAY, t.A], uSmoothDirs: [gl.TEXTURE_2D, t.dirs],
        uSmoothViews: [gl.TEXTURE_2D, t.views] });
    }
    return units;
  }

  /** Sphere or cylinder from per-pixel data {size, ints (Int32Array), floats (Float32Array)} (geometry.js). */
  drawShape(pix, state) {
    const gl = this.gl, prog = this.programs.shape;
    if (this.pixTex) { gl.deleteTexture(this.pixTex[0]); gl.deleteTexture(this.pixTex[1]); }
    const s = pix.size;
    this.pixTex = [
      this.texture3D(gl.RGBA32I, s, s, 4, gl.RGBA_INTEGER, gl.INT, pix.ints),
      this.texture3D(gl.RGBA32F, s, s, 4, gl.RGBA, gl.FLOAT, pix.floats),
    ];
    this.bind(prog, this.shapeUnits());
    this.common(prog, state);
    gl.uniform1i(prog.u.uCanvasH, this.canvas.height);
    this.clear();
    gl.viewport(0, 0, s, s);
    gl.drawArrays(gl.TRIANGLES, 0, 3);
  }

  /** The basis row of pixel (px, py) (from the top-left) of the last drawShape, G x 4 float32 as rowValues(). */
  shapeRow(px, py, state) {
    const gl = this.gl, prog = this.programs.shapeRow;
    this.bind(prog, this.shapeUnits());
    this.common(prog, state);
    gl.uniform2i(prog.u.uProbe, px, py);
    gl.bindFramebuffer(gl.FRAMEBUFFER, this.rowFbo);
    gl.viewport(0, 0, this.G, 1);
    gl.bindVertexArray(this.vao);
    gl.drawArrays(gl.TRIANGLES, 0, 3);
    gl.bindFramebuffer(gl.FRAMEBUFFER, null);
    return this.rowValues();
  }

  clear() {
    const gl = this.gl;
    gl.bindFramebuffer(gl.FRAMEBUFFER, null);
    gl.viewport(0, 0, this.canvas.width, this.canvas.height);
    gl.clearColor(BG[0], BG[1], BG[2], 1);
    gl.clear(gl.COLOR_BUFFER_BIT);
  }

  /** Wait until the GPU has finished (a one-pixel read is a full synchronisation). */
  finish() {
    const gl = this.gl;
    gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, new Uint8Array(4));
  }

  /** The interpolated basis row of the last pass 1 (G x 4 float32: layer g = O_c + l, components 4l..4l+3). */
  rowValues() {
    const gl = this.gl;
    const out = new Float32Array(this.G * 4);
    gl.bindFramebuffer(gl.FRAMEBUFFER, this.rowFbo);
    gl.readPixels(0, 0, this.G, 1, gl.RGBA, gl.FLOAT, out);
    gl.bindFramebuffer(gl.FRAMEBUFFER, null);
    return out;
  }

  /** RGBA bytes of a canvas rectangle (y from the top), rows top to bottom. */
  pixels(x, y, w, h) {
    const gl = this.gl;
    const raw = new Uint8Array(w * h * 4);
    gl.readPixels(x, this.canvas.height - y - h, w, h, gl.RGBA, gl.UNSIGNED_BYTE, raw);
    const out = new Uint8Array(w * h * 4);
    for (let r = 0; r < h; r++) out.set(raw.subarray((h - 1 - r) * w * 4, (h - r) * w * 4), r * w * 4);
    return out;
  }
}

function nearest(gl, target) {
  gl.texParameteri(target, gl.TEXTURE_MIN_FILTER, gl.NEAREST);
  gl.texParameteri(target, gl.TEXTURE_MAG_FILTER, gl.NEAREST);
  gl.texParameteri(target, gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE);
  gl.texParameteri(target, gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE);
}
