"""Figures and HTML reports."""

from . import figures
from .html import Report
from .render import render_sphere

__all__ = ["Report", "figures", "render_sphere"]
