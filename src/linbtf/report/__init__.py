"""Figures and HTML reports."""

from ..deprecation import moved_modules
from . import figures
from .html import Report
from .sphere import render_sphere

# The sphere figure was report/render.py (a name linbtf.render and linbtf.synth's renderer also had).
moved_modules({f"{__name__}.render": f"{__name__}.sphere"})

__all__ = ["Report", "figures", "render_sphere"]
