"""The memory budget under a real kernel limit: ``linbtf fit --memory B`` in a memory cgroup of B + an allowance.

A cgroup v1 memory controller (``/sys/fs/cgroup/memory``, writable: root) caps
a child process; the kernel kills it (SIGKILL) when it needs more than the
cap and no page cache is left to reclaim. The fit runs in a subprocess
placed in a fresh child cgroup before it starts, capped at the budget plus
:data:`ALLOWANCE` for the interpreter (Python, NumPy, SciPy, zarr and linbtf
imported, measured below), in memory and out of core. Skipped with the
reason where no writable cgroup v1 memory controller exists.
"""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import linbtf
from linbtf.io import store

CGROUP = Path("/sys/fs/cgroup/memory")
#: The interpreter and its imports (what the process holds before the fit's budget: 45 MiB measured here,
#: page cache of the imported files included); test_the_interpreter_fits_its_allowance checks it. The
#: out-of-core fit below peaked at 188 MiB in all; before the planner counted the colour conversion of
#: the block read ahead it peaked at 412 MiB, beyond budget + allowance (320 MiB).
ALLOWANCE = 128 * 2**20
SRC = str(Path(linbtf.__file__).resolve().parents[1])


class Cgroup:
    """A child memory cgroup capped at ``limit`` bytes (swap included where the kernel accounts it)."""

    def __init__(self, name: str, limit: int):
        self.path = CGROUP / f"linbtf-test-{os.getpid()}-{name}"
        self.path.mkdir()
        (self.path / "memory.limit_in_bytes").write_text(str(limit))
        memsw = self.path / "memory.memsw.limit_in_bytes"
        if memsw.exists():
            memsw.write_text(str(limit))

    def run(self, args, timeout=600) -> subprocess.CompletedProcess:
        procs = str(self.path / "cgroup.procs")

        def enter():  # in the child, before exec: everything it allocates is charged to the cgroup
            with open(procs, "w") as fh:
                fh.write(str(os.getpid()))

        env = dict(os.environ, PYTHONPATH=SRC)
        return subprocess.run(
            [sys.executable, *args], preexec_fn=enter, env=env, capture_output=True, text=True, timeout=timeout
        )

    @property
    def peak(self) -> int:
        return int((self.path / "memory.max_usage_in_bytes").read_text())

    def remove(self):
        try:
            self.path.rmdir()
        except OSError:
            pass


@pytest.fixture
def cgroup():
    if not (CGROUP / "cgroup.procs").exists():
        pytest.skip(f"no cgroup v1 memory controller at {CGROUP}")
    if not os.access(CGROUP, os.W_OK):
        pytest.skip(f"{CGROUP} is not writable (needs root)")
    made = []

    def make(name, limit):
        try:
            cg = Cgroup(name, limit)
        except OSError as exc:
            pytest.skip(f"cannot create a child memory cgroup: {exc}")
        made.append(cg)
        return cg

    yield make
    for cg in made:
        cg.remove()


def _rgb_store(folder, sampling, shape, seed=0):
    rng = np.random.default_rng(seed)
    n, m = sampling.n, shape[0] * shape[1]
    low = rng.random((3, n, 8)).astype(np.float32) @ rng.random((8, m)).astype(np.float32)
    data = (low + 0.05 * rng.random((3, n, m), dtype=np.float32)).astype(np.float32)
    btf = linbtf.Btf(data, sampling=sampling, shape=shape, channels=("R", "G", "B"), color_model="rgb", name="c")
    return store.write_store(folder / "c.zarr", btf), data.nbytes


def test_the_cap_kills_what_exceeds_it_negative_control(cgroup):
    cg = cgroup("control", ALLOWANCE)
    res = cg.run(["-c", f"import numpy as np; a = np.ones({2 * ALLOWANCE // 8}); print(a.sum())"])
    assert res.returncode == -9, (res.returncode, res.stderr[-500:])


def test_the_interpreter_fits_its_allowance(cgroup, small_sampling, tmp_path):
    path, _ = _rgb_store(tmp_path, small_sampling, (10, 10))
    cg = cgroup("baseline", ALLOWANCE)
    code = (
        "import numpy, scipy.linalg, zarr, tqdm, linbtf, linbtf.cli, linbtf.scale.outofcore, linbtf.color, "
        "linbtf.io.store;"
        f"linbtf.io.store.BtfStore({str(path)!r})"
    )
    res = cg.run(["-c", code])
    assert res.returncode == 0, res.stderr[-500:]
    assert cg.peak < ALLOWANCE


@pytest.mark.parametrize("where", ["out of core", "in memory"])
def test_fit_stays_within_budget_plus_allowance(cgroup, small_sampling, tmp_path, where):
    # Out of core: 3 x 361 x 60,000 float32 = 260 MB against 192 MiB, so that the blocks are wide (the
    # colour conversion of a block read ahead, uncounted, then costs more than the allowance: this test
    # failed before the planner counted it); in memory: 18 MB against 64 MiB (2.5 x 18 < 64).
    budget = (192 if where == "out of core" else 64) * 2**20
    shape = (200, 300) if where == "out of core" else (50, 85)
    path, nbytes = _rgb_store(tmp_path, small_sampling, shape)
    assert (2.5 * nbytes > budget) == (where == "out of core")
    cg = cgroup(where.replace(" ", "-"), budget + ALLOWANCE)
    res = cg.run(
        [
            "-m",
            "linbtf.cli",
            "fit",
            str(path),
            "--rank",
            "16",
            "--memory",
            str(budget),
            "--color-model",
            "ubo2014",
            "--method",
            "randomized",
            "--channel",
            "logY",
            "--json",
            "-q",
        ]
    )
    assert res.returncode == 0, (
        f"killed or failed ({res.returncode}), peak {cg.peak / 2**20:.0f} MiB: {res.stderr[-800:]}"
    )
    import json

    out = json.loads(res.stdout)
    assert out["out_of_core"] == (where == "out of core")
