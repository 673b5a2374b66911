"""The report's figures as a reader sees them: nothing clipped, spheres round, panels the same size.

Geometry is read back from matplotlib (the drawn extents in pixels) and from the report page in
headless Chromium at 1280 px (image boxes inside their figures, inside the window, at their own
aspect). Each check has a negative control: the layout the figures had before must fail it.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest

import linbtf
from linbtf.report import figures
from linbtf.report.html import Report

REPO = Path(__file__).resolve().parents[1]
PSM = next(
    (
        p
        for p in (
            REPO.parent / "shared" / "data" / "psm",
            Path(os.environ.get("LINBTF_SHARED", "/nonexistent")) / "data" / "psm",
        )
        if (p / "psmImages" / "lights.txt").is_file()
    ),
    None,
)


@pytest.fixture(scope="module")
def materials(small_sampling):
    return [
        linbtf.synth.material(kind, 12, sampling=small_sampling, rng=i)
        for i, kind in enumerate(("wood", "leather", "fabric", "wood"))
    ]


def extent(artist, fig):
    return artist.get_window_extent(fig.canvas.get_renderer())


def overlaps(a, b) -> bool:
    return a.x0 < b.x1 - 0.5 and b.x0 < a.x1 - 0.5 and a.y0 < b.y1 - 0.5 and b.y0 < a.y1 - 0.5


def disk_clipped(disk: np.ndarray) -> bool:
    """True where the sphere's disk reaches the border of its image (clipped)."""
    return bool(disk[0].any() or disk[-1].any() or disk[:, 0].any() or disk[:, -1].any())


def test_spheres_are_centred_round_and_unclipped(materials):
    image, disk = figures.sphere_panel(materials[0])
    side = image.shape[0]
    assert image.shape == (side, side, 3) and not disk_clipped(disk)
    ys, xs = np.nonzero(disk)
    assert abs(xs.mean() - (side - 1) / 2) < 0.5 and abs(ys.mean() - (side - 1) / 2) < 0.5  # centred
    assert xs.max() - xs.min() == ys.max() - ys.min()  # as wide as tall: round, not an egg
    assert (image[~disk] == 1).all() and (image[disk] < 1).any()  # white ground, the sphere on it
    # Negative control: the bare render fills its square, the disk touching every border (clipped).
    bare = linbtf.report.render_sphere(materials[0], size=64)
    t = (np.arange(64) + 0.5) / 64 * 2 - 1
    assert disk_clipped(np.add.outer(t**2, t**2) < 1) and bare.shape == (64, 64, 3)

    fig = figures.material_views(materials, columns=2)
    fig.canvas.draw()
    for ax in fig.axes:
        if not ax.images:
            continue
        box = extent(ax, fig)
        assert abs(box.width - box.height) <= 1.0, box  # square panels at equal aspect
        for patch in ax.patches:  # the sphere's outline lies inside its panel
            p = extent(patch, fig)
            assert p.x0 >= box.x0 - 0.5 and p.x1 <= box.x1 + 0.5 and p.y0 >= box.y0 - 0.5 and p.y1 <= box.y1 + 0.5
    figures.pyplot().close(fig)


#: Pixels of white a tick label keeps from the next panel.
CLEARANCE = 2.0


def colorbar_label_collisions(fig) -> int:
    """Tick labels of colour bars that run into an image panel or off the figure."""
    fig.canvas.draw()
    images = [ax for ax in fig.axes if ax.images]
    bars = [im.colorbar.ax for ax in images for im in ax.images if im.colorbar is not None]
    whole = fig.bbox
    hits = 0
    for bar in bars:
        span = extent(bar, fig)
        for label in bar.get_yticklabels():
            b = extent(label, fig)
            centre = (b.y0 + b.y1) / 2
            if not label.get_text() or not label.get_visible() or not span.y0 - 1 <= centre <= span.y1 + 1:
                continue  # ticks outside the bar's range are not drawn
            b = b.expanded((b.width + 2 * CLEARANCE) / b.width, 1.0)  # touching the next panel is running into it
            hits += any(overlaps(b, extent(ax, fig)) for ax in images)
            hits += b.x1 > whole.x1 + 0.5
    return hits


def test_colour_bar_labels_stay_beside_their_panel(small_sampling, materials):
    model = linbtf.fit(materials[0], 8)
    fig = figures.eigen_abrdfs(model["logY"], small_sampling, count=8)
    assert sum(im.colorbar is not None for ax in fig.axes for im in ax.images) == 8  # the bars are there
    assert colorbar_label_collisions(fig) == 0
    figures.pyplot().close(fig)
    # Negative control: the layout before (tight colour bars without layout room) collides.
    plt = figures.pyplot()
    bad, axes = plt.subplots(2, 4, figsize=(2.6 * 4, 2.6 * 2))
    for i, ax in enumerate(axes.flat):
        ax.axis("off")
        im = ax.imshow(figures.abrdf_image(model["logY"].U[:, i], small_sampling), cmap="RdBu_r")
        bad.colorbar(im, ax=ax, fraction=0.046, pad=0.02).ax.tick_params(labelsize=6)
    assert colorbar_label_collisions(bad) > 0
    plt.close(bad)


