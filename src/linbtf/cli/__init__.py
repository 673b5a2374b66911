"""The ``linbtf`` command line.

One module per area registers its verbs: ``register(sub)`` adds them to the
``linbtf`` sub-parsers and, where it has one, ``register_experiments(experiments)``
adds its ``linbtf experiment NAME`` entries. The modules:
:mod:`.core` (``demo``, ``synth``, ``fit``, ``sampling``), :mod:`.bases`
(``basis``, ``search``, ``classify``, ``experiment bases|open-questions``), :mod:`.io`
(``info``, ``convert``), :mod:`.render` (``render``).
``linbtf VERB --help`` for each.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from ..errors import LinbtfError

__all__ = ["main", "build_parser"]

#: The modules that contribute verbs, in the order ``linbtf --help`` lists them.
VERB_MODULES = ("core", "bases", "io", "multiplex", "sparse", "view", "render")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``linbtf`` with every module's verbs."""
    from .. import __version__

    p = argparse.ArgumentParser(prog="linbtf", description="Linear models of material BTFs "
                                "(den Brok, Weinmann, Klein 2015).")
    p.add_argument("--version", action="version", version=f"linbtf {__version__}")
    sub = p.add_subparsers(dest="verb", metavar="VERB", required=True)
    modules = [importlib.import_module(f"{__name__}.{name}") for name in VERB_MODULES]
    for module in modules:
        module.register(sub)
    e = sub.add_parser("experiment", help="the paper's experiments and our own")
    experiments = e.add_subparsers(dest="experiment", metavar="NAME", required=True)
    for module in modules:
        if hasattr(module, "register_experiments"):
            module.register_experiments(experiments)
    return p


def main(argv=None) -> int:
    """Run ``linbtf`` with ``argv`` (default: ``sys.argv[1:]``); the exit status.

    Errors of linbtf's own (bad input, impossible requests) print one line
    naming the verb and what is wrong, and return 2.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (LinbtfError, FileNotFoundError) as exc:
        print(f"linbtf {args.verb}: error: {exc}", file=sys.stderr)
        return 2
