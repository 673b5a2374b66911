"""Figures of BTFs and their linear models (matplotlib, written as PNG).

Each function draws one figure and returns the matplotlib ``Figure``; the
caller saves it (:func:`save`). Textures are shown tone-mapped to sRGB with one
exposure per figure, so reference and reconstruction are comparable by eye.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence

import numpy as np

from ..btf import Btf
from ..color import tonemap
from ..model import ChannelModel, LinearModel
from ..sampling import Sampling
from .sphere import render_sphere

__all__ = [
    "pyplot",
    "save",
    "abrdf_image",
    "eigen_abrdfs",
    "spectra",
    "reconstructions",
    "material_views",
    "basis_errors",
    "open_questions",
]


def pyplot():
    """``matplotlib.pyplot`` on the non-interactive Agg backend (unless one is already chosen).

    The one place linbtf's figures get pyplot from (the report, experiment and
    workflow figures), so that none opens a window or needs a display.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def save(fig, path: str | os.PathLike, *, dpi: int = 110) -> None:
    """Write a figure as PNG and release it."""
    from .._atomic import atomic_write

    plt = pyplot()
    with atomic_write(path) as fh:
        fig.savefig(fh, format="png", dpi=dpi, bbox_inches="tight")
    plt.close(fig)


def abrdf_image(values: np.ndarray, sampling: Sampling) -> np.ndarray:
    """Lay an ABRDF (one value per angle pair) out as an image.

    On a tensor-product sampling, row ``v`` of the image is view ``v`` and
    column ``l`` light ``l`` (directions in ring order, so bands show the
    rings); any other sampling is wrapped into a near-square image padded
    with NaN.

    Parameters
    ----------
    values : ndarray, shape (n,)
    sampling : Sampling

    Returns
    -------
    ndarray, shape (nV, nL) or (rows, cols)
    """
    values = np.asarray(values, dtype=np.float64)
    if sampling.grid is not None:
        nl, nv = sampling.grid
        return values.reshape(nv, nl)
    cols = int(np.ceil(np.sqrt(values.size)))
    out = np.full(cols * int(np.ceil(values.size / cols)), np.nan)
    out[: values.size] = values
    return out.reshape(-1, cols)


def eigen_abrdfs(cm: ChannelModel, sampling: Sampling, *, count: int = 8, title: str = "") -> object:
    """The leading basis vectors (eigen-ABRDFs) as images (the paper's Figure 1)."""
    plt = pyplot()
    count = min(count, cm.rank)
    cols = min(4, count)
    rows = int(np.ceil(count / cols))
    # Constrained layout gives each panel's colour bar and its tick labels their own room (tight_layout
    # ignores them, and the labels ran into the next panel).
    fig, axes = plt.subplots(rows, cols, figsize=(2.9 * cols, 2.6 * rows), squeeze=False, layout="constrained")
    for i, ax in enumerate(axes.flat):
        ax.axis("off")
        if i >= count:
            continue
        img = abrdf_image(cm.U[:, i], sampling)
        lim = np.nanmax(np.abs(img)) or 1.0
        im = ax.imshow(img, cmap="RdBu_r", vmin=-lim, vmax=lim, interpolation="nearest")
        ax.set_title(f"u{i + 1}  (s = {cm.S[i]:.3g})", fontsize=8)
        # Each vector has its own symmetric scale (unit norm, signs arbitrary): a bar per panel says which.
        cb = fig.colorbar(im, ax=ax, fraction=0.046, pad=0.02)
        cb.ax.tick_params(labelsize=6)
    if sampling.grid is not None:
        fig.supxlabel("x: light index, y: view index (rings from the pole outwards)", fontsize=8)
    fig.suptitle(title or "Eigen-ABRDFs", fontsize=10)
    return fig


