"""The smooth angular model in the viewer's packed data (the browser side: tests/test_view_browser.py)."""

import json

import numpy as np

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
        # The page's formula, written out: [k(l), p(l)] @ G with the Gaussian of the chord distance.
        x, G, sigma = np.asarray(d["directions"]), np.asarray(d["G"]), d["sigma"]
        u = q / np.linalg.norm(q, axis=1, keepdims=True)
        k = np.exp(-np.maximum(2 - 2 * u @ x.T, 0) / (2 * sigma**2))
        w = np.hstack([k, np.ones((len(u), 1)), u]) @ G
        assert np.abs(w - h.weights(q)).max() < 1e-12
    assert any(d["kind"] == "rbf" for d in sets)
    # Over the cap the page carries no smooth model (and offers no smooth method).
    monkeypatch.setattr(packing, "MAX_SMOOTH_LIGHTS", 5)
    assert pack(model).meta["smooth"] is None
