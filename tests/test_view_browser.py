"""The viewer in a real browser: headless Chromium with software WebGL2 (SwiftShader).

The page's pixels (mode=texture: one pixel per texel, srgb_encode(clip(exposure * RGB))) are
compared with linbtf's own CPU evaluation, linbtf.render.texture, encoded the same way. CI
(.ci/run) installs Debian's chromium; elsewhere these tests skip when it is missing.
"""

from __future__ import annotations

import os
import shutil
import threading

import numpy as np
import pytest

import linbtf
from linbtf.color import srgb_encode
from linbtf.render import pair_interpolator, texture
from linbtf.sampling import cartesian_to_spherical, spherical_to_cartesian
from linbtf.view import write_viewer

if not (os.environ.get("LINBTF_CHROMIUM") or shutil.which("chromium")):
    if os.environ.get("CI"):
        raise RuntimeError("CI must run the browser tests: .ci/run installs chromium")
    pytest.skip("no chromium on this machine (apt-get install chromium)", allow_module_level=True)

pytest.importorskip("playwright", reason="the optional extra 'view' (pip install 'linbtf[view]')")

from linbtf.view.browser import launch, open_viewer  # noqa: E402 - after the module-level skips

RANK = 8


def direction(theta_deg, phi_deg):
    return spherical_to_cartesian(np.radians(theta_deg), np.radians(phi_deg))


def angles(v):
    t, p = cartesian_to_spherical(v)
    return [float(np.degrees(t)), float(np.degrees(p))]


def psnr255(a, b) -> float:
    mse = np.mean((np.asarray(a, np.float64) - np.asarray(b, np.float64)) ** 2)
    return float(10 * np.log10(255.0**2 / mse)) if mse > 0 else np.inf


def cpu_image(model, light, view, exposure, **kw):
    """What mode=texture must show: srgb_encode(clip(exposure * RGB)) in 0-255."""
    return 255.0 * srgb_encode(exposure * texture(model, light, view, **kw))


@pytest.fixture(scope="module")
def material():
    s = linbtf.sampling.ubo2003()
    btf = linbtf.synth.material("leather", (12, 16), sampling=s, rng=3)
    return btf, linbtf.fit(btf, RANK)


@pytest.fixture(scope="module")
def folder(material, tmp_path_factory):
    btf, model = material
    out = tmp_path_factory.mktemp("viewer")
    write_viewer(model, out, reference=btf)
    return out


@pytest.fixture(scope="module")
def browser():
    with launch() as b:
        yield b


def page_image(view):
    px = view.pixels()
    assert (px[..., 3] == 255).all()
    return px[..., :3]


def test_five_measured_pairs_match_the_cpu_reconstruction(material, folder, browser):
    _, model = material
    s = model.sampling
    rows = linbtf.view.packing.preset_rows(s, 6)[1:]  # five spread pairs
    first = rows[0]
    hash_ = (
        f"#light={','.join(map(str, angles(s.light[first])))}&view={','.join(map(str, angles(s.view[first])))}"
        f"&rank={RANK}&exposure=3.5&mode=texture"
    )
    with open_viewer(browser, folder, hash=hash_) as view:
        state = view.evaluate("() => window.linbtfViewer.state()")
        assert state["mode"] == "texture" and state["exposure"] == 3.5 and state["rank"] == RANK
        results = []
        for r in rows:
            if r != first:
                view.set(light=angles(s.light[r]), view=angles(s.view[r]))
            got = page_image(view)
            assert got.shape == (12, 16, 3)
            want = cpu_image(model, s.light[r], s.view[r], 3.5)
            results.append(psnr255(got, want))
            # Negative control: the image of another measured pair is far from this one.
            other = cpu_image(model, s.light[(r + 40) % s.n], s.view[(r + 40) % s.n], 3.5)
            assert psnr255(got, other) < 35.0
        assert min(results) >= 40.0, results
        # The page names the nearest measured pair as the CPU does.
        nearest = view.evaluate(
            "([l, v]) => window.linbtfViewer.nearest(l, v)", [angles(s.light[rows[2]]), angles(s.view[rows[2]])]
        )
        assert nearest == rows[2]