def spectra(models: Mapping[str, ChannelModel], *, title: str = "") -> object:
    """Singular value spectra and relative error against rank, one line per material."""
    plt = pyplot()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.8))
    for name, cm in models.items():
        s = cm.spectrum if cm.spectrum is not None else cm.S
        a1.semilogy(np.arange(1, s.size + 1), s / s[0], lw=1, label=name)
        curve = cm.error_curve()
        a2.loglog(np.arange(1, curve.size), np.maximum(curve[1:], 1e-8), lw=1, label=name)
    a1.set_xlabel("index i")
    a1.set_ylabel("sigma_i / sigma_1")
    a1.set_title("singular value spectrum")
    a2.set_xlabel("rank k")
    a2.set_ylabel("relative error ||B - B_k|| / ||B||")
    a2.set_title("truncated-SVD error (Eckart-Young)")
    for a in (a1, a2):
        a.grid(True, which="both", alpha=0.3)
    a2.legend(fontsize=7, ncol=2)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def reconstructions(
    btf: Btf, model: LinearModel, ranks: Sequence[int], pairs: Sequence[int], *, title: str = ""
) -> object:
    """Reference and reconstructed textures side by side (the paper's Figure 4).

    Rows are angle pairs; the first column is the reference, the others the
    model truncated to each rank, decoded to RGB and tone-mapped with the
    reference's exposure.
    """
    plt = pyplot()
    ref = btf.to_color_model("rgb")
    recs = [model.truncate(k).reconstruct().to_color_model("rgb") for k in ranks]
    exposure = 1.0 / max(float(np.percentile(ref.data, 99.5)), 1e-12)
    # Beside each reconstruction its error map: per texel ||rec - ref|| / ||ref|| over RGB, one scale for all.
    errs = {}
    for p in pairs:
        a = ref.texture(p).astype(np.float64)
        norm = np.linalg.norm(a, axis=-1)
        for k, rec in zip(ranks, recs):
            errs[p, k] = np.linalg.norm(rec.texture(p) - a, axis=-1) / np.maximum(norm, 1e-12)
    top = max(float(np.percentile(np.concatenate([e.ravel() for e in errs.values()]), 99.5)), 1e-12)
    ncol = 1 + 2 * len(ranks)
    fig, axes = plt.subplots(len(pairs), ncol, figsize=(1.9 * ncol + 0.8, 2.1 * len(pairs)), squeeze=False)
    s = btf.sampling
    for r, p in enumerate(pairs):
        images = [ref.texture(p)]
        labels = ["reference"]
        for k, rec in zip(ranks, recs):
            images += [rec.texture(p), errs[p, k]]
            labels += [f"rank {k}", f"error, rank {k}"]
        for c, (img, lab) in enumerate(zip(images, labels)):
            ax = axes[r, c]
            if img.ndim == 2:
                err_im = ax.imshow(img, cmap="magma", vmin=0, vmax=top, interpolation="nearest")
            else:
                ax.imshow(tonemap(img, exposure=exposure), interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            if r == 0:
                ax.set_title(lab, fontsize=8)
        axes[r, 0].set_ylabel(
            f"l {np.rad2deg(s.light_theta[p]):.0f}/{np.rad2deg(s.light_phi[p]):.0f}\n"
            f"v {np.rad2deg(s.view_theta[p]):.0f}/{np.rad2deg(s.view_phi[p]):.0f}",
            fontsize=7,
        )
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    cb = fig.colorbar(err_im, ax=axes.ravel().tolist(), fraction=0.02, pad=0.01)
    cb.set_label("relative RGB error per texel (top: 99.5th percentile)", fontsize=7)
    cb.ax.tick_params(labelsize=6)
    return fig


#: Sphere images of :func:`material_views`: side in pixels, and the margin around the unit disk.
SPHERE_SIDE = 160
SPHERE_MARGIN = 1.1


def sphere_panel(btf: Btf, *, size: int = SPHERE_SIDE, margin: float = SPHERE_MARGIN) -> tuple[np.ndarray, np.ndarray]:
    """A material's sphere as a displayable sRGB image with a margin, and the disk it fills.

    Returns
    -------
    image : ndarray, shape (S, S, 3)
        The sphere of :func:`~linbtf.report.render.render_sphere` (tone-mapped, its own exposure) centred
        in an ``S = round(size * margin)`` square; outside the disk the figure's white.
    disk : ndarray of bool, shape (S, S)
        The pixels of the sphere (lit or not): a centred disk of diameter ``size``.
    """
    sphere = render_sphere(btf, size=size)
    exposure = 1.0 / max(float(np.percentile(sphere[sphere > 0], 99)) if (sphere > 0).any() else 1.0, 1e-12)
    side = round(size * margin)
    lo = (side - size) // 2
    image = np.ones((side, side, 3))
    t = (np.arange(size) + 0.5) / size * 2 - 1
    inside = np.add.outer(t**2, t**2) < 1  # the render's own disk test
    disk = np.zeros((side, side), dtype=bool)
    disk[lo : lo + size, lo : lo + size] = inside
    # The unlit side stays dark but distinct from the white ground, so the sphere reads round.
    image[disk] = np.maximum(tonemap(sphere, exposure=exposure)[inside], 0.06)
    return image, disk


def material_views(btfs: Sequence[Btf], columns: int = 3) -> object:
    """A rendered sphere and a frontal texture of each material.

    Every panel is square and shown at equal aspect: each sphere is a centred disk with a margin, on
    the figure's white, its outline drawn (the unlit side is dark).
    """
    from matplotlib.patches import Circle

    plt = pyplot()
    rows = int(np.ceil(len(btfs) / columns))
    fig, axes = plt.subplots(
        rows, 2 * columns, figsize=(3.4 * columns, 1.9 * rows), squeeze=False, layout="constrained"
    )
    for ax in axes.flat:
        ax.axis("off")
    for i, b in enumerate(btfs):
        r, c = divmod(i, columns)
        image, _ = sphere_panel(b)
        side = image.shape[0]
        ax = axes[r, 2 * c]
        ax.imshow(image, extent=(0, side, side, 0), interpolation="antialiased")
        ax.add_patch(Circle((side / 2, side / 2), SPHERE_SIDE / 2, fill=False, lw=0.6, ec="0.45"))
        ax.set_xlim(0, side)
        ax.set_ylim(side, 0)
        ax.set_aspect("equal")
        ax.set_title(b.name, fontsize=8)
        front = b.to_color_model("rgb").texture(b.sampling.nearest([0.45, 0.3, 0.84], [0, 0, 1]))
        axes[r, 2 * c + 1].imshow(tonemap(front), interpolation="nearest")
        axes[r, 2 * c + 1].set_aspect("equal")
        axes[r, 2 * c + 1].set_title("texture, view 0", fontsize=7)
    return fig


def basis_errors(results: dict) -> object:
    """Average projection error of class and global bases against basis size (the paper's Figure 3).

    ``results`` is the dictionary of :func:`linbtf.experiments.bases.run`, with
    each kind's ``class_curve`` and ``global_curve`` (error for sizes 1..K).
    """
    plt = pyplot()
    kinds = list(results["kinds"])
    fig, axes = plt.subplots(1, len(kinds), figsize=(4.2 * len(kinds), 3.6), squeeze=False, sharey=True)
    for ax, kind in zip(axes[0], kinds):
        e = results["kinds"][kind]
        for which in ("class", "global"):
            curve = e[which + "_curve"]
            ax.loglog(np.arange(1, len(curve) + 1), curve, label=f"{which} basis")
        ax.axhline(e["reference_error"], color="k", ls="--", lw=1, label=f"own rank-{results['reference_rank']} SVD")
        for which, style in (("class", "C0"), ("global", "C1")):
            km = e[which]["size_matching_reference"]
            if km:
                ax.axvline(km, color=style, ls=":", lw=1)
        ax.set_title(kind)
        ax.set_xlabel("basis size k")
        ax.grid(True, which="both", alpha=0.3)
    axes[0, 0].set_ylabel("relative projection error")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"{results['sampling']} (n = {results['n']}), log Y, {results['rounds']} rounds", fontsize=10)
    fig.tight_layout()
    return fig


