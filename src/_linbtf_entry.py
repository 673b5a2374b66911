"""The ``linbtf`` command's entry point: Ctrl-C handled from the first instruction.

``linbtf.cli.main`` supervises every verb (:mod:`linbtf.cli._supervise`), but
reaching it means importing the package (NumPy, SciPy, Matplotlib: about a
second), and a Ctrl-C in that window ended in Python's ``KeyboardInterrupt``
traceback. This module sits outside the package so that it can take SIGINT
before anything heavy is imported: an interruption there prints the same
``linbtf: interrupted`` line and exits 130, as every verb does; nothing has
been written yet.
"""

import os
import signal
import sys


def _interrupted(signum, frame):
    os.write(2, b"linbtf: interrupted\n")
    os._exit(130)


def main() -> int:
    """Install the early SIGINT handler, import the command line and run it.

    The handler stays until ``linbtf.cli.main`` has built its parser and read the arguments: it hands
    SIGINT to the verb's own handling (the supervisor) just before the verb runs, so no moment of
    importing and parsing is left to Python's traceback.
    """
    signal.signal(signal.SIGINT, _interrupted)
    from linbtf.cli import main as cli_main

    return cli_main()


if __name__ == "__main__":
    sys.exit(main())
