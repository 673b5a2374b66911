"""linbtf's Relight export in the real client: OpenLIME 1.2.6 in headless Chromium.

``linbtf view --format relight`` output is served on 127.0.0.1 beside OpenLIME's built bundle
(loaded at run time from shared/vendor/openlime-1.2.6, GPL-3.0, never copied into the repository),
relit with ``layer.setLight`` at measured and unmeasured lights; the canvas is read back and compared
with linbtf's own decoding of the same export (:func:`linbtf.io.relight.read_relight`, OpenLIME's
formula in numpy) and, for an export fitted with ``--method smooth``, with linbtf's evaluation of
the model itself. Negative control: an export whose planes are swapped.

OpenLIME renders each layer into an 8-bit *linear* framebuffer before re-encoding it (gamma 2.2),
so dark tones lose precision in the client itself; the model here is exposed to mid-tones.
"""

from __future__ import annotations

import base64
import functools
import http.server
import io as _io
import json
import os
import shutil
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

import linbtf
from linbtf.color import srgb_encode
from linbtf.render import texture
from linbtf.sampling import Sampling

REPO = Path(__file__).resolve().parents[1]
VENDOR = next(
    (
        p
        for p in (
            REPO.parent / "shared" / "vendor" / "openlime-1.2.6",
            Path(os.environ.get("LINBTF_SHARED", "/nonexistent")) / "vendor" / "openlime-1.2.6",
        )
        if (p / "openlime.min.js").is_file()
    ),
    None,
)
if VENDOR is None:
    pytest.skip(
        "OpenLIME 1.2.6 not found (shared/vendor/openlime-1.2.6 beside the repository, or "
        "$LINBTF_SHARED/vendor/openlime-1.2.6)",
        allow_module_level=True,
    )
pytest.importorskip("playwright", reason="playwright is not installed (pip install 'linbtf[view]')")
if not (os.environ.get("LINBTF_CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")):
    pytest.skip("no chromium on this machine (apt-get install chromium)", allow_module_level=True)

from linbtf.view.browser import launch

W, H = 48, 32

PAGE = """<!doctype html><html><head><meta charset="utf-8">
<link rel="stylesheet" href="openlime/css/skin.css">
<style>html,body{margin:0;padding:0;background:#000} .openlime{width:%(w)dpx;height:%(h)dpx}
.openlime>canvas{display:block}</style></head>
<body><div class="openlime"></div>
<script src="openlime/openlime.min.js"></script>
<script>
  window.lime = new OpenLIME.Viewer('.openlime', {background: [0, 0, 0, 1],
                                                  canvas: {preserveDrawingBuffer: true}});
  window.layer = new OpenLIME.Layer({type: 'rti', layout: 'image', url: 'export/info.json', normals: false});
  window.lime.addLayer('rti', window.layer);
  window.layer.addEvent('ready', () => { window.limeReady = true; });
</script></body></html>
"""


def rings(spec, offset=0.0):
    out = []
    for theta, count in spec:
        t = np.radians(theta)
        p = 2 * np.pi * np.arange(count) / count + offset
        out.append(np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.full(count, np.cos(t))], axis=1))
    return np.concatenate(out)


LIGHTS = rings(((0, 1), (25, 8), (45, 12), (65, 14)), offset=0.2)
UNMEASURED = rings(((15, 3), (35, 3), (55, 3)), offset=0.9)


def psnr255(a, b, mask=None):
    d = (np.asarray(a, np.float64) - np.asarray(b, np.float64)) ** 2
    mse = d[mask].mean() if mask is not None else d.mean()
    return float(10 * np.log10(255.0**2 / mse)) if mse > 0 else np.inf


@pytest.fixture(scope="module")
def model():
    s = Sampling(LIGHTS, np.tile([0.0, 0.0, 1.0], (len(LIGHTS), 1)), grid=(len(LIGHTS), 1), name="openlime-test")
    btf = linbtf.synth.material("wood", (H, W), sampling=s, rng=4)
    return linbtf.fit(btf, 8)


class _Quiet(http.server.SimpleHTTPRequestHandler):
    def log_message(self, format, *args):
        pass


