// The viewer's scriptable state and its URL hash:
//   #light=THETA,PHI&view=THETA,PHI&rank=R&exposure=E&mode=MODE&method=METHOD
// angles in degrees in the sample frame (z = normal, phi from the x axis), MODE one of MODES,
// METHOD one of METHODS (linbtf.render.METHODS: how directions between the measured ones are treated).

export const MODES = ["patch", "texture", "sphere", "cylinder", "compare"];
export const METHODS = ["interpolate", "nearest", "smooth"];

/** Check and complete a partial state against the defaults; throws Error naming a bad field. */
export function normalise(partial, defaults, maxRank) {
  const s = { ...defaults, ...partial };
  for (const key of ["light", "view"]) {
    const v = s[key];
    if (!Array.isArray(v) || v.length !== 2 || !v.every(Number.isFinite)) {
      throw new Error(`${key} must be [theta, phi] in degrees, got ${JSON.stringify(v)}`);
    }
    if (v[0] < 0 || v[0] > 90) throw new Error(`${key} theta must lie in [0, 90] degrees, got ${v[0]}`);
  }
  if (!Number.isInteger(s.rank) || s.rank < 1 || s.rank > maxRank) {
    throw new Error(`rank must be an integer in [1, ${maxRank}], got ${s.rank}`);
  }
  if (!(Number.isFinite(s.exposure) && s.exposure > 0)) throw new Error(`exposure must be > 0, got ${s.exposure}`);
  if (!MODES.includes(s.mode)) throw new Error(`mode must be one of ${MODES.join(", ")}, got ${s.mode}`);
  if (!METHODS.includes(s.method)) throw new Error(`method must be one of ${METHODS.join(", ")}, got ${s.method}`);
  return s;
}

/** The fields a hash string sets (unknown keys are an error, so typos do not pass silently). */
export function parseHash(hash) {
  const out = {};
  const text = hash.replace(/^#/, "");
  if (!text) return out;
  for (const part of text.split("&")) {
    const [key, value = ""] = part.split("=");
    const v = decodeURIComponent(value);
    if (key === "light" || key === "view") out[key] = v.split(",").map(Number);
    else if (key === "rank") out.rank = Number(v);
    else if (key === "exposure") out.exposure = Number(v);
    else if (key === "mode") out.mode = v;
    else if (key === "method") out.method = v;
    else throw new Error(`unknown hash field ${JSON.stringify(key)} (light, view, rank, exposure, mode, method)`);
  }
  return out;
}

const fmt = (x) => String(Math.round(x * 1e4) / 1e4);

export function formatHash(s) {
  return `#light=${fmt(s.light[0])},${fmt(s.light[1])}&view=${fmt(s.view[0])},${fmt(s.view[1])}` +
    `&rank=${s.rank}&exposure=${fmt(s.exposure)}&mode=${s.mode}&method=${s.method}`;
}
