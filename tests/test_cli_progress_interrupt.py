"""Progress where it is long, silence where it is a log, and Ctrl-C everywhere (issue 28, items 4 and 5).

Progress: each verb is run twice as a user runs it, once with stderr on a pseudo-terminal (``pty``)
and once into a pipe (a log), and the bar redraws are counted: tqdm draws ``NN%|`` each time. A
terminal must see the bar; a log none at all (its verb's own lines only); ``-q`` silences the
terminal too.

Ctrl-C: Python runs a SIGINT handler only between bytecodes of its main thread, so a SIGINT that arrives
inside a long native call (an exact SVD of a full-rank fit holds the GIL in SciPy's LAPACK wrappers for
30 s and more) waits for the call to end. The tests put the verb inside such a call deterministically:
the child process replaces the call (``scipy.linalg.svd``, ``os.fsync`` inside an atomic write) by a
stand-in during which Python's handler cannot run (SIGINT blocked in the main thread, 60 s asleep), and
writes a marker when it enters it. The command line must still stop within
:data:`PROMPT` seconds with status 130, "interrupted", no output and no temporary file; the negative
control runs the same verb without the supervisor (``main([...])``, as a caller in Python does) and
shows that it is still running long after the signal: the stand-in really blocks the handler.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import linbtf

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals and pseudo-terminals")

#: Seconds within which an interrupted verb must have exited (the issue: "within a second"; the
#: allowance above it is for a loaded test machine: process teardown of a large child).
PROMPT = 1.5

CLI = [sys.executable, "-m", "linbtf.cli"]

#: A bar redraw as tqdm writes it: "desc:  40%|####      | 2/5 [...]".
BAR = re.compile(r"\d+%\|")


def _env():
    # The tests' own linbtf (a worktree's src on sys.path), not whatever is installed.
    src = str(Path(linbtf.__file__).resolve().parents[1])
    return {**os.environ, "PYTHONPATH": os.pathsep.join([src, os.environ.get("PYTHONPATH", "")])}


def _on_terminal(argv, cwd):
    """Run ``linbtf ARGV`` with stderr on a pseudo-terminal; (status, what the terminal received)."""
    import fcntl
    import pty
    import struct
    import termios

    master, slave = pty.openpty()
    # A new pseudo-terminal is 0 x 0 characters, where tqdm draws an empty bar; a terminal window has a size.
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))
    p = subprocess.Popen(
        CLI + [str(a) for a in argv],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=slave,
        cwd=cwd,
        env=_env(),
    )
    os.close(slave)
    received = bytearray()
    while True:
        try:
            chunk = os.read(master, 65536)
        except OSError:  # EIO: every writer of the terminal is gone
            break
        if not chunk:
            break
        received += chunk
    os.close(master)
    p.communicate(timeout=300)
    return p.returncode, received.decode("utf-8", "replace")


def _into_log(argv, cwd):
    """Run ``linbtf ARGV`` with stderr into a pipe, as a log gets it; (status, stderr)."""
    r = subprocess.run(CLI + [str(a) for a in argv], capture_output=True, text=True, cwd=cwd, env=_env(), timeout=300)
    return r.returncode, r.stderr


def _redraws(text: str, desc: str) -> int:
    return sum(1 for part in re.split(r"[\r\n]", text) if BAR.search(part) and desc in part)


@pytest.fixture(scope="module")
def files(tmp_path_factory, small_sampling):
    d = tmp_path_factory.mktemp("progress")
    btf = linbtf.synth.material("wood", 6, sampling=small_sampling, rng=3)
    linbtf.io.write(d / "w.npz", btf)
    model = linbtf.fit(btf, 30)
    linbtf.io.write(d / "m.btf", model)
    linbtf.io.write(d / "b.npz", linbtf.basis.train([model], 20, channel="logY"))
    return d


#: Each verb with a bar: its command line (OUT: the output's name) and the bar's description.
BARRED = {
    "synth render": (["synth", "wood", "--size", "6", "--sampling", "ubo2003", "-o", "{OUT}.npz"], "render"),
    "synth fit into .btf": (["synth", "wood", "--size", "4", "--sampling", "ubo2003", "-o", "{OUT}.btf"], "fit "),
    "sparse plan": (["sparse", "plan", "--basis", "{D}/b.npz", "--budget", "40", "-o", "{OUT}.json"], "select"),
    "info --check of a .btf": (["info", "{D}/m.btf", "--check"], "check m.btf"),
}


def _argv(template, d, out):
    return [a.replace("{D}", str(d)).replace("{OUT}", str(out)) for a in template]


@pytest.mark.parametrize("name", sorted(BARRED))
def test_bar_on_a_terminal_none_in_a_log(name, files, tmp_path):
    template, desc = BARRED[name]
    status, terminal = _on_terminal(_argv(template, files, tmp_path / "t"), tmp_path)
    assert status == 0, terminal[-500:]
    assert _redraws(terminal, desc) >= 1, terminal[-500:]
    status, log = _into_log(_argv(template, files, tmp_path / "l"), tmp_path)
    assert status == 0, log
    assert _redraws(log, "") == 0, log[-500:]
    assert len(log.splitlines()) <= 3, log  # the verb's own lines (what it wrote), nothing per update


def test_quiet_silences_the_terminal(files, tmp_path):
    template, _ = BARRED["synth render"]
    status, terminal = _on_terminal(_argv(template, files, tmp_path / "q") + ["-q"], tmp_path)
    assert status == 0
    assert _redraws(terminal, "") == 0, terminal[-500:]


# -- Ctrl-C -----------------------------------------------------------------------------------------------

#: The child: linbtf's command line with one call replaced by a stand-in for a long native call, which
#: writes the marker file when entered. argv: marker, call ("svd" or "fsync"), supervised (1/0), verb...
CHILD = r"""
import os, pathlib, signal, sys, time
import scipy.linalg

