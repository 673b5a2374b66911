"""The smooth angular model in the browser viewer: its weights, the flat modes, the sphere and the cylinder.

Headless Chromium with software WebGL2, as tests/test_view_browser.py (whose fixtures and helpers
these tests share); the packed data is tested without a browser in tests/test_view_smooth_meta.py.
"""

from __future__ import annotations

import numpy as np

import linbtf

# The module-level skips (no chromium, no Playwright) come with this import; the fixtures
# (material, folder, browser) are found by name, so the tests' parameters shadow them (F811).
from test_view_browser import (  # noqa: F401
    angles,
    browser,
    cpu_image,
    direction,
    folder,
    material,
    open_viewer,
    page_image,
    psnr255,
)


def dense(rows, weights):
    out = {}
    for r, x in zip(rows, weights):
        out[int(r)] = out.get(int(r), 0.0) + float(x)
    return out


def weight_gap(a, b) -> float:
    keys = set(a) | set(b)
    return max(abs(a.get(k, 0.0) - b.get(k, 0.0)) for k in keys)


def smooth_queries(model, rng):
    """Measured pairs, unmeasured pairs inside the hull, and lights outside it (theta 80-89 degrees)."""
    s = model.sampling
    measured = [(angles(s.light[r]), angles(s.view[r])) for r in rng.choice(s.n, 8, replace=False)]
    inside = [
        (
            [float(rng.uniform(5, 70)), float(rng.uniform(-180, 180))],
            [float(rng.uniform(0, 70)), float(rng.uniform(-180, 180))],
        )
        for _ in range(12)
    ]
    outside = [
        (
            [float(rng.uniform(80, 89)), float(rng.uniform(-180, 180))],
            [float(rng.uniform(0, 60)), float(rng.uniform(-180, 180))],
        )
        for _ in range(8)
    ]
    return measured + inside + outside


def js_python_gaps(view, model, queries, method="smooth"):
    from linbtf.render import direction_weights

    js = view.evaluate("([qs, m]) => qs.map(([l, v]) => window.linbtfViewer.weights(l, v, m))", [queries, method])
    gaps = []
    for (lq, vq), res in zip(queries, js):
        rows, w = direction_weights(model, direction(*lq), direction(*vq), method=method)
        gaps.append(weight_gap(dense(rows, w), dense(res["rows"], res["weights"])))
    return np.asarray(gaps)


def test_smooth_weights_and_row_equal_python(material, folder, browser):  # noqa: F811
    from linbtf.render import direction_weights, smooth_interpolator

    _, model = material
    smooth = smooth_interpolator(model)
    assert all(h.smooth for h in smooth.lights)  # the RBF was chosen here: the test exercises it, not the blend
    queries = smooth_queries(model, np.random.default_rng(1))
    with open_viewer(browser, folder, hash="#mode=texture&method=smooth&exposure=3") as view:
        gaps = js_python_gaps(view, model, queries)
        assert gaps.max() < 1e-5, gaps
        # Negative control with the barycentric blend as the reference: off the measured pairs it differs.
        bary = js_python_gaps(view, model, queries[8:], method="interpolate")
        assert bary.max() < 1e-9
        cross = []
        for lq, vq in queries[8:]:
            a = direction_weights(model, direction(*lq), direction(*vq), method="smooth")
            b = direction_weights(model, direction(*lq), direction(*vq), method="interpolate")
            cross.append(weight_gap(dense(*a), dense(*b)))
        assert min(cross) > 1e-3
        # The GPU's blended basis row is sum_q w_q U16[row_q] with the page's own weights, to 1e-5.
        basis = packed_basis(model)
        G = basis.shape[1]
        for lq, vq in (queries[0], queries[10], queries[-1]):
            view.set(light=lq, view=vq)
            got = np.asarray(view.evaluate("() => window.linbtfViewer.row()")).reshape(G, 4)
            rows, w = direction_weights(model, direction(*lq), direction(*vq), method="smooth")
            want = np.einsum("a,agk->gk", w, basis[rows])
            assert np.abs(got - want).max() <= 1e-5 * np.abs(want).max()
            # ... and the page's texture is linbtf.render.texture(method="smooth").
            img = page_image(view)
            assert psnr255(img, cpu_image(model, direction(*lq), direction(*vq), 3.0, method="smooth")) >= 40.0
        view.set(mode="patch")
        assert (
            "method: smooth" in view.page.locator("#info").inner_text()
            and "RBF σ" in view.page.locator("#info").inner_text()
        )
        assert view.page.locator("#method").input_value() == "smooth" and "method=smooth" in view.page.url
        view.page.select_option("#method", "nearest")
        view.wait_ready()
        assert view.evaluate("() => window.linbtfViewer.state().method") == "nearest"
        assert "method: nearest" in view.page.locator("#info").inner_text()


def packed_basis(model):
    """The half-float basis the page holds, (n, G, 4) float64 (renderer.js layout)."""
    from linbtf.view import pack

    packed = pack(model)
    G = packed.meta["layerOffsets"][-1]
    return packed.basis.reshape(-1, 4)[: model.sampling.n * G].reshape(model.sampling.n, G, 4).astype(np.float64)


def shape_rows(view, pixels):
    """[(pixel, {light, view, texel}, the page's basis row (G, 4))] of the current sphere or cylinder."""
    out = []
    for px, py in pixels:
        hit = view.evaluate("([x, y]) => window.linbtfViewer.shapePixel(x, y)", [px, py])
        if hit is not None:
            row = view.evaluate("([x, y]) => window.linbtfViewer.shapeRow(x, y)", [px, py])
            out.append(((px, py), hit, np.asarray(row).reshape(-1, 4)))
    return out


def python_row(model, basis, hit, method):
    rows, w = linbtf.render.direction_weights(model, np.array(hit["light"]), np.array(hit["view"]), method=method)
    return np.einsum("a,agk->gk", w, basis[rows])


#: Pixels of the 320 x 320 sphere and cylinder: a spread grid, the centre and a point near the limb.
SHAPE_PIXELS = [(x, y) for x in range(20, 320, 56) for y in range(20, 320, 56)] + [(160, 160), (300, 165)]


def test_sphere_and_cylinder_relight_with_the_smooth_model(material, folder, browser):  # noqa: F811
    _, model = material
    basis = packed_basis(model)
    exposure = 3.0
    with open_viewer(
        browser, folder, hash=f"#light=40,30&view=20,10&exposure={exposure}&mode=sphere&method=smooth"
    ) as view:
        text = view.page.locator("#info").inner_text()
        assert "method: smooth" in text and "flat modes" not in text
        for shape in ("sphere", "cylinder"):
            view.set(mode=shape)
            img = page_image(view).astype(int)
            smooth = shape_rows(view, SHAPE_PIXELS)
            view.set(method="interpolate")
            interp = shape_rows(view, SHAPE_PIXELS)
            view.set(method="smooth")
            assert len(smooth) >= 15, shape
            for ((px, py), hit, got), (_, _, got_interp) in zip(smooth, interp):
                want = python_row(model, basis, hit, "smooth")
                tol = 1e-5 * np.abs(want).max()
                # The pixel's basis row is linbtf.render's smooth row at its local light and view ...
                assert np.abs(got - want).max() <= tol, (shape, px, py, np.abs(got - want).max() / tol)
                # ... which the barycentric blend is not (negative control), while the page's interpolate is that.
                want_interp = python_row(model, basis, hit, "interpolate")
                assert np.abs(want_interp - want).max() > 10 * tol, (shape, px, py)
                assert np.abs(got_interp - want_interp).max() <= tol
                # The pixel itself: linbtf.render.texture(method="smooth") at its texel, in 8-bit sRGB.
                tx, ty = hit["texel"]
                cpu = cpu_image(model, np.array(hit["light"]), np.array(hit["view"]), exposure, method="smooth")
                assert np.abs(img[py, px] - cpu[ty, tx]).max() <= 1.0, (shape, px, py, img[py, px], cpu[ty, tx])


