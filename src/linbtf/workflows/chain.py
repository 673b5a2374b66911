"""One's own photographs from folder to comparison: import -> fit -> export -> compare, in one call.

What the README's "your own photographs" section runs on the command line
and what ``make demo``'s report shows for one psm object.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

__all__ = ["photograph_chain", "chain_figure"]


def photograph_chain(
    folder: str | os.PathLike, out: str | os.PathLike, *, ranks=(3, 6), object: str | None = None, light=None
) -> dict:
    """Import a folder, fit it at each rank, export measured and modelled textures, compare them.

    Parameters
    ----------
    folder : path-like
        Any layout :func:`linbtf.io.import_photographs` reads.
    out : path-like
        Folder for ``photographs.npz``, ``model.npz`` (the largest rank),
        the exported PNGs and the error maps.
    ranks : sequence of int
        Model ranks (the default colour model, log Y and chroma).
    object : str, optional
        psm object.
    light : array_like (3,), optional
        An unmeasured light direction to export the model at, interpolated
        (default: between the first two lights).

    Returns
    -------
    dict
        ``btf``, ``model`` (objects), ``comparisons`` (rank -> Comparison),
        ``exports`` (what :func:`linbtf.workflows.export` wrote), ``files``.
    """
    from .. import io
    from ..model import fit
    from ..render import record_smooth_choice
    from .comparison import compare
    from .export import export

    out = Path(out)
    btf = io.import_photographs(folder, object=object)
    files = {"photographs": io.write(out / "photographs.npz", btf)}
    model = record_smooth_choice(fit(btf, max(ranks)), btf)
    files["model"] = io.write(out / "model.npz", model)
    comparisons = {k: compare(btf, model, rank=k) for k in ranks}
    if light is None:
        light = btf.sampling.light[0] + btf.sampling.light[1]
        light = light / np.linalg.norm(light)
    exports = {"measured": export(btf, out / "measured.png", light=0, view=0).images[0]}
    exposure = exports["measured"]["exposure"]
    for k in ranks:
        exports[f"rank {k}"] = export(model, out / f"rank{k}.png", light=0, view=0, rank=k, exposure=exposure).images[0]
    exports["interpolated"] = export(model, out / "interpolated.png", light=light, view=0, exposure=exposure).images[0]
    comparisons[max(ranks)].write_maps(out / "maps")
    return {"btf": btf, "model": model, "comparisons": comparisons, "exports": exports, "files": files}


def chain_figure(result: dict, *, title: str = ""):
    """Measured texture, each rank's reconstruction and its error map (masked data in its image)."""
    from ..color import srgb_encode
    from ..render import texture
    from ..report.figures import pyplot
    from .layout import to_image

    plt = pyplot()
    btf, model, comps = result["btf"], result["model"], result["comparisons"]
    light, view = btf.sampling.light[0], btf.sampling.view[0]
    ref = to_image(texture(btf, light, view, method="nearest").reshape(-1, 3), btf)
    exposure = result["exports"]["measured"]["exposure"]
    ranks = sorted(comps)
    errs = {k: to_image(comps[k].texel_errors, btf, fill=np.nan) for k in ranks}
    top = max(float(np.nanpercentile(e, 99.5)) for e in errs.values())
    ncol = 1 + 2 * len(ranks)
    h, w = ref.shape[:2]
    fig, axes = plt.subplots(1, ncol, figsize=(2.6 * ncol, 2.6 * h / w + 0.8), squeeze=False, layout="constrained")
    axes = axes[0]
    # Outside the mask the error maps are grey, not the page's white: every panel is the same framed rectangle
    # as the photographs beside it (on white, the maps looked smaller than the photographs).
    cmap = pyplot().get_cmap("magma").with_extremes(bad="0.55")
    axes[0].imshow(srgb_encode(ref * exposure))
    axes[0].set_title("measured (light 0)", fontsize=8)
    for i, k in enumerate(ranks):
        rec = to_image(np.maximum(texture(model, light, view, rank=k, method="nearest"), 0).reshape(-1, 3), btf)
        axes[1 + 2 * i].imshow(srgb_encode(rec * exposure))
        axes[1 + 2 * i].set_title(f"rank {k} (RGB error {comps[k].relative_error['RGB']:.3f})", fontsize=8)
        im = axes[2 + 2 * i].imshow(errs[k], cmap=cmap, vmin=0, vmax=top, interpolation="nearest")
        axes[2 + 2 * i].set_title(f"error per texel, rank {k}", fontsize=8)
    for ax in axes:
        ax.set_axis_off()
    fig.suptitle(title, fontsize=10)
    cb = fig.colorbar(im, ax=list(axes), fraction=0.02, pad=0.01)
    # Two short lines: a label longer than the panels' height would stretch the saved figure.
    cb.set_label(f"relative RGB error, {btf.n} lights\n(top: 99.5th pct.; grey: outside the mask)", fontsize=7)
    cb.ax.tick_params(labelsize=6)
    return fig
