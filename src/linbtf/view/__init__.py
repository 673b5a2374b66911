"""The relighting viewer in the browser, and the Relight web format for OpenLIME.

:func:`write_viewer` writes a self-contained folder (``index.html`` and its data
scripts) that evaluates a linear model in WebGL2 under any light and view, with
the direction interpolation and colour decoding of :mod:`linbtf.render`;
:func:`write_relight` writes the Relight web format (``info.json`` and JPEG
coefficient planes) of single-view data; :func:`serve` serves a folder on
127.0.0.1; :mod:`linbtf.view.browser` drives the page in headless Chromium.
"""

from .packing import PRECISIONS, Packed, pack
from .page import write_viewer
from .relight import write_relight
from .serve import serve

__all__ = ["write_viewer", "write_relight", "serve", "pack", "Packed", "PRECISIONS"]