def test_texture_mode_is_the_texture_alone_at_the_top_left(material, folder, browser):
    with open_viewer(browser, folder, hash="#light=30,40&view=15,0&rank=8&exposure=2&mode=texture") as view:
        shot = view.screenshot()
        got = page_image(view)
        # One way back to the controls: a button inside the window, off the texture.
        back = view.page.locator("#back")
        assert back.is_visible() and not view.page.locator("#side").is_visible()
        box = back.bounding_box()
        assert box["x"] >= 16 or box["y"] >= 12
        assert box["x"] + box["width"] <= 1400 and box["y"] + box["height"] <= 900
        back.click()
        view.wait_ready()
        assert view.evaluate("() => window.linbtfViewer.state().mode") == "patch"
        assert view.page.locator("#side").is_visible() and not back.is_visible()
    assert np.array_equal(shot[:12, :16, :3], got)
    rest = shot.copy()
    rest[:12, :16] = 0
    x0, y0 = int(box["x"]), int(box["y"])
    x1, y1 = int(np.ceil(box["x"] + box["width"])), int(np.ceil(box["y"] + box["height"]))
    assert rest[y0:y1, x0:x1, :3].any()  # the button is drawn (control: the check below sees pixels)
    rest[y0:y1, x0:x1] = 0
    assert (rest[..., :3] == 0).all()  # black elsewhere: no other UI, no margin


def test_interpolated_direction_matches_the_cpu_interpolation(material, folder, browser):
    _, model = material
    interp = pair_interpolator(model.sampling)
    # Halfway in azimuth between two neighbouring lights of ubo2003's 45-degree ring, from a measured view.
    ring = [i for i, d in enumerate(interp.lights[0].directions) if abs(np.degrees(np.arccos(d[2])) - 45) < 1e-6]
    a, b = ring[0], ring[1]
    la, lb = angles(interp.lights[0].directions[a]), angles(interp.lights[0].directions[b])
    light = direction(45, (la[1] + lb[1]) / 2)
    view_dir = direction(30, 0)
    exposure = 3.0
    with open_viewer(browser, folder, hash="#mode=texture") as view:
        view.set(light=angles(light), view=angles(view_dir), exposure=exposure)
        got = page_image(view)
        # The page's weights are the Python ones, here and at random directions (some outside the hull).
        rng = np.random.default_rng(0)
        queries = [(angles(light), angles(view_dir))] + [
            (
                [float(rng.uniform(0, 89)), float(rng.uniform(-180, 180))],
                [float(rng.uniform(0, 89)), float(rng.uniform(-180, 180))],
            )
            for _ in range(60)
        ]
        js = view.evaluate("(qs) => qs.map(([l, v]) => window.linbtfViewer.weights(l, v))", queries)
    for (lq, vq), res in zip(queries, js):
        rows, w = interp.weights(direction(*lq), direction(*vq))
        dense_py, dense_js = {}, {}
        for r, x in zip(rows, w):
            dense_py[r] = dense_py.get(r, 0.0) + x
        for r, x in zip(res["rows"], res["weights"]):
            dense_js[r] = dense_js.get(r, 0.0) + x
        keys = {k for k, x in dense_py.items() if x > 1e-12} | {k for k, x in dense_js.items() if x > 1e-12}
        assert max(abs(dense_py.get(k, 0.0) - dense_js.get(k, 0.0)) for k in keys) < 1e-9
    want = cpu_image(model, light, view_dir, exposure)
    nearest = cpu_image(model, light, view_dir, exposure, method="nearest")
    p_interp, p_nearest = psnr255(got, want), psnr255(got, nearest)
    assert p_interp >= 40.0
    # The direction is truly between measured ones: the nearest pair's image is clearly worse.
    assert p_nearest < p_interp - 6.0, (p_interp, p_nearest)