marker, call, supervised, argv = pathlib.Path(sys.argv[1]), sys.argv[2], sys.argv[3] == "1", sys.argv[4:]

def native(real):
    def stand_in(*a, **k):
        # As inside LAPACK with the GIL held: Python's SIGINT handler cannot run until this returns.
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        marker.write_text(str(os.getpid()))
        time.sleep(60)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
        return real(*a, **k)
    return stand_in

if call == "svd":
    scipy.linalg.svd = native(scipy.linalg.svd)
else:
    os.fsync = native(os.fsync)
from linbtf.cli import main
sys.argv = ["linbtf", *argv]
sys.exit(main() if supervised else main(argv))
"""


def _interrupt_inside(call, argv, folder, *, supervised=True, wait=PROMPT):
    """Start the verb, send SIGINT once it is inside ``call``; (status or None if still running after
    ``wait`` s, seconds to exit, stderr, the folder's names at the moment of the signal)."""
    marker = folder.parent / f"{folder.name}.marker"
    p = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(marker), call, "1" if supervised else "0", *[str(a) for a in argv]],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=folder,
        env=_env(),
    )
    try:
        deadline = time.monotonic() + 240
        while not marker.exists():
            assert p.poll() is None, p.communicate()
            assert time.monotonic() < deadline, "the verb never reached the call"
            time.sleep(0.05)
        time.sleep(0.2)
        during = sorted(f.name for f in folder.iterdir())
        t0 = time.monotonic()
        p.send_signal(signal.SIGINT)
        try:
            _, err = p.communicate(timeout=wait)
        except subprocess.TimeoutExpired:
            return None, time.monotonic() - t0, "", during
        return p.returncode, time.monotonic() - t0, err, during
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()


