"""The ``linbtf`` command line.

One module per verb (or group of verbs) registers them: ``register(sub)`` adds them to the
``linbtf`` sub-parsers, and the modules of :data:`EXPERIMENT_MODULES` add the ``linbtf
experiment NAME`` entries with ``register_experiments(experiments)``. Each module parses its
options, calls one library function and prints. The modules, in the order of
:data:`VERB_MODULES`: :mod:`.core` (``demo``, ``synth``, ``sampling``), :mod:`.fit`,
:mod:`.bases` (``basis train|project|transfer``, with :mod:`.basis_plan` for ``basis plan``),
:mod:`.search` (``search``, ``classify``), :mod:`.info`, :mod:`.convert`, :mod:`.importer`
(``import``), :mod:`.export`, :mod:`.compare`, :mod:`.evaluate`, :mod:`.multiplex`,
:mod:`.sparse`, :mod:`.view`, :mod:`.render`; shared options and checks in :mod:`._common`,
Ctrl-C in :mod:`._supervise`.
``linbtf VERB --help`` for each.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from ..errors import LinbtfError, LinbtfWarning

__all__ = ["main", "build_parser"]

#: The modules that contribute verbs, in the order ``linbtf --help`` lists them.
VERB_MODULES = (
    "core",
    "fit",
    "bases",
    "search",
    "info",
    "convert",
    "importer",
    "export",
    "compare",
    "evaluate",
    "multiplex",
    "sparse",
    "view",
    "render",
)
#: The modules of ``linbtf experiment NAME``, in the order of its help.
EXPERIMENT_MODULES = ("bases_experiments", "patches_experiments", "multiplex_experiments", "sparse_experiments")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``linbtf`` with every module's verbs."""
    from ..version import __version__

    p = argparse.ArgumentParser(
        prog="linbtf", description="Linear models of material BTFs (den Brok, Weinmann, Klein 2015)."
    )
    p.add_argument("--version", action="version", version=f"linbtf {__version__}")
    sub = p.add_subparsers(dest="verb", metavar="VERB", required=True)
    modules = [importlib.import_module(f"{__name__}.{name}") for name in VERB_MODULES]
    for module in modules:
        module.register(sub)
    e = sub.add_parser("experiment", help="the paper's experiments and our own")
    experiments = e.add_subparsers(dest="experiment", metavar="NAME", required=True)
    for name in EXPERIMENT_MODULES:
        importlib.import_module(f"{__name__}.{name}").register_experiments(experiments)
    for parser in all_parsers(p):
        parser.formatter_class = DefaultsHelpFormatter
    return p


class DefaultsHelpFormatter(argparse.HelpFormatter):
    """Every option's default in its help line (unless the line states it already, or there is none)."""

    def _get_help_string(self, action):
        text = action.help or ""
        default = action.default
        if (
            "default" in text
            or default in (None, False, argparse.SUPPRESS)
            or not action.option_strings
            or text == argparse.SUPPRESS
        ):
            return text
        return f"{text} (default: {default})" if text else f"(default: {default})"


def all_parsers(parser: argparse.ArgumentParser):
    """``parser`` and every sub-parser below it, depth first."""
    yield parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in dict.fromkeys(action.choices.values()):
                yield from all_parsers(sub)


def main(argv=None) -> int:
    """Run ``linbtf`` with ``argv`` (default: ``sys.argv[1:]``); the exit status.

    Errors of linbtf's own (bad input, impossible requests) print one line
    naming the verb and what is wrong, and return 2, as argparse does for a
    bad command line; so do refusals of the file system (``OSError``: no such
    file, permission denied, disk full). A reader that closed stdout early (``linbtf ... | head``)
    is not an error: the verb stops quietly with status 0. Warnings of linbtf's own (an input repaired
    as the warning states: directions clamped to the horizon, a count line read by its lines) print one
    line each, ``linbtf VERB: warning: ...``, and the verb goes on. Anything else is a bug of linbtf: one
    line saying so and status 1 (``LINBTF_TRACEBACK=1`` shows the traceback). Ctrl-C (SIGINT) stops any
    verb within a second with ``linbtf VERB: interrupted`` and status 130, removing what it had begun to
    write (:mod:`linbtf.cli._supervise`; on the command line, not in a caller's ``main([...])``).
    """
    from ._directions import join_direction_values
    from ._supervise import run_supervised, supported

    parser = build_parser()
    args = parser.parse_args(join_direction_values(sys.argv[1:] if argv is None else argv))
    # "sparse plan", not "sparse": the message names the action the user typed
    verb = " ".join(
        v for v in (args.verb, getattr(args, f"{args.verb}_verb", None), getattr(args, "experiment", None)) if v
    )
    if argv is None:
        # The command line itself (not a caller's main([...])): from here a Ctrl-C is the verb's (a
        # KeyboardInterrupt, or the supervisor's); until now the script's entry (_linbtf_entry) answered it.
        import signal

        signal.signal(signal.SIGINT, signal.default_int_handler)
    if argv is None and supported():
        # Ctrl-C within a second even inside LAPACK.
        return run_supervised(lambda: _run(args, verb), verb)
    return _run(args, verb)


def _run(args, verb: str) -> int:
    """The verb ``args`` names, its errors, warnings and interruption as :func:`main` describes them."""
    import os
    import warnings

    from ._common import show_progress
    from ._options import image_set_encoding

    args.progress = show_progress(args)  # bars on a terminal only: what every verb passes as progress=
    try:
        with warnings.catch_warnings():
            # linbtf's own warnings (an announced repair of an input) as one line each, like its errors.
            warnings.simplefilter("always", LinbtfWarning)
            warnings.showwarning = _one_line_warnings(verb, warnings.showwarning)
            with image_set_encoding(args):
                status = args.func(args)
        sys.stdout.flush()  # inside the try: a pipe closed early fails here, not at interpreter exit
        return status
    except BrokenPipeError:
        _silence_stdout()
        return 0
    except LinbtfError as exc:
        print(f"linbtf {verb}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        # The file system refused (no such file, permission, disk full, a folder where a file goes).
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"linbtf {verb}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        from .._atomic import announce

        print(f"linbtf {verb}: interrupted", file=sys.stderr)
        announce("said-interrupted")  # the supervisor does not say it again
        return 130
    except Exception as exc:
        if os.environ.get("LINBTF_TRACEBACK"):
            raise
        print(
            f"linbtf {verb}: internal error ({type(exc).__name__}: {exc}); please report it "
            "(LINBTF_TRACEBACK=1 shows where)",
            file=sys.stderr,
        )
        return 1


def _one_line_warnings(verb: str, fallback):
    """A ``warnings.showwarning`` that prints a :class:`LinbtfWarning` as ``linbtf VERB: warning: ...``."""

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, LinbtfWarning):
            print(f"linbtf {verb}: warning: {message}", file=sys.stderr)
        else:
            fallback(message, category, filename, lineno, file, line)

    return show


def _silence_stdout() -> None:
    """Point stdout at /dev/null so that the interpreter's final flush cannot fail on the closed pipe."""
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):
        pass  # stdout is not a real file (captured by a caller): nothing will flush into the pipe