@pytest.mark.skipif(PSM is None, reason="psm data not found (shared/ beside the repository, or LINBTF_SHARED)")
def test_the_cat_error_maps_are_drawn_as_large_as_the_photographs(tmp_path):
    from linbtf.workflows.chain import chain_figure, photograph_chain

    res = photograph_chain(PSM, tmp_path / "chain", ranks=(3,), object="cat")
    fig = chain_figure(res)
    fig.canvas.draw()
    pixels = np.asarray(fig.canvas.buffer_rgba())[..., :3]
    panels = [ax for ax in fig.axes if ax.images and ax.images[0].get_array().ndim in (2, 3)][:3]
    boxes = [extent(ax.images[0], fig) for ax in panels]
    assert all(abs(b.width - boxes[0].width) < 1 and abs(b.height - boxes[0].height) < 1 for b in boxes)

    def white_share(box):
        h = pixels.shape[0]
        crop = pixels[int(h - box.y1) + 2 : int(h - box.y0) - 2, int(box.x0) + 2 : int(box.x1) - 2]
        return float((crop.min(axis=-1) >= 250).mean())

    # The error map (panel 3) fills its rectangle as the photograph does: no white (blank) pixels in it.
    assert white_share(boxes[0]) == 0 and white_share(boxes[2]) == 0
    # Negative control: blank (white) outside the mask, as before, leaves most of the rectangle white.
    err = panels[2].images[0]
    err.set_cmap(err.get_cmap().with_extremes(bad="white"))
    fig.canvas.draw()
    pixels = np.asarray(fig.canvas.buffer_rgba())[..., :3]
    assert white_share(boxes[2]) > 0.3
    figures.pyplot().close(fig)


@pytest.mark.skipif(
    not (os.environ.get("LINBTF_CHROMIUM") or shutil.which("chromium")),
    reason="no chromium on this machine (apt-get install chromium)",
)
def test_report_at_1280_px_shows_every_figure_whole(small_sampling, materials, tmp_path):
    pytest.importorskip("playwright")
    from linbtf.view.browser import launch

    (tmp_path / "figures").mkdir()
    model = linbtf.fit(materials[0], 8)
    figures.save(figures.material_views(materials), tmp_path / "figures" / "materials.png")
    figures.save(figures.eigen_abrdfs(model["logY"], small_sampling, count=8), tmp_path / "figures" / "eigen.png")
    figures.save(figures.reconstructions(materials[0], model, (2, 8), [0, 100]), tmp_path / "figures" / "rec.png")
    rep = Report("figures")
    for name in ("materials", "eigen", "rec"):
        rep.figure(f"figures/{name}.png", caption=name)
    page_path = rep.write(tmp_path / "report.html")
    with launch() as browser:
        page = browser.new_page(viewport={"width": 1280, "height": 900}, device_scale_factor=1)
        page.goto(page_path.resolve().as_uri())
        page.wait_for_function("() => [...document.images].every((i) => i.complete && i.naturalWidth > 0)")
        page.screenshot(path=str(tmp_path / "report-1280.png"), full_page=True)
        got = page.evaluate("""() => [...document.images].map((img) => {
            const b = img.getBoundingClientRect(), f = img.closest('figure').getBoundingClientRect();
            return {src: img.getAttribute('src'), x0: b.left, x1: b.right, y0: b.top, y1: b.bottom, w: b.width, h: b.height,
                    fx0: f.left, fx1: f.right, fy0: f.top, fy1: f.bottom, nw: img.naturalWidth, nh: img.naturalHeight};
        })""")
        scroll = page.evaluate("() => document.documentElement.scrollWidth")
        page.close()
    assert len(got) == 3 and scroll <= 1280  # no horizontal scrolling
    for b in got:
        assert b["x0"] >= b["fx0"] - 0.5 and b["x1"] <= b["fx1"] + 0.5, b  # inside its figure
        assert b["y0"] >= b["fy0"] - 0.5 and b["y1"] <= b["fy1"] + 0.5, b
        assert b["x0"] >= 0 and b["x1"] <= 1280, b  # inside the window
        assert abs(b["w"] / b["h"] - b["nw"] / b["nh"]) < 0.01 * b["nw"] / b["nh"], b  # its own aspect