def test_ctrl_c_inside_a_long_svd(tmp_path):
    """``synth -o x.btf`` (a full-rank fit) stopped inside the SVD: 130 within a second, nothing written."""
    work = tmp_path / "w"
    work.mkdir()
    argv = ["synth", "wood", "--size", "4", "--sampling", "ubo2003", "-o", "x.btf", "-q"]
    status, seconds, err, _ = _interrupt_inside("svd", argv, work)
    assert status == 130, err
    assert seconds < PROMPT
    assert err.strip().splitlines()[-1] == "linbtf synth: interrupted", err
    assert "Traceback" not in err
    assert list(work.iterdir()) == []


def test_ctrl_c_inside_a_long_svd_control(tmp_path):
    """Negative control: the same verb run without the supervisor is still inside the call after 3 s."""
    work = tmp_path / "w"
    work.mkdir()
    argv = ["synth", "wood", "--size", "4", "--sampling", "ubo2003", "-o", "x.btf", "-q"]
    status, _, _, _ = _interrupt_inside("svd", argv, work, supervised=False, wait=3.0)
    assert status is None


def test_ctrl_c_while_writing_removes_the_temporary(tmp_path):
    """Stopped inside the atomic write (the temporary beside the output holds data): no temporary left,
    no output, the folder as before; the listing at the signal shows the temporary existed."""
    work = tmp_path / "w"
    work.mkdir()
    (work / "keep.txt").write_text("mine")
    argv = ["synth", "wood", "--size", "4", "--sampling", "ubo2003", "-o", "x.npz", "-q"]
    status, seconds, err, during = _interrupt_inside("fsync", argv, work)
    assert any(re.fullmatch(r"\.x\.npz\..+\.part", n) for n in during), during  # the check can fail
    assert status == 130, err
    assert seconds < PROMPT
    assert "interrupted" in err
    assert sorted(f.name for f in work.iterdir()) == ["keep.txt"]


def test_ctrl_c_keeps_an_existing_output_when_forced(tmp_path):
    """With --force the old output stays as it was (the new one never replaced it)."""
    work = tmp_path / "w"
    work.mkdir()
    (work / "x.npz").write_bytes(b"old")
    argv = ["synth", "wood", "--size", "4", "--sampling", "ubo2003", "-o", "x.npz", "-q", "--force"]
    status, _, err, _ = _interrupt_inside("fsync", argv, work)
    assert status == 130, err
    assert sorted(f.name for f in work.iterdir()) == ["x.npz"]
    assert (work / "x.npz").read_bytes() == b"old"


def test_ctrl_c_in_python_code_lets_the_verb_clean_up(tmp_path):
    """A SIGINT that Python can handle at once (the render loop) ends through the verb's own handler:
    one "interrupted" line, status 130, no output."""
    work = tmp_path / "w"
    work.mkdir()
    p = subprocess.Popen(
        CLI + ["synth", "wood", "--size", "64", "-o", "x.npz", "-q"],
        cwd=work,
        env=_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(5.0)  # well into the render (tens of seconds at this size)
    t0 = time.monotonic()
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=30)
    assert p.returncode == 130, err
    assert time.monotonic() - t0 < PROMPT
    assert err.count("interrupted") == 1, err
    assert list(work.iterdir()) == []


def test_a_finished_verb_keeps_its_status(tmp_path):
    """The supervisor is transparent: a verb's own status and output come through unchanged."""
    r = subprocess.run(CLI + ["info", str(tmp_path / "missing.npz")], capture_output=True, text=True, env=_env())
    assert r.returncode == 2 and r.stderr.startswith("linbtf info: error:")
    r = subprocess.run(CLI + ["sampling", "ubo2003", "--json"], capture_output=True, text=True, env=_env())
    assert r.returncode == 0 and '"pairs": 6561' in r.stdout


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc for the verb's process")
def test_sigkill_of_the_command_line_ends_the_verb(tmp_path):
    """The verb runs in a child of the command line; killing the command line (which no handler can
    see) must end it too, or it would run on unseen and write its output after the caller gave up."""
    work = tmp_path / "w"
    work.mkdir()
    p = subprocess.Popen(
        CLI + ["synth", "wood", "--size", "64", "-o", "x.npz", "-q"], cwd=work, env=_env(), stderr=subprocess.PIPE
    )
    children = Path(f"/proc/{p.pid}/task/{p.pid}/children")
    deadline = time.monotonic() + 120
    while not children.read_text().split():
        assert time.monotonic() < deadline and p.poll() is None
        time.sleep(0.01)
    child = int(children.read_text().split()[0])
    time.sleep(0.5)
    p.kill()
    p.communicate()

    def alive():
        try:
            return Path(f"/proc/{child}/stat").read_text().split()[2] != "Z"  # a zombie has ended
        except OSError:
            return False

    deadline = time.monotonic() + PROMPT
    while alive() and time.monotonic() < deadline:
        time.sleep(0.02)
    assert not alive()


def test_ctrl_c_stopping_a_server_is_its_normal_end(tmp_path, small_sampling):
    """``view --serve`` runs until Ctrl-C: that ends it with status 0 and keeps the viewer it wrote
    (an interrupted verb's new outputs are removed; a finished one's are not)."""
    btf = linbtf.synth.material("wood", 6, sampling=small_sampling, rng=3)
    linbtf.io.write(tmp_path / "m.npz", linbtf.fit(btf, 4))
    p = subprocess.Popen(
        CLI + ["view", "m.npz", "--out", "v", "--serve"],
        cwd=tmp_path,
        env=_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        line = p.stdout.readline()
        while line and not line.startswith("serving"):
            line = p.stdout.readline()
        assert line.startswith("serving http://127.0.0.1:"), p.stderr.read()
        t0 = time.monotonic()
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    assert p.returncode == 0, err
    assert time.monotonic() - t0 < PROMPT
    assert "interrupted" not in err
    assert (tmp_path / "v" / "index.html").is_file()


def test_ctrl_c_while_the_package_is_still_being_imported(tmp_path):
    """The `linbtf` script's entry (_linbtf_entry) takes SIGINT before linbtf and NumPy are imported: a Ctrl-C
    in that first second is the same one line and status 130 as in any verb, not a KeyboardInterrupt traceback."""
    import signal
    import subprocess
    import sys
    import time

    # The signal must arrive while linbtf is being imported, whatever the machine's speed (a core-only
    # install on a quiet machine imports and prints --version in under 0.25 s): an import hook marks the
    # start of `linbtf.cli`'s import in a file outside tmp_path and then holds the import for 30 s; the
    # signal is sent once the mark exists.
    mark = tmp_path.parent / f"{tmp_path.name}-importing"
    hook = (
        "import sys, time\n"
        "class Slow:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name == 'linbtf.cli':\n"
        f"            open({str(mark)!r}, 'w').close(); time.sleep(30)\n"
        "        return None\n"
        "sys.meta_path.insert(0, Slow())\n"
    )
    code = hook + "import _linbtf_entry; sys.argv = ['linbtf', '--version']; sys.exit(_linbtf_entry.main())"
    control = hook + "import linbtf.cli"  # the package imported without the entry
    results = {}
    for name, src in (("entry", code), ("control", control)):
        mark.unlink(missing_ok=True)
        p = subprocess.Popen([sys.executable, "-c", src], stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=tmp_path)
        deadline = time.monotonic() + 60
        while not mark.exists() and p.poll() is None and time.monotonic() < deadline:
            time.sleep(0.01)
        assert mark.exists(), f"{name}: the import of linbtf.cli never started"
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=30)
        results[name] = (p.returncode, out.decode(), err.decode())
    mark.unlink(missing_ok=True)
    rc, out, err = results["entry"]
    assert rc == 130 and err == "linbtf: interrupted\n" and out == "", results["entry"]  # no version printed
    # negative control: the same signal at the same moment without the entry's handler is Python's traceback
    rc, _, err = results["control"]
    assert "KeyboardInterrupt" in err and "Traceback" in err, results["control"]
    assert not any(tmp_path.iterdir())  # nothing written