def test_rank_slider(material, folder, browser):
    _, model = material
    light, view_dir = direction(45, 30), direction(15, 60)
    with open_viewer(browser, folder, hash="#light=45,30&view=15,60&exposure=3&mode=patch") as view:
        slider = view.page.locator("#rank")
        assert slider.get_attribute("max") == str(RANK)
        images = {}
        for r in (RANK, 2):
            slider.fill(str(r))  # an input event, as a user's drag gives
            view.wait_ready()
            assert view.evaluate("() => window.linbtfViewer.state().rank") == r
            assert f"rank={r}" in view.page.url
            view.set(mode="texture")
            images[r] = page_image(view)
            view.set(mode="patch")
    full = cpu_image(model, light, view_dir, 3.0)  # rank=None: the whole model
    assert psnr255(images[RANK], full) >= 40.0
    assert psnr255(images[2], cpu_image(model, light, view_dir, 3.0, rank=2)) >= 40.0
    assert psnr255(images[2], full) < psnr255(images[RANK], full) - 3.0  # rank 2 is not the full model


@pytest.mark.parametrize("precision, floor", [("u8", 40.0), ("f16", 40.0)])
def test_other_precisions(material, browser, tmp_path, precision, floor):
    _, model = material
    write_viewer(model, tmp_path, precision=precision)
    light, view_dir = direction(30, 100), direction(45, -30)
    with open_viewer(browser, tmp_path, hash="#light=30,100&view=45,-30&exposure=3&mode=texture") as view:
        got = page_image(view)
    assert psnr255(got, cpu_image(model, light, view_dir, 3.0)) >= floor


@pytest.mark.parametrize("channel", ["logY", "rgb"])
def test_colour_models(material, browser, tmp_path, channel):
    btf, _ = material
    model = linbtf.fit(btf, 4, channel="logY") if channel == "logY" else linbtf.fit(btf, 4, color_model="rgb")
    write_viewer(model, tmp_path)
    light, view_dir = direction(20, 10), direction(30, 90)
    with open_viewer(browser, tmp_path, hash="#light=20,10&view=30,90&exposure=3&mode=texture") as view:
        got = page_image(view)
    assert psnr255(got, cpu_image(model, light, view_dir, 3.0)) >= 40.0
    if channel == "logY":
        assert np.array_equal(got[..., 0], got[..., 2])  # luminance alone decodes to grey


def test_a_model_of_per_channel_ranks_is_shown_at_each_channels_own(material, browser, tmp_path):
    """An 8/1/2 model: each channel its own layers (meta layerOffsets), the rank slider caps each."""
    _, model = material
    cut = model.truncate([RANK, 1, 2])
    packed = write_viewer(cut, tmp_path)[1]
    assert packed.meta["layerOffsets"] == [0, 2, 3, 4]  # 2 + 1 + 1 layers, not 3 x 2
    light, view_dir = direction(25, 40), direction(35, 120)
    with open_viewer(browser, tmp_path, hash="#light=25,40&view=35,120&exposure=3&mode=texture") as view:
        got = page_image(view)
        assert f"rank {RANK}/1/2" in view.page.locator("#title").inner_text()
        view.set(rank=4)
        at4 = page_image(view)
    want = cpu_image(cut, light, view_dir, 3.0)
    assert psnr255(got, want) >= 40.0, psnr255(got, want)
    assert psnr255(at4, cpu_image(cut, light, view_dir, 3.0, rank=4)) >= 40.0  # 4/1/2
    # Control: every channel at the smallest rank (the packing before) is visibly another image.
    assert psnr255(got, cpu_image(cut, light, view_dir, 3.0, rank=1)) < psnr255(got, want) - 5


