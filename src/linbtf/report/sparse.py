"""Figures of the sparse-acquisition experiment (:mod:`linbtf.experiments.sparse`)."""

from __future__ import annotations

import numpy as np

from .figures import pyplot

__all__ = ["texture_figure", "curves_figure", "kappa_figure", "figure_pairs"]

#: Line styles of the methods (those absent from a panel are skipped).
STYLES = {
    "pinv": "C0-o",
    "tikhonov": "C1-s",
    "map": "C2-^",
    "patch": "C3-D",
    "naive": "C7--x",
    "ptm": "C4-.v",
    "hsh2": "C5-.<",
    "hsh3": "C6-.>",
}


def figure_pairs(sampling, rows) -> list[int]:
    """Two unmeasured angle pairs to show: the nearest to a near-frontal and to an oblique configuration.

    Parameters
    ----------
    sampling : Sampling
    rows : array_like of int
        The measured rows (never shown).

    Returns
    -------
    list of int
        Up to two row indices of ``sampling``.
    """
    measured = set(int(r) for r in rows)
    out = []
    for light, view in (([0.3, 0.2, 0.93], [0.0, 0.0, 1.0]), ([0.8, -0.3, 0.52], [-0.3, 0.2, 0.93])):
        light, view = np.asarray(light), np.asarray(view)
        d = ((sampling.light - light / np.linalg.norm(light)) ** 2).sum(1) + (
            (sampling.view - view / np.linalg.norm(view)) ** 2
        ).sum(1)
        for r in np.argsort(d):
            if int(r) not in measured:
                out.append(int(r))
                break
    return out


def texture_figure(panels: dict, shape, pairs, sampling, title: str):
    """Reference and reconstructed log Y textures: one row per (kind, pair), one column per method."""
    plt = pyplot()
    names = ["reference"] + list(next(iter(panels.values()))[1])
    rows = [(kind, p) for kind in panels for p in pairs[kind]]
    fig, axes = plt.subplots(len(rows), len(names), figsize=(1.9 * len(names), 1.95 * len(rows)), squeeze=False)
    for r, (kind, p) in enumerate(rows):
        ref, recs = panels[kind]
        images = [ref[p]] + [recs[nm][p] for nm in names[1:]]
        lo, hi = np.percentile(ref[p], [0.5, 99.5])
        h, w = shape[kind]
        for c, (img, lab) in enumerate(zip(images, names)):
            ax = axes[r, c]
            ax.imshow(np.asarray(img).reshape(h, w), cmap="gray", vmin=lo, vmax=hi, interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            if r == 0:
                ax.set_title(lab, fontsize=9)
        s = sampling[kind]
        axes[r, 0].set_ylabel(
            f"{kind}\nl {np.rad2deg(s.light_theta[p]):.0f}/{np.rad2deg(s.light_phi[p]):.0f} "
            f"v {np.rad2deg(s.view_theta[p]):.0f}/{np.rad2deg(s.view_phi[p]):.0f}",
            fontsize=7,
        )
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def curves_figure(res: dict):
    plt = pyplot()
    groups = list(res["synthetic"]["kinds"])
    real = [
        (label, res[key])
        for key, label in (("psm", "psm (real, mean of 6)"), ("rti_lion", "rti-lion (real)"))
        if res.get(key)
    ]
    ncol = len(groups) + len(real)
    fig, axes = plt.subplots(1, ncol, figsize=(3.3 * ncol, 3.4), squeeze=False, sharey=False)
    styles = STYLES
    panels = [(k, res["synthetic"]["kinds"][k]) for k in groups] + real
    for ax, (label, e) in zip(axes[0], panels):
        fr = np.array(e["fractions"]) * 100
        for mth, st in styles.items():
            if mth in e["curves"]:
                y = np.array([np.nan if v is None else v for v in e["curves"][mth]], dtype=float)
                ax.semilogy(fr, y, st, ms=3, lw=1, label=mth)
        if e.get("projection_error") is not None:
            ax.axhline(e["projection_error"], color="k", ls=":", lw=1, label="basis floor")
        ax.axvline(6, color="0.6", lw=0.8)
        ax.set_title(label, fontsize=9)
        ax.set_xscale("log")
        ax.set_xlabel("images measured (%)")
        ax.grid(True, which="both", alpha=0.3)
    axes[0, 0].set_ylabel("relative error (log Y)")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    return fig


def kappa_figure(res: dict):
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(4.6, 3.4))
    for i, (kind, e) in enumerate(res["synthetic"]["kinds"].items()):
        fr = np.array(e["fractions"]) * 100
        ax.semilogy(fr, e["kappa_greedy"], f"C{i}-", lw=1.2, label=f"{kind} greedy")
        ax.semilogy(fr, e["kappa_random"], f"C{i}:", lw=1.2)
    ax.set_xlabel("images measured (%)")
    ax.set_ylabel("kappa(M U), whole basis")
    ax.set_title("greedy (solid) vs random (dotted) selection", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig
