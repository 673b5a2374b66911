"""No traceback, ever: every verb over generated bad arguments and damaged files exits 0 or 2 in one line.

A hypothesis strategy draws a verb, then a command line from that verb's own
options, good and damaged files, and values that are wrong in every way a user
gets them wrong (negative, zero, text, empty, NaN, out of range). Whatever it
draws, ``linbtf`` must answer with status 0 or 2 (argparse's and linbtf's
refusal), never a traceback and never status 1 (linbtf's own "internal
error" line, which marks a bug). The long-running verbs (demo, experiments)
are left out: their arguments are the same types as those drawn here.
"""

import argparse
import contextlib
import io as _io
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import linbtf
from linbtf.cli import all_parsers, build_parser, main

SKIP = ("linbtf demo", "linbtf experiment")
#: Options that run until interrupted (a server), not a bad-argument case.
NOT_DRAWN = ("--serve",)


def _leaf_verbs():
    out = {}
    for p in all_parsers(build_parser()):
        subs = [a for a in p._actions if isinstance(a, argparse._SubParsersAction)]
        if subs or p.prog.startswith(SKIP):
            continue
        opts = [
            a
            for a in p._actions
            if a.option_strings and not isinstance(a, argparse._HelpAction) and a.help != argparse.SUPPRESS
        ]
        out[tuple(p.prog.split()[1:])] = [a.option_strings[-1] for a in opts if a.option_strings[-1] not in NOT_DRAWN]
    return out


VERBS = _leaf_verbs()


@pytest.fixture(scope="module")
def files(tmp_path_factory, small_sampling):
    """Good and damaged files for the fuzz (which may overwrite them: a drawn OUT can be any of them)."""
    return _make_files(tmp_path_factory.mktemp("fuzz"), small_sampling)


@pytest.fixture(scope="module")
def pristine(tmp_path_factory, small_sampling):
    """The same files for the tests that need them as made."""
    return _make_files(tmp_path_factory.mktemp("pristine"), small_sampling)