def test_sphere_and_cylinder_front_point_is_the_flat_texture(material, folder, browser):
    with open_viewer(browser, folder, hash="#light=30,40&view=0,0&exposure=3&mode=texture") as view:
        flat = page_image(view)
        for shape in ("sphere", "cylinder"):
            view.set(mode=shape)
            img = page_image(view)
            side = img.shape[0]
            # The front point (normal = view = z) has the world frame as its local frame: texel (0, 0).
            assert np.abs(img[side // 2, side // 2].astype(int) - flat[0, 0]).max() <= 2, shape
            assert (img[0, 0] == 0).all() and (img[side // 2, 0] == 0).all()  # background outside the shape
        # Light from below the left limb's horizon: that side is unlit (black), the lit side is not.
        view.set(mode="sphere", light=[80, 0])
        img = page_image(view).astype(int)
        side = img.shape[0]
        assert img[side // 2, int(side * 0.08)].sum() == 0
        assert img[side // 2, side // 2].sum() > 0


def test_compare_mode_shows_the_measurement_and_the_difference(material, folder, browser):
    btf, model = material
    meta_rows = None
    with open_viewer(browser, folder, hash="#mode=patch") as view:
        meta_rows = view.evaluate("() => window.linbtfViewer.meta.reference.rows")
        r = meta_rows[3]
        s = model.sampling
        view.set(light=angles(s.light[r]), view=angles(s.view[r]), mode="compare", exposure=3.0)
        img = page_image(view)
        text = view.page.locator("#info").inner_text()
    assert f"row {r}:" in text
    h, w = model.shape
    zoom = img.shape[0] // h
    panels = [img[::zoom, x0 : x0 + w * zoom : zoom] for x0 in (0, w * zoom + 8, 2 * (w * zoom + 8))]
    measured = 255.0 * srgb_encode(3.0 * btf.to_color_model("rgb").texture(r))
    modelled = cpu_image(model, s.light[r], s.view[r], 3.0)
    assert psnr255(panels[0], modelled) >= 40.0
    assert psnr255(panels[1], measured) >= 40.0
    diff = np.clip(4 * np.abs(panels[0].astype(float) - panels[1].astype(float)), 0, 255)
    assert np.abs(panels[2].astype(float) - diff).max() <= 4 * 2 + 1  # 8-bit rounding of both panels, x 4


def test_bad_hash_is_named(folder, browser):
    from linbtf.errors import LinbtfError

    for bad, word in (
        ("#rank=99", "rank"),
        ("#light=95,0", "theta"),
        ("#colour=1", "unknown hash field"),
        ("#mode=compare&x=1", "unknown"),
        ("#method=cubic", "method must be one of"),
    ):
        with pytest.raises(LinbtfError, match=word):
            with open_viewer(browser, folder, hash=bad):
                pass


def test_served_page_equals_the_file_page(material, folder, browser):
    from linbtf.view.serve import make_server

    server = make_server(folder)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        url = f"http://127.0.0.1:{server.server_address[1]}/index.html"
        hash_ = "#light=50,-60&view=20,30&exposure=2&mode=texture"
        with open_viewer(browser, url, hash=hash_) as view:
            served = page_image(view)
        with open_viewer(browser, folder, hash=hash_) as view:
            local = page_image(view)
    finally:
        server.shutdown()
        server.server_close()
    assert np.array_equal(served, local)


def test_widgets_presets_and_hash_drive_the_state(material, folder, browser):
    _, model = material
    s = model.sampling
    with open_viewer(browser, folder, hash="#light=60,10&view=20,20&mode=patch") as view:
        page = view.page
        box = page.locator("#light-widget").bounding_box()
        # The widget shows the azimuthal-equidistant disk of radius 90 degrees (x 1.05) on its square.
        cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
        per_degree = box["width"] / 2 / (90 * 1.05)
        page.mouse.click(cx, cy)
        view.wait_ready()
        assert view.evaluate("() => window.linbtfViewer.state().light")[0] < 0.5  # the normal
        page.mouse.click(cx, cy - 45 * per_degree)  # up the widget: phi = +90 degrees
        view.wait_ready()
        theta, phi = view.evaluate("() => window.linbtfViewer.state().light")
        assert abs(theta - 45) < 1.0 and abs(phi - 90) < 1.5
        # Presets go to measured pairs.
        presets = view.evaluate("() => window.linbtfViewer.meta.presets")
        page.select_option("#presets", "2")
        view.wait_ready()
        state = view.evaluate("() => window.linbtfViewer.state()")
        assert np.allclose(direction(*state["light"]), s.light[presets[2]], atol=1e-9)
        assert np.allclose(direction(*state["view"]), s.view[presets[2]], atol=1e-9)
        # A new hash is applied as the state.
        page.evaluate(
            "() => { document.body.dataset.ready = '0'; location.hash = '#light=10,-30&view=40,100&rank=3'; }"
        )
        view.wait_ready()
        state = view.evaluate("() => window.linbtfViewer.state()")
        assert state["light"] == [10, -30] and state["view"] == [40, 100] and state["rank"] == 3


@pytest.fixture(scope="module")
def photograph():
    """One view, 24 lights on two rings: a photograph-like capture (20 x 30 pixels)."""
    from linbtf.sampling import Sampling

    theta = np.radians(np.r_[np.full(12, 30.0), np.full(12, 60.0)])
    phi = np.radians(np.r_[np.arange(12) * 30.0, np.arange(12) * 30.0 + 15])
    s = Sampling.from_angles(theta, phi, np.zeros(24), np.zeros(24), name="dome24")
    rng = np.random.default_rng(4)
    albedo = rng.uniform(0.05, 0.9, (3, 1, 20 * 30))
    data = albedo * np.maximum(s.light[:, 2], 0)[None, :, None] * (1 + 0.3 * s.light[:, 0])[None, :, None]
    btf = linbtf.Btf(data.astype(np.float32), s, (20, 30), name="photo")
    return btf, linbtf.fit(btf, 5)


def boxes_inside(page, width, selectors):
    for sel in selectors:
        for i in range(page.locator(sel).count()):
            el = page.locator(sel).nth(i)
            if not el.is_visible():
                continue
            b = el.bounding_box()
            assert b["x"] >= 0 and b["x"] + b["width"] <= width + 0.5, (sel, b)


def test_compare_at_1280_px_is_at_the_nearest_measured_pair(photograph, browser, tmp_path):
    btf, model = photograph
    write_viewer(model, tmp_path, reference=btf)
    s = model.sampling
    with open_viewer(
        browser, tmp_path, hash="#light=40,30&view=0,0&mode=compare&exposure=2", viewport=(1280, 800)
    ) as view:
        rows = view.evaluate("() => window.linbtfViewer.meta.reference.rows")
        assert rows == list(range(s.n))  # every measured image is held
        img = page_image(view)
        text = view.page.locator("#info").inner_text()
        page = view.page
        shot = view.screenshot(path=str(tmp_path / "compare-1280.png"))
        boxes_inside(page, 1280, ["#side", "#side label", "#side select", "#side input", "#view", "#widgets canvas"])
        canvas, side = page.locator("#view").bounding_box(), page.locator("#side").bounding_box()
        assert canvas["x"] + canvas["width"] <= side["x"] or canvas["y"] + canvas["height"] <= side["y"]
        assert shot.shape[1] == 1280  # nothing wider than the window: no horizontal scrolling
        # The exposure slider is in stops and says so: 2 = +1 stop.
        assert page.locator("#exposure").input_value() == "1"
        assert page.locator("#exposure-value").inner_text() == "+1.00 (× 2.00)"
    r = int(pair_interpolator(s).nearest(direction(40, 30), direction(0, 0)))
    assert f"compared at the measured pair row {r}:" in text and "all 24 measured images" in text
    h, w = model.shape
    zoom = img.shape[0] // h
    panels = [img[::zoom, x0 : x0 + w * zoom : zoom] for x0 in (0, w * zoom + 8, 2 * (w * zoom + 8))]
    at_r = cpu_image(model, s.light[r], s.view[r], 2.0)
    assert psnr255(panels[0], at_r) >= 40.0  # the model at the measured pair, not at (40, 30)
    assert psnr255(panels[0], cpu_image(model, direction(40, 30), direction(0, 0), 2.0)) < 40.0  # control
    assert psnr255(panels[1], 255.0 * srgb_encode(2.0 * btf.texture(r))) >= 40.0


def test_a_photograph_is_shown_as_it_is(photograph, browser, tmp_path):
    btf, model = photograph
    write_viewer(model, tmp_path, reference=btf)
    with open_viewer(browser, tmp_path, hash="#light=30,0&mode=texture&exposure=2", viewport=(1280, 800)) as view:
        flat = page_image(view)
        view.set(mode="patch")
        img = page_image(view)
        options = view.page.locator("#mode option").all_inner_texts()
        with pytest.raises(Exception, match="one view"):
            view.set(mode="sphere")
    h, w = model.shape
    zoom = 512 // w
    assert img.shape[:2] == (h * zoom, w * zoom)  # once, not tiled
    assert np.array_equal(img[::zoom, ::zoom], flat)
    assert "sphere" not in options and "cylinder" not in options and "image" in options


@pytest.mark.parametrize("mode", ["compare", "patch", "sphere"])
def test_every_control_fits_a_1280_px_window(folder, browser, mode):
    with open_viewer(
        browser, folder, hash=f"#light=40,30&view=20,10&mode={mode}&exposure=3", viewport=(1280, 800)
    ) as view:
        page = view.page
        boxes_inside(
            page,
            1280,
            ["#title", "#side", "#side label", "#side select", "#side input", "#view", "#widgets canvas", "#info"],
        )
        canvas, side = page.locator("#view").bounding_box(), page.locator("#side").bounding_box()
        assert canvas["x"] + canvas["width"] <= side["x"] or canvas["y"] + canvas["height"] <= side["y"]
        assert page.evaluate("() => document.documentElement.scrollWidth") <= 1280  # no horizontal scrolling
        # The canvas is shown at its own aspect (shrunk or not).
        w, h = page.evaluate("() => [document.getElementById('view').width, document.getElementById('view').height]")
        assert abs(canvas["width"] / canvas["height"] - w / h) < 0.01 * w / h
        # Negative control: a column wider than the window is caught by the same check.
        page.evaluate(
            "() => { const s = document.getElementById('side'); s.style.width = '1400px'; "
            "s.style.maxWidth = 'none'; s.style.flex = '0 0 1400px'; }"
        )
        with pytest.raises(AssertionError):
            boxes_inside(page, 1280, ["#side"])


def test_a_masked_photograph_is_shown_in_its_image(photograph, browser, tmp_path):
    from linbtf.workflows.layout import to_image

    full, _ = photograph
    H, W = full.shape
    yy, xx = np.mgrid[:H, :W]
    pixels = np.flatnonzero(((yy - H / 2) ** 2 / (0.4 * H) ** 2 + (xx - W / 2) ** 2 / (0.45 * W) ** 2) < 1)
    btf = linbtf.Btf(
        full.data[:, :, pixels],
        full.sampling,
        (1, len(pixels)),
        name="masked",
        meta={"pixels": pixels, "image_shape": [H, W]},
    )
    model = linbtf.fit(btf, 4)
    write_viewer(model, tmp_path, reference=btf)
    s = model.sampling
    with open_viewer(browser, tmp_path, hash="#light=35,20&mode=texture&exposure=2") as view:
        got = page_image(view)
        view.set(mode="compare", light=angles(s.light[5]), view=angles(s.view[5]))
        cmp_img = page_image(view)
    assert got.shape == (H, W, 3)  # the image, not a 1 x m strip
    want = to_image(cpu_image(model, direction(35, 20), direction(0, 0), 2.0).reshape(-1, 3), model, fill=0.0)
    inside = np.zeros(H * W, dtype=bool)
    inside[pixels] = True
    inside = inside.reshape(H, W)
    assert psnr255(got[inside], want[inside]) >= 40.0
    assert (got[~inside] == 0).all() and (got[inside] > 0).any()
    zoom = cmp_img.shape[0] // H
    measured = cmp_img[::zoom, W * zoom + 8 : 2 * W * zoom + 8 : zoom]
    ref = to_image(255.0 * srgb_encode(2.0 * btf.texture(5).reshape(-1, 3)), btf, fill=0.0)
    assert psnr255(measured[inside], ref[inside]) >= 40.0 and (measured[~inside] == 0).all()