def test_the_sphere_pixel_frame_is_the_sphere_geometry(folder, browser):  # noqa: F811
    """An independent reference for shapePixel: the unit sphere seen from the normal, its longitude frame."""
    L = direction(40, 30)
    with open_viewer(browser, folder, hash="#light=40,30&view=0,0&mode=sphere&method=smooth") as view:
        hits = [(p, view.evaluate("([x, y]) => window.linbtfViewer.shapePixel(x, y)", list(p))) for p in SHAPE_PIXELS]
    checked = 0
    for (px, py), hit in hits:
        a, b = ((px + 0.5) / 320 * 2 - 1) * 1.08, (1 - (py + 0.5) / 320 * 2) * 1.08
        if a * a + b * b >= 1:
            assert hit is None
            continue
        N = np.array([a, b, np.sqrt(1 - a * a - b * b)])  # seen along z: image right = x, up = y
        lon = np.arctan2(N[0], N[2])
        T = np.array([np.cos(lon), 0.0, -np.sin(lon)])
        B = np.cross(N, T)
        light, view_ = np.array([L @ T, L @ B, L @ N]), np.array([T[2], B[2], N[2]])
        if light[2] <= 0:
            assert hit is None
            continue
        assert np.allclose(hit["light"], light, atol=1e-12) and np.allclose(hit["view"], view_, atol=1e-12)
        checked += 1
    assert checked >= 10


def test_a_barycentric_light_set_on_the_smooth_sphere(material, folder, browser, tmp_path):  # noqa: F811
    """Where leave-one-out keeps the blend, the page blends that set's 3 rows per view: the interpolate rows."""
    import json as _json
    import shutil as _shutil

    _, model = material
    basis = packed_basis(model)
    _shutil.copytree(folder, tmp_path / "bary")
    meta_js = (tmp_path / "bary" / "data" / "meta.js").read_text()
    prefix, payload = meta_js.split(").meta = ", 1)
    meta = _json.loads(payload.rstrip().rstrip(";"))
    meta["smooth"] = [{"kind": "barycentric", **h} for h in meta["interpolator"]["lights"]]
    (tmp_path / "bary" / "data" / "meta.js").write_text(f"{prefix}).meta = {_json.dumps(meta)};\n")
    with open_viewer(browser, tmp_path / "bary", hash="#light=40,30&view=20,10&mode=sphere&method=smooth") as view:
        rows = shape_rows(view, SHAPE_PIXELS[::3])
    assert len(rows) >= 4
    for _, hit, got in rows:
        want = python_row(model, basis, hit, "interpolate")
        assert np.abs(got - want).max() <= 1e-5 * np.abs(want).max()
        assert np.abs(python_row(model, basis, hit, "smooth") - want).max() > 1e-4 * np.abs(want).max()  # control


def test_a_perturbed_smooth_weight_is_caught(material, folder, browser, tmp_path):  # noqa: F811
    import json as _json

    _, model = material
    meta_js = (folder / "data" / "meta.js").read_text()
    prefix, payload = meta_js.split(").meta = ", 1)
    prefix += ").meta"
    meta = _json.loads(payload.rstrip().rstrip(";"))
    meta["smooth"][0]["G"][3][5] += 1e-3  # one entry of the smoother's coefficient matrix
    import shutil as _shutil

    _shutil.copytree(folder, tmp_path / "bad")
    (tmp_path / "bad" / "data" / "meta.js").write_text(f"{prefix} = {_json.dumps(meta)};\n")
    queries = smooth_queries(model, np.random.default_rng(1))
    with open_viewer(browser, tmp_path / "bad", hash="#mode=texture&method=smooth") as view:
        gaps = js_python_gaps(view, model, queries)
        # The sphere's RBF coefficients come from the same G: its rows move off Python's too.
        view.set(mode="sphere", light=[40, 30], view=[20, 10])
        basis = packed_basis(model)
        shape_gaps = [
            np.abs(got - python_row(model, basis, hit, "smooth")).max()
            / np.abs(python_row(model, basis, hit, "smooth")).max()
            for _, hit, got in shape_rows(view, SHAPE_PIXELS[::2])
        ]
    assert gaps.max() > 1e-5  # the comparison above would fail on it
    assert max(shape_gaps) > 1e-5