def _make_files(d, small_sampling):
    btf = linbtf.synth.material("wood", 6, sampling=small_sampling, rng=2)
    linbtf.io.write(d / "w.npz", btf)
    model = linbtf.fit(btf, 4)
    linbtf.io.write(d / "m.npz", model)
    linbtf.io.write(d / "m.btf", linbtf.fit(btf, 4, color_model="rgb"))
    linbtf.io.write(d / "w.zarr", btf)
    basis = linbtf.basis.train([model], 3)
    linbtf.io.write(d / "b.npz", basis)
    raw = (d / "w.npz").read_bytes()
    (d / "trunc.npz").write_bytes(raw[: len(raw) // 2])
    (d / "garbage.btf").write_bytes(b"!DFMF08FCR" + bytes(range(256)) * 4)
    (d / "binary.json").write_bytes(raw[:300])
    (d / "empty.npz").write_bytes(b"")
    linbtf.io.write(d / "dmg.zarr", btf)
    shard = next(p for p in sorted((d / "dmg.zarr" / "data" / "c").rglob("*")) if p.is_file())
    b = bytearray(shard.read_bytes())
    b[-6] ^= 0xFF
    shard.write_bytes(bytes(b))
    (d / "photos").mkdir()
    (d / "photos" / "light_directions.txt").write_text("0 0 1\n0.3 0 0.9\n")
    from PIL import Image

    for i in range(2):
        Image.fromarray(np.full((3, 4, 3), 40 * (i + 1), np.uint8)).save(d / "photos" / f"{i}.png")
    (d / "out").mkdir()
    names = [
        "w.npz",
        "m.npz",
        "m.btf",
        "w.zarr",
        "b.npz",
        "trunc.npz",
        "garbage.btf",
        "binary.json",
        "empty.npz",
        "dmg.zarr",
        "photos",
        "missing.npz",
        "out",
    ]
    outputs = ["out/o.npz", "out/o.zarr", "out/o.btf", "out/o.png", "out/o.exr", "out/o.json", "out/dir"]
    return [str(d / n) for n in names], [str(d / n) for n in outputs]


VALUES = [
    "-1",
    "0",
    "1",
    "3",
    "40",
    "abc",
    "",
    "nan",
    "inf",
    "-0.5",
    "1e9",
    "30,45",
    "0,0,1",
    "200,0",
    "logY",
    "R",
    "ubo2014",
    "2G",
    "x,y",
]


@st.composite
def argvs(draw, files):
    inputs, outputs = files
    verb = draw(st.sampled_from(sorted(VERBS)))
    opts = VERBS[verb]
    argv = list(verb)
    for _ in range(draw(st.integers(0, 6))):
        kind = draw(st.sampled_from(["file", "option", "option", "value"]))
        if kind == "file":
            argv.append(draw(st.sampled_from(inputs)))
        elif kind == "value":
            argv.append(draw(st.sampled_from(VALUES)))
        elif opts:
            opt = draw(st.sampled_from(opts))
            argv.append(opt)
            if opt in ("-o", "--output", "--out"):
                argv.append(draw(st.sampled_from(outputs)))
            elif draw(st.booleans()):
                argv.append(draw(st.sampled_from(VALUES + inputs)))
    return argv


def _run(argv):
    out, err = _io.StringIO(), _io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse: 0 for --help, 2 for a bad command line
            code = exc.code
    return code, err.getvalue()


def test_every_verb_is_drawn():
    assert {"import", "export", "compare", "fit", "info", "convert"} <= {v[0] for v in VERBS}
    assert ("basis", "train") in VERBS and ("sparse", "reconstruct") in VERBS


@settings(
    max_examples=300,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(data=st.data())
def test_no_traceback_over_generated_argv(files, data):
    argv = data.draw(argvs(files))
    code, err = _run(argv)
    assert "Traceback" not in err, (argv, err)
    assert code in (0, 2), (argv, code, err)


@pytest.mark.parametrize(
    "argv",
    [
        ["search", "{w}", "--basis", "{b}", "--database", "{w}", "--top", "-1"],
        ["sampling", "{w}x"],
        ["fit", "{dmg}", "--rank", "2"],
        ["convert", "{dmg}", "{o}"],
        ["compare", "{w}", "{dmg}"],
    ],
)
def test_the_issues_tracebacks(pristine, argv):
    inputs, outputs = pristine
    names = {"w": inputs[0], "b": inputs[4], "dmg": inputs[9], "o": outputs[0]}
    argv = [a.format(**names) for a in argv]
    if argv[0] == "sampling":
        argv[1] = inputs[7]  # binary content where a JSON is expected
    code, err = _run(argv)
    last = err.strip().splitlines()[-1]
    assert code == 2 and "Traceback" not in err and last.startswith("linbtf ") and "error" in last, (argv, err)
    if "dmg" in " ".join(argv) and argv[0] != "fit":
        assert "dmg.zarr/data/c/" in err  # the damaged chunk is named


def test_closed_stdout_is_not_an_error(tmp_path):
    """`linbtf ... | head -c 10`: the reader goes away; linbtf stops quietly with status 0."""
    s = linbtf.sampling.ubo2003()
    rng = np.random.default_rng(0)
    for name in ("a", "b"):
        linbtf.io.write(tmp_path / f"{name}.npz", linbtf.Btf(rng.uniform(0.1, 1, (3, s.n, 2)), s, (1, 2)))
    # --json prints every texture's error: 6561 numbers, far more than a pipe buffer (64 KiB), so the
    # writes after head has gone fail with EPIPE.
    cmd = (
        f"{sys.executable} -m linbtf.cli compare {tmp_path / 'a.npz'} {tmp_path / 'b.npz'} --json "
        f"| head -c 10 >/dev/null; echo ${{PIPESTATUS[0]}}"
    )
    r = subprocess.run(["bash", "-c", cmd], capture_output=True, text=True, timeout=120)
    assert r.stdout.strip() == "0", r
    assert "Traceback" not in r.stderr and "BrokenPipe" not in r.stderr, r.stderr
    # Negative control: a plain Python program writing as much reports the broken pipe.
    ctrl = subprocess.run(
        ["bash", "-c", f"{sys.executable} -c \"print('x' * 300000)\" | head -c 10 >/dev/null; echo ${{PIPESTATUS[0]}}"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert ctrl.stdout.strip() != "0" or "BrokenPipe" in ctrl.stderr


#: Verbs that write, for the signal fuzz: a command line with {D} (the inputs' folder) and {O} (the output).
SIGNALLED = [
    ["synth", "wood", "--size", "12", "--sampling", "ubo2003", "-o", "{O}.npz"],
    ["synth", "wood", "--size", "6", "--sampling", "ubo2003", "-o", "{O}.btf"],
    ["synth", "leather", "--size", "8", "--sampling", "ubo2003", "-o", "{O}.zarr"],
    ["convert", "{D}/w.npz", "{O}.btf"],
    ["convert", "{D}/w.npz", "{O}.zarr"],
    ["fit", "{D}/w.npz", "--rank", "3", "-o", "{O}.npz"],
    ["export", "{D}/w.npz", "--light", "0", "--light", "30,90", "-o", "{O}.png"],
]


def _supervising(pid: int) -> bool:
    """Whether the command line ``pid`` runs its verb yet (its child, the verb's process, exists)."""
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as fh:
            return bool(fh.read().split())
    except OSError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc to see the verb start")
@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(argv=st.sampled_from(SIGNALLED), delay=st.floats(0.0, 1.5))
def test_ctrl_c_at_any_moment(argv, delay, pristine, tmp_path):
    """SIGINT at a drawn moment of a drawn verb: status 130 within 1.5 s ("interrupted", nothing written,
    no temporary left) or, if the verb had finished, 0 and its output; never a traceback."""
    import signal
    import time

    work = tmp_path / f"sig{time.monotonic_ns()}"
    work.mkdir()
    argv = [a.format(D=Path(pristine[0][0]).parent, O=work / "out") for a in argv]
    p = subprocess.Popen(
        [sys.executable, "-m", "linbtf.cli", *argv, "-q"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        deadline = time.monotonic() + 120
        while not _supervising(p.pid) and p.poll() is None:
            assert time.monotonic() < deadline
            time.sleep(0.01)
        time.sleep(delay)
        t0 = time.monotonic()
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=30)
        seconds = time.monotonic() - t0
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    left = sorted(f.name for f in work.iterdir())
    assert "Traceback" not in err, err
    assert not [n for n in left if n.startswith(".")], left  # no temporary file or folder
    if p.returncode == 130:
        assert seconds < 1.5, seconds
        assert err.strip().splitlines()[-1].endswith("interrupted"), err
        assert left == [], left
    else:
        assert p.returncode == 0, err  # finished before the signal: its outputs complete
        assert left, err
