"""
Relight at a light that was never measured
==========================================

:func:`linbtf.render.texture` evaluates a model straight from its factors at
any light and view: it blends the basis rows of the (up to 9) nearest
measured pairs with barycentric weights, then decodes log Y and chroma to
linear RGB. This example fits a leather, shows it at a measured light, at an
unmeasured light between measured ones (interpolated) and at the nearest
measured pair.
"""

import matplotlib.pyplot as plt
import numpy as np

import linbtf
from linbtf.render import PairInterpolator, texture

s = linbtf.sampling.ubo2003()
btf = linbtf.synth.material("leather", 24, sampling=s, rng=1)
model = linbtf.fit(btf, 16)                                   # every channel, in (log Y, U/Y, V/Y)

view = [0.0, 0.0, 1.0]                                        # straight down the normal


def direction(theta_deg, phi_deg):
    t, p = np.radians(theta_deg), np.radians(phi_deg)
    return [np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)]


measured = direction(30, 0)      # on a ring of the sampling (rings at 0, 15, 30, ... degrees)
between = direction(37.5, 10)    # between two rings and off the measured azimuths
rows, weights = PairInterpolator(s).weights(between, view)
print("rows", rows, "weights", np.round(weights, 3))

images = {
    "measured light (30, 0)": texture(model, measured, view),
    "interpolated (37.5, 10)": texture(model, between, view),
    "nearest pair to (37.5, 10)": texture(model, between, view, method="nearest"),
}
peak = np.percentile(np.concatenate([im.ravel() for im in images.values()]), 99.5)
fig, axes = plt.subplots(1, 3, figsize=(9, 3.3))
for ax, (title, img) in zip(axes, images.items()):
    ax.imshow(np.clip(img / peak, 0, 1) ** (1 / 2.2))         # a display gamma, one exposure for all
    ax.set_title(title, fontsize=9)
    ax.axis("off")
fig.tight_layout()
