"""Synthetic materials: the built-in data of linbtf.

:func:`material` renders one procedural material of a kind (``wood``,
``leather``, ``fabric``, and the stress kinds ``specular``, ``relief`` and
``tile``) on any sampling; :func:`database` makes a set like the paper's
(kinds x materials per kind). Everything is deterministic from the seed.
"""

from ..deprecation import moved_modules
from .materials import KINDS, PAPER_KINDS, database, iter_database, material, material_to_store
from .shading import render, render_blocks
from .surfaces import Surface, make_surface

# The procedural renderer was synth/render.py (a name it shared with the function and with linbtf.render).
moved_modules({f"{__name__}.render": f"{__name__}.shading"}, shadowed=True)

__all__ = [
    "material",
    "material_to_store",
    "database",
    "iter_database",
    "KINDS",
    "PAPER_KINDS",
    "render",
    "render_blocks",
    "Surface",
    "make_surface",
]
