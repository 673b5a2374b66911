"""Ctrl-C within a second, whatever the verb is doing: the command line runs its verb in a child process.

Python runs a signal handler only between bytecodes of the main thread, so a SIGINT that arrives while a
long LAPACK call runs (an exact SVD of a full-rank fit: 30 s and more per channel, with the GIL held by
SciPy's wrappers) waits for the call to return: no handler, no watcher thread can act meanwhile. A parent
process can. :func:`run_supervised` forks; the child runs the verb as before (a SIGINT raises
``KeyboardInterrupt``, the verb's ``finally`` blocks and :mod:`linbtf._atomic` remove what they wrote,
``main`` prints "interrupted" and returns 130); the parent only waits. On SIGINT (or SIGTERM) the parent
gives the child :data:`GRACE_SECONDS` to stop by itself, then kills it, removes every temporary file or
folder the child announced (:func:`linbtf._atomic.announce_temporaries`) and every output it created
(announced by :func:`linbtf.cli._common.check_output`), prints ``linbtf VERB: interrupted`` and exits
130 (143 after SIGTERM), as a shell reports a command stopped by Ctrl-C.

The parent is the process the shell waits for, so the exit status is its own; the child dies with it
(a SIGKILL of the command line ends the verb too, as before). A terminal's Ctrl-C
reaches both processes (one process group); a ``kill -INT`` sent to the parent alone is passed on to
the child (told apart by ``si_code``: the kernel sends the terminal's, a process sends ``kill``'s).
"""

from __future__ import annotations

import os
import signal
import sys

#: How long the child gets to stop by itself (its own cleanup and message) before it is killed: a
#: verb in Python code stops within milliseconds; one inside a native call would not stop for minutes.
GRACE_SECONDS = 0.3

#: The exit status of a command stopped by each signal (128 + the signal's number, as shells report).
STATUS = {signal.SIGINT: 130, signal.SIGTERM: 143}

_WATCHED = {signal.SIGINT, signal.SIGTERM, signal.SIGCHLD}


def supported() -> bool:
    """Whether this platform can supervise (POSIX fork and signal waits); elsewhere verbs run directly."""
    return hasattr(os, "fork") and hasattr(signal, "sigwaitinfo") and hasattr(signal, "pthread_sigmask")


def run_supervised(run, verb: str) -> int:
    """Run ``run()`` (returning an exit status) in a child process; its status, or 130 on Ctrl-C.

    Parameters
    ----------
    run : callable
        The verb, as ``main`` runs it: returns the exit status, prints its own errors.
    verb : str
        The action's name for the "interrupted" line (``"sparse plan"``).

    Returns
    -------
    int
        In the parent: the child's exit status (128 + N if a signal N ended it), or :data:`STATUS` of
        the signal that interrupted it. In the child: ``run()``'s status (the caller exits with it).
    """
    import tempfile
    import warnings

    from .. import _atomic

    # The announcements go to a file, not a pipe: a child that writes many of them can never block on
    # a parent that only reads them at the end. It is unlinked at once (both processes hold it open), so
    # that nothing of it is left whatever ends them.
    fd, ledger = tempfile.mkstemp(prefix="linbtf-outputs-", suffix=".txt")
    os.unlink(ledger)
    sys.stdout.flush()
    sys.stderr.flush()
    parent = os.getpid()
    old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, _WATCHED)  # before the fork: no signal lost between
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # 3.12+: fork with BLAS threads alive
        pid = os.fork()
    if pid == 0:
        _atomic.announce_temporaries(fd)
        try:
            _die_with(parent)
            signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
            return run()
        except KeyboardInterrupt:  # before the verb's own handler was in place: the parent says it
            return STATUS[signal.SIGINT]
        finally:
            # The verb is done (its status decided): a Ctrl-C now would only interrupt the interpreter's
            # own exit (threads joined, atexit handlers) with a traceback. The parent decides from here.
            signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        return _wait(pid, verb, fd)
    finally:
        # The status is decided: a signal still pending, or arriving while this process exits, must not
        # turn it into a KeyboardInterrupt (a finished verb's 0 into a death by SIGINT).
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
        os.close(fd)


def _die_with(parent: int) -> None:
    """Make this (the child) process end when ``parent`` does: a SIGKILL of the command line (a job
    killed, a test stopping a run mid-way) must not leave the verb running on, writing, unseen.

    Linux: ``prctl(PR_SET_PDEATHSIG, SIGKILL)``, which the kernel acts on even inside native code.
    Elsewhere: a daemon thread that checks the parent once a second.
    """
    import ctypes
    import threading

    PR_SET_PDEATHSIG = 1
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        armed = sys.platform.startswith("linux") and libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
    except (OSError, AttributeError):
        armed = False
    if os.getppid() != parent:  # the parent died before the request took effect
        os._exit(128 + int(signal.SIGKILL))
    if armed:
        return

    def watch():
        import time

        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(128 + int(signal.SIGKILL))

    threading.Thread(target=watch, name="linbtf-parent-watch", daemon=True).start()


def _wait(pid: int, verb: str, ledger: int) -> int:
    """The parent's side: wait for the child; on a signal, stop it within :data:`GRACE_SECONDS`."""
    import time

    while True:
        info = signal.sigwaitinfo(_WATCHED)
        if info.si_signo == signal.SIGCHLD:
            done, status = os.waitpid(pid, os.WNOHANG)
            if done:
                return _exit_code(status)
            continue
        break
    signo = info.si_signo
    if info.si_code <= 0:  # SI_USER, SI_QUEUE, SI_TKILL: a process sent it to us alone; pass it on
        os.kill(pid, signo)
    status = None
    deadline = time.monotonic() + GRACE_SECONDS
    while status is None:
        left = deadline - time.monotonic()
        again = signal.sigtimedwait(_WATCHED, left) if left > 0 else None
        done, raw = os.waitpid(pid, os.WNOHANG)
        if done:
            status = _exit_code(raw)
        elif again is None or again.si_signo != signal.SIGCHLD:  # time is up, or a second Ctrl-C
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            break
    announced = _announced(ledger)
    if status == 0 or "outputs-complete" in announced:
        # The verb had finished, or had written everything and took the signal as its normal end (a
        # server stopped by Ctrl-C, linbtf.cli._common.outputs_complete): nothing to remove.
        return 0
    said = _remove_announced(announced)
    if not said:
        sys.stderr.write(f"linbtf {verb}: {'interrupted' if signo == signal.SIGINT else 'terminated'}\n")
        sys.stderr.flush()
    return STATUS[signo]


def _exit_code(status: int) -> int:
    """A ``waitpid`` status as a shell reports it: the exit code, or 128 + N for a child ended by signal N."""
    code = os.waitstatus_to_exitcode(status)
    return 128 - code if code < 0 else code


def _announced(ledger: int) -> dict[str, list[str]]:
    """The ledger's lines by kind: ``{"temporary": [PATH, ...], "new-output": [...], ...}``."""
    try:
        text = os.pread(ledger, os.fstat(ledger).st_size, 0).decode("utf-8", "surrogateescape")
    except OSError:
        return {}
    out: dict[str, list[str]] = {}
    for line in text.splitlines():
        kind, _, path = line.partition("\t")
        out.setdefault(kind, []).append(path)
    return out


def _remove_announced(announced: dict[str, list[str]]) -> bool:
    """Remove what an interrupted child announced (:func:`_announced`): its temporaries, and the outputs it
    created; whether the child said "interrupted" itself.

    An output that existed before the run (``--force``) is left as it is: it is either the old file or
    the complete new one (writes are atomic), never a partial one.
    """
    import shutil

    for path in announced.get("temporary", []) + announced.get("new-output", []):
        if os.path.isdir(path) and not os.path.islink(path):
            shutil.rmtree(path, ignore_errors=True)
        else:
            try:
                os.unlink(path)
            except OSError:
                pass
    return "said-interrupted" in announced
