"""Write the two pictures of the README and the documentation's front page into docs/_static/.

    python docs/tools/make_images.py [--psm FOLDER] [--work DIR]

1. ``viewer-relit.png``: the psm cat (12 photographs, one camera), fitted at rank 6 and relit
   in linbtf's browser viewer at a light between the measured ones (headless Chromium through
   Playwright: the ``view`` extra).
2. ``sphere.png``: a synthetic leather on the UBO2014 dome, fitted at rank 32 and rendered on a
   sphere by ``linbtf render`` (Mitsuba 3: the ``mitsuba`` extra).

Every step is a linbtf command or library call; nothing is drawn by hand.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import linbtf
from linbtf.io.psm import default_folder
from linbtf.view.browser import launch, open_viewer

STATIC = Path(__file__).resolve().parents[1] / "_static"


def cli(*args: str) -> None:
    subprocess.run([sys.executable, "-m", "linbtf.cli", *args, "-q", "--force"], check=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--psm", type=Path, default=default_folder(), help="the psm photographs' folder")
    ap.add_argument("--work", type=Path, default=Path(tempfile.gettempdir()) / "linbtf-docs-images",
                    help="folder for the intermediate files")
    a = ap.parse_args()
    a.work.mkdir(exist_ok=True)

    # The whole 512 x 340 image (the masked import gives a 1-row texture, beyond WebGL's texture limit).
    cat = a.work / "cat.npz"
    linbtf.io.write(cat, linbtf.io.load_psm(a.psm, "cat", masked=False))
    cli("fit", str(cat), "--rank", "6", "-o", str(a.work / "cat-r6.npz"))
    cli("view", str(a.work / "cat-r6.npz"), "--out", str(a.work / "cat-viewer"))
    with launch() as browser, open_viewer(browser, a.work / "cat-viewer", viewport=(980, 560)) as page:
        page.set(light=[35, 150], view=[0, 0], exposure=1.6, mode="texture")
        # mode=texture draws one screen pixel per texel at the top-left corner: the relit photograph itself.
        page.screenshot(path=str(STATIC / "viewer-relit.png"), clip={"x": 0, "y": 0, "width": 512, "height": 340})

    leather = a.work / "leather.npz"
    cli("synth", "leather", "--size", "64", "--sampling", "dome1", "--seed", "3", "-o", str(leather))
    cli("fit", str(leather), "--rank", "32", "-o", str(a.work / "leather-r32.npz"))
    cli("render", str(a.work / "leather-r32.npz"), "-o", str(STATIC / "sphere.png"), "--resolution", "320",
        "--spp", "32", "--scale", "2", "--light", "45,30", "--ambient", "0.05")


if __name__ == "__main__":
    main()