def open_questions(res: dict) -> object:
    """Three panels for :func:`linbtf.experiments.open_questions.run`."""
    plt = pyplot()
    fig, (a, b, c) = plt.subplots(1, 3, figsize=(14, 3.8))
    ts = res["training_size"]
    for k, errs in ts["error"].items():
        a.semilogy(ts["materials"], errs, "o-", label=f"k = {k}")
    a.set_xlabel("training materials")
    a.set_ylabel("mean relative projection error")
    a.set_title("global basis vs training-set size")
    a.legend(fontsize=8)
    cl = res["clustering"]
    sizes = [int(s) for s in cl["hand_made_error"]]
    b.loglog(sizes, list(cl["hand_made_error"].values()), "o-", label="hand-made kinds")
    b.loglog(sizes, list(cl["automatic_error"].values()), "s--", label="automatic clusters")
    b.set_xlabel("basis size k")
    b.set_title(f"class bases (cluster purity {cl['cluster_purity']:.2f})")
    b.legend(fontsize=8)
    sc = res["scale"]
    for f in sc["factors"]:
        e = sc["global_basis_error"][str(f)]
        c.loglog([int(s) for s in e], list(e.values()), "o-", label=f"downsampled {f}x")
    c.set_xlabel("basis size k")
    c.set_title("full-resolution global basis, coarser data")
    c.legend(fontsize=8)
    for ax in (a, b, c):
        ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    return fig
