"""The smooth angular model in the viewer's packed data (the browser side: tests/test_view_browser.py)."""

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import linbtf
from linbtf.render import smooth_interpolator
from linbtf.view import pack, packing


def test_packed_smooth_model_recomputes_the_python_weights(small_sampling, monkeypatch):
    btf = linbtf.synth.material("leather", (6, 8), sampling=small_sampling, rng=2)
    model = linbtf.fit(btf, 5)
    meta = json.loads(json.dumps(pack(model).meta))  # what the page reads: JSON, float64 round trip
    sets = meta["smooth"]
    interp = smooth_interpolator(model)
    assert len(sets) == len(meta["interpolator"]["lights"]) == len(interp.lights)
    rng = np.random.default_rng(3)
    q = rng.normal(size=(20, 3))
    q[:, 2] = np.abs(q[:, 2])
    for d, h in zip(sets, interp.lights):
        if d["kind"] != "rbf":
            continue
        # The page's formula, written out: [k(l), p(l)] @ G with the Gaussian of the chord distance and
        # the tail's terms (affine, or affine then x^2, xy, y^2).
        x, G, sigma = np.asarray(d["directions"]), np.asarray(d["G"]), d["sigma"]
        u = q / np.linalg.norm(q, axis=1, keepdims=True)
        k = np.exp(-np.maximum(2 - 2 * u @ x.T, 0) / (2 * sigma**2))
        p = [np.ones((len(u), 1)), u]
        if d["tail"] == "quadratic":
            p.append(np.column_stack([u[:, 0] ** 2, u[:, 0] * u[:, 1], u[:, 1] ** 2]))
        w = np.hstack([k, *p]) @ G
        assert np.abs(w - h.weights(q)).max() < 1e-12
    assert any(d["kind"] == "rbf" for d in sets)
    # Over the cap the page carries no smooth model (and offers no smooth method).
    monkeypatch.setattr(packing, "MAX_SMOOTH_LIGHTS", 5)
    assert pack(model).meta["smooth"] is None


# -- the page's SmoothHemisphere (directions.js) under Node, against Python ---------------------------

needs_node = pytest.mark.skipif(
    shutil.which("node") is None, reason="the JavaScript check needs Node.js (apt-get install nodejs)"
)


def _js_weights(tmp_path, sets, queries):
    """directions.js's SmoothHemisphere(set).weights(q) for every set and query, run by Node."""
    web = Path(packing.__file__).parent / "web" / "directions.js"
    (tmp_path / "directions.mjs").write_text(web.read_text())
    (tmp_path / "input.json").write_text(json.dumps({"sets": sets, "queries": queries}))
    (tmp_path / "run.mjs").write_text(
        'import { SmoothHemisphere } from "./directions.mjs";\n'
        'import { readFileSync } from "node:fs";\n'
        'const { sets, queries } = JSON.parse(readFileSync(process.argv[2], "utf8"));\n'
        "const out = sets.map((s) => { const h = new SmoothHemisphere(s); return queries.map((q) => Array.from(h.weights(q))); });\n"
        "process.stdout.write(JSON.stringify(out));\n"
    )
    res = subprocess.run(
        ["node", str(tmp_path / "run.mjs"), str(tmp_path / "input.json")], capture_output=True, text=True, check=True
    )
    return [np.asarray(w) for w in json.loads(res.stdout)]


@needs_node
def test_js_smooth_hemisphere_equals_python_for_every_tail(tmp_path):
    from linbtf.render import SmoothHemisphere
    from linbtf.render.angular import TAILS
    from linbtf.sampling import DOME1_RINGS, ring_directions

    lights = ring_directions(**DOME1_RINGS)[::3]
    rng = np.random.default_rng(4)
    q = rng.normal(size=(30, 3))
    q[:, 2] = np.abs(q[:, 2])
    hemis = [SmoothHemisphere(lights, sigma=0.35, lam=1e-2, tail=t) for t in TAILS]
    sets = [json.loads(json.dumps(h.to_dict())) for h in hemis]
    old = dict(sets[0])
    del old["tail"]  # written before the quadratic tail: read as affine
    got = _js_weights(tmp_path, [*sets, old], q.tolist())
    for h, w in zip([*hemis, hemis[0]], got):
        assert np.abs(w - h.weights(q)).max() < 1e-12
    # Negative control: the quadratic smoother's coefficients read with the affine tail are far off.
    wrong = dict(sets[1], tail="affine")
    wrong["G"] = sets[1]["G"][: len(lights) + 4]
    bad = _js_weights(tmp_path, [wrong], q.tolist())[0]
    assert np.abs(bad - hemis[1].weights(q)).max() > 1e-3
