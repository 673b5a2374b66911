"""Figures of the multiplexed-acquisition experiment (:mod:`linbtf.experiments.multiplex`)."""

from __future__ import annotations

import numpy as np

from ..acquisition.multiplex.demux import predicted_gain
from .figures import pyplot

__all__ = ["gain_figure", "time_figure", "figure6"]


def gain_figure(gain: dict):
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    orders = [int(n) for n in gain["signal_independent"]]
    nn = np.linspace(min(orders), max(orders), 200)
    ax = axes[0]
    ax.plot(nn, predicted_gain(nn), "k-", lw=1, label="(n+1) / (2 sqrt n)")
    ax.plot(orders, [gain["signal_independent"][str(n)]["measured"] for n in orders], "o", label="measured")
    ax.set_xscale("log")
    ax.set_xlabel("S-matrix order n")
    ax.set_ylabel("noise std: single / demultiplexed")
    ax.set_title("signal-independent noise")
    ax.legend()
    ax = axes[1]
    for n in orders:
        e = gain["photon"][str(n)]
        (line,) = ax.plot(e["chi"], e["predicted"], "-", lw=1)
        ax.plot(e["chi"], e["measured"], "o", color=line.get_color(), ms=4, label=f"n = {n}")
    ax.axhline(1.0, color="k", lw=0.8, ls=":")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("chi = single-light photon variance / read+quantisation variance")
    ax.set_ylabel("gain")
    ax.set_title("photon noise (Ratner and Schechner 2007): lines theory, dots measured")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def time_figure(times: dict):
    plt = pyplot()
    mats = times["materials"]
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    ax = axes[0]
    colours = {"wood": "tab:brown", "leather": "tab:red", "fabric": "tab:blue"}
    for e in mats.values():
        col = colours.get(e["kind"], "tab:gray")
        ts = np.asarray(e["time"]["single"]) / e["reference_time"]
        tm = np.asarray(e["time"]["multiplexed"]) / e["reference_time"]
        ax.plot(ts, e["error"]["single"], ":", color=col, lw=0.8)
        ax.plot(tm, e["error"]["multiplexed+project"], "--", color=col, lw=0.8)
        ax.plot(tm, e["error"]["multiplexed+auto"], "-", color=col, lw=1)
    ax.plot([], [], "k:", label="single light, raw")
    ax.plot([], [], "k--", label="multiplexed + projection")
    ax.plot([], [], "k-", label="multiplexed + auto (ours)")
    for kd, col in colours.items():
        ax.plot([], [], "s", color=col, label=kd)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("acquisition time / single-light time at full exposure")
    ax.set_ylabel("relative error (linear Y)")
    ax.legend(fontsize=7)
    ax = axes[1]
    names = list(mats)
    x = np.arange(len(names))
    for j, (meth, lab) in enumerate(
        (
            ("single+project", "single + projection"),
            ("multiplexed+project", "multiplexed + projection"),
            ("multiplexed+auto", "multiplexed + auto"),
        )
    ):
        vals = [mats[nm]["time_fraction"][meth] for nm in names]
        h = [v if v is not None else 1.0 for v in vals]
        bars = ax.bar(x + (j - 1) * 0.27, h, 0.27, label=lab)
        for b, v in zip(bars, vals):
            if v is None:
                b.set_hatch("//")
                b.set_alpha(0.35)
    ax.set_xticks(x)
    ax.set_xticklabels(names, rotation=60, fontsize=7)
    ax.set_yscale("log")
    ax.set_ylabel("time at equal error / single-light time")
    ax.set_title(f"hatched: fails (never within {times['tolerance']:.0%} of the reference)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def figure6(panel: dict, title: str):
    """Demultiplexed, ground-truth and denoised textures side by side (the paper's Figure 6)."""
    plt = pyplot()
    keys = ["multiplexed", "ground truth", "multiplexed+project", "multiplexed+auto"]
    labels = ["demultiplexed", "ground truth", "denoised: projection", "denoised: auto (ours)"]
    imgs = []
    for key in keys:
        v = np.asarray(panel["images"][key], dtype=np.float64)
        if "pixels" in panel:
            h, w = panel["image_shape"]
            img = np.full(h * w, np.nan)
            img[np.asarray(panel["pixels"])] = v
            img = img.reshape(h, w)
        else:
            img = v.reshape(panel["shape"])
        imgs.append(img)
    gt = imgs[1]
    lo, hi = np.nanpercentile(gt, 1), np.nanpercentile(gt, 99.5)
    fig, axes = plt.subplots(1, 4, figsize=(13, 3.6))
    for ax, img, lab in zip(axes, imgs, labels):
        ax.imshow(
            np.clip((img - lo) / (hi - lo), 0, 1) ** (1 / 2.2), cmap="gray", vmin=0, vmax=1, interpolation="nearest"
        )
        ax.set_title(lab, fontsize=9)
        ax.axis("off")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig
