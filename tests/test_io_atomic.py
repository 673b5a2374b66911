"""No data lost: a writer killed (SIGKILL) mid-write leaves the old file or none, never one that reads as valid."""

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import linbtf
from linbtf import io
from linbtf.errors import LinbtfError

# The child writes through the real writer and the real atomic_write; only the file object is slowed
# (every write call sleeps), so that the parent's SIGKILL lands in the middle of the write.
CHILD = textwrap.dedent("""
    import contextlib, sys, time
    import numpy as np
    import linbtf
    from linbtf import _atomic, io
    from linbtf.io import npz, ubo

    real = _atomic.atomic_write

    @contextlib.contextmanager
    def slow(path, mode="wb"):
        with real(path, mode) as fh:
            class Slow:
                calls = 0
                def write(self, b):
                    time.sleep(0.01 + len(b) / 4e6)  # about 0.25 s per MB
                    done = fh.write(b)
                    Slow.calls += 1
                    if Slow.calls == 3:
                        fh.flush()
                        print("WROTE", flush=True)  # part of the file is on disk, much is still to come
                    return done
                def __getattr__(self, name):
                    return getattr(fh, name)
            print("OPEN", flush=True)
            yield Slow()

    ubo.writer.atomic_write = npz.atomic_write = slow
    ubo.layout.CHUNK_VALUES = 64  # SxV in many small writes
    path, fmt = sys.argv[1], sys.argv[2]
    rng = np.random.default_rng(1)
    s = linbtf.sampling.Sampling.tensor(linbtf.sampling.ring_directions([0, 30], [1, 6]),
                                        linbtf.sampling.ring_directions([0, 30], [1, 6]))
    btf = linbtf.Btf(rng.uniform(0.1, 1, size=(3, s.n, 40 * 40)), s, (40, 40))
    model = linbtf.fit(btf, 8, method="exact")
    if fmt == "btf":
        io.write(path, model, dtype="single")
    else:
        io.write(path, btf)
    print("DONE", flush=True)
""")


def _kill_mid_write(path: Path, fmt: str, after: str) -> bool:
    """Run the child and SIGKILL it once it printed ``after`` (``OPEN``: temporary file created,
    ``WROTE``: three writes done); whether it had finished (it never should: its write takes seconds)."""
    env = dict(os.environ, PYTHONPATH=str(Path(linbtf.__file__).parents[1]))
    p = subprocess.Popen([sys.executable, "-c", CHILD, str(path), fmt], stdout=subprocess.PIPE, env=env, text=True)
    try:
        while True:
            line = p.stdout.readline()
            assert line, "the child ended before writing"
            if line.strip() == after:
                break
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=30)
        finished = "DONE" in p.stdout.read()
    finally:
        if p.poll() is None:
            p.kill()
    return finished


@pytest.mark.parametrize("fmt", ["btf", "npz"])
def test_killed_writer_leaves_old_file_or_none(tmp_path, wood_small, fmt):
    old_obj = linbtf.fit(wood_small, 2) if fmt == "btf" else wood_small
    # With an old file: it survives byte for byte.
    target = tmp_path / f"old.{fmt}"
    io.write(target, old_obj)
    before = target.read_bytes()
    assert not _kill_mid_write(target, fmt, "WROTE")
    assert target.read_bytes() == before
    io.read(target)
    # Without one: nothing appears (killed just after the temporary file was created).
    fresh = tmp_path / f"fresh.{fmt}"
    assert not _kill_mid_write(fresh, fmt, "OPEN")
    assert not fresh.exists()
    # The killed writers' temporary files are left (no process survives SIGKILL to remove them),
    # but none of them reads as valid.
    leftovers = sorted(tmp_path.glob(".*.part"))
    assert len(leftovers) == 2
    assert max(p.stat().st_size for p in leftovers) > 0  # a kill really hit a partly written file
    for part in leftovers:
        with pytest.raises(LinbtfError):
            io.read(part)
    # Negative control: the same bytes completed are a valid file, so the check above can fail.
    io.read(target)
