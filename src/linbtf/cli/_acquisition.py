"""Helpers of the acquisition verbs (``sparse``, ``multiplex``): argument types, help, output."""

from __future__ import annotations

import argparse
import json
import math


class HelpFormatter(argparse.HelpFormatter):
    """Help that shows each option's default, unless it has none or the help already states it."""

    def _get_help_string(self, action):
        text = action.help or ""
        if action.default in (None, False, argparse.SUPPRESS) or "default" in text or action.nargs == 0:
            return text
        return f"{text} (default: %(default)s)" if text else "default: %(default)s"


def positive_int(text: str) -> int:
    """An argparse type: an integer >= 1; anything else exits 2 with one line."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} must be at least 1")
    return value


def positive_float(text: str) -> float:
    """An argparse type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"{text!r} must be a positive finite number")
    return value


def emit(summary: dict, as_json: bool, lines, file=None) -> None:
    """One JSON object (``--json``) or the human lines."""
    if as_json:
        print(json.dumps(summary), file=file)
    else:
        for ln in lines:
            print(ln, file=file)
