"""How closely OpenLIME relights linbtf's Relight export, with and without the rbf fit (quality, not speed).

rti-lion (/work/shared/data/rti-lion, 240 lights, 64 x 43): every 5th light held out, a rank-9 RGB model
fitted on the rest, then ``write_relight`` (9 or 27 planes, JPEG 95) without a method (the basis at each
measured light is that light's image: Relight's convention) and with ``method="smooth"`` (the basis
samples fitted so that OpenLIME's blend reproduces linbtf's smooth model). Each folder is decoded as
OpenLIME computes it (:meth:`linbtf.io.relight.RelightFolder.evaluate`; the browser test
tests/test_openlime.py shows the real client equals that decoding to >= 50 dB) at the training and the
held-out lights, and compared in 8-bit sRGB with (a) linbtf's own smooth prediction, (b) the photographs.
Each model records the smoother its photographs choose (:func:`linbtf.render.record_smooth_choice`), as
``linbtf fit`` and ``linbtf view`` make it.

psm (/work/shared/data/psm, 12 lights, masked): each object's rank-9 RGB model on all 12 lights, the same
exports, compared with linbtf's smooth prediction at the 12 lights and at 27 unmeasured ones (rings at
theta 15, 30 and 45 degrees), inside the mask. With so few lights the rbf fit adds basis samples
(linbtf.view.relight.openlime_samples).

    PYTHONPATH=src python benchmarks/relight_rbf.py
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

import linbtf
from linbtf.color import srgb_encode
from linbtf.io.photographs import import_photographs
from linbtf.io.relight import read_relight
from linbtf.render import record_smooth_choice, texture
from linbtf.view import write_relight


def psnr(a, b) -> float:
    return float(10 * np.log10(255.0**2 / np.mean((np.asarray(a) - np.asarray(b)) ** 2)))


#: The four exports compared: (planes, method); method None is Relight's convention (samples = images).
EXPORTS = ((9, None), (9, "smooth"), (27, None), (27, "smooth"))
LABELS = [f"{planes} pl, " + ("samples" if method is None else "rbf fit") for planes, method in EXPORTS]
VIEW = [0.0, 0.0, 1.0]


def smooth_images(model, lights) -> np.ndarray:
    """linbtf's smooth prediction at ``lights`` in 8-bit sRGB units, (L, h, w, 3)."""
    return np.stack([255.0 * srgb_encode(texture(model, light, VIEW, method="smooth")) for light in lights])


def decoded(model, light_sets):
    """Per export of :data:`EXPORTS`, in turn (one in memory at a time): OpenLIME's decoding of the folder
    at each light set, 0-255 (L, H, W, 3)."""
    with tempfile.TemporaryDirectory() as d:
        for planes, method in EXPORTS:
            folder = Path(d) / f"{planes}-{method}"
            write_relight(model, folder, planes=planes, quality=95, exposure=1.0, method=method)
            f = read_relight(folder)
            yield [255.0 * np.clip(f.evaluate(lights), 0, 1) for lights in light_sets]


def main() -> int:
    lion = import_photographs("/work/shared/data/rti-lion")
    test = np.arange(0, lion.n, 5)
    train = np.setdiff1d(np.arange(lion.n), test)
    sub = lion.subset(train)
    model = record_smooth_choice(linbtf.fit(sub, 9, color_model="rgb"), sub)  # as `linbtf fit` makes it
    h, w = lion.shape
    photos = 255.0 * srgb_encode(lion.to_color_model("rgb").data.transpose(1, 2, 0).reshape(lion.n, h, w, 3))
    L = lion.sampling.light
    ours = [smooth_images(model, L[train]), smooth_images(model, L[test])]  # once, for every export
    print("rti-lion, rank 9 rgb on 192 lights, 48 held out; PSNR (dB, 8-bit sRGB) of OpenLIME's decoding")
    print(f"{'export':<18}{'vs linbtf, train':>18}{'vs linbtf, held':>18}{'vs photos, held':>18}")
    for label, (at_train, at_test) in zip(LABELS, decoded(model, [L[train], L[test]])):
        row = [psnr(at_train, ours[0]), psnr(at_test, ours[1]), psnr(at_test, photos[test])]
        print(f"{label:<18}" + "".join(f"{v:>18.2f}" for v in row))
    print(f"{'linbtf smooth':<18}{'':>18}{'':>18}{psnr(ours[1], photos[test]):>18.2f}")
    psm()
    return 0


def _rings(spec):
    out = []
    for theta, count in spec:
        t, p = np.radians(theta), 2 * np.pi * (np.arange(count) + 0.25) / count
        out.append(np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.full(count, np.cos(t))], axis=1))
    return np.concatenate(out)


def psm() -> None:
    from linbtf.workflows.layout import to_image

    root = Path("/work/shared/data/psm")
    unmeasured = _rings(((15, 6), (30, 9), (45, 12)))
    print("\npsm, rank 9 rgb on all 12 lights; PSNR (dB, 8-bit sRGB) of OpenLIME's decoding against linbtf smooth,")
    print("inside the mask, at the 12 lights / at 27 unmeasured ones")
    print(f"{'object':<8}" + "".join(f"{lab:>20}" for lab in LABELS))
    for name in ("buddha", "cat", "gray", "horse", "owl", "rock"):
        btf = import_photographs(root, object=name)
        model = record_smooth_choice(linbtf.fit(btf, 9, color_model="rgb"), btf)
        mask = to_image(np.ones(btf.shape[0] * btf.shape[1]), btf) > 0
        light_sets = [btf.sampling.light, unmeasured]
        # the model's columns are the mask's pixels: laid into the image, then read inside the mask
        ours = [
            np.stack([to_image(im.reshape(-1, 3), btf) for im in smooth_images(model, Ls)])[:, mask]
            for Ls in light_sets
        ]
        cells = []
        for shown in decoded(model, light_sets):
            vals = [psnr(s[:, mask], o) for s, o in zip(shown, ours)]
            cells.append(f"{vals[0]:.2f} / {vals[1]:.2f}")
        print(f"{name:<8}" + "".join(f"{c:>20}" for c in cells))


if __name__ == "__main__":
    sys.exit(main())