@pytest.fixture(scope="module")
def site(model, tmp_path_factory):
    """A served folder: index.html, openlime -> the vendor folder (a link, nothing copied), exports."""
    root = tmp_path_factory.mktemp("openlime-site")
    (root / "openlime").symlink_to(VENDOR, target_is_directory=True)
    npz = root / "model.npz"
    linbtf.io.write(npz, model)
    for name, extra in (("plain", []), ("smooth", ["--method", "smooth"])):
        code = subprocess.run(
            [
                sys.executable,
                "-m",
                "linbtf.cli",
                "view",
                npz,
                "--format",
                "relight",
                "--out",
                root / name,
                "--planes",
                "12",
                "--quality",
                "100",
                "-q",
                *extra,
            ],
            capture_output=True,
            text=True,
            timeout=300,
            check=False,
            env={**os.environ, "PYTHONPATH": str(REPO / "src")},
        )
        assert code.returncode == 0, code.stderr
        (root / f"{name}.html").write_text(PAGE.replace("export/", f"{name}/") % {"w": W, "h": H})
    # Negative control: the same export with two coefficient planes swapped.
    shutil.copytree(root / "plain", root / "broken")
    (root / "broken" / "plane_0.jpg").write_bytes((root / "plain" / "plane_1.jpg").read_bytes())
    (root / "broken" / "plane_1.jpg").write_bytes((root / "plain" / "plane_0.jpg").read_bytes())
    (root / "broken.html").write_text(PAGE.replace("export/", "broken/") % {"w": W, "h": H})
    handler = functools.partial(_Quiet, directory=os.fspath(root))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    yield root, f"http://127.0.0.1:{server.server_address[1]}"
    server.shutdown()
    server.server_close()


@pytest.fixture(scope="module")
def browser():
    with launch() as b:
        yield b


def openlime_images(browser, url, lights):
    """The canvas (h, w, 3) read back after ``layer.setLight([x, y], 0)`` for each light."""
    from PIL import Image

    page = browser.new_page(viewport={"width": W + 20, "height": H + 20}, device_scale_factor=1)
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    try:
        page.goto(url)
        page.wait_for_function("window.limeReady === true", timeout=60_000)
        page.wait_for_timeout(1000)
        out = []
        for l in lights:
            page.evaluate(
                "([x, y]) => { window.layer.setLight([x, y], 0); window.lime.redraw(); }", [float(l[0]), float(l[1])]
            )
            # two animation frames: the light's uniforms, then the draw
            page.evaluate("() => new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")
            page.wait_for_timeout(150)
            data = page.evaluate("() => document.querySelector('.openlime canvas').toDataURL('image/png')")
            im = Image.open(_io.BytesIO(base64.b64decode(data.split(",", 1)[1]))).convert("RGB")
            out.append(np.asarray(im, dtype=np.float64))
        assert not errors, errors
        return np.stack(out)
    finally:
        page.close()


def linbtf_decoding(folder, lights):
    from linbtf.io.relight import read_relight

    return 255.0 * np.clip(read_relight(folder).evaluate(lights), 0, 1)


def test_openlime_shows_the_export_as_linbtf_decodes_it(site, browser):
    root, base = site
    lights = np.concatenate([LIGHTS[[0, 3, 12, 30]], UNMEASURED])
    shown = openlime_images(browser, f"{base}/plain.html", lights)
    assert shown.shape[1:3] == (H, W)
    want = linbtf_decoding(root / "plain", lights)
    scores = [psnr255(s, w) for s, w in zip(shown, want)]
    assert min(scores) >= 35.0, scores
    # Negative control: swapped planes in the same client are visibly another image.
    broken = openlime_images(browser, f"{base}/broken.html", lights[:3])
    assert max(psnr255(s, w) for s, w in zip(broken, want[:3])) < min(scores) - 10, scores


def test_openlime_relights_an_rbf_fit_as_linbtf_does(site, browser, model):
    root, base = site
    shown = openlime_images(browser, f"{base}/smooth.html", UNMEASURED)
    exposure = json.loads((root / "smooth" / "info.json").read_text())["linbtf"]["exposure"]
    want = np.stack(
        [255.0 * srgb_encode(exposure * texture(model, l, [0, 0, 1.0], method="smooth")) for l in UNMEASURED]
    )
    fit = [psnr255(s, w) for s, w in zip(shown, want)]
    plain = openlime_images(browser, f"{base}/plain.html", UNMEASURED)
    unfitted = [psnr255(s, w) for s, w in zip(plain, want)]
    assert min(fit) >= 35.0, (fit, unfitted)
    assert np.mean(fit) > np.mean(unfitted), (fit, unfitted)
