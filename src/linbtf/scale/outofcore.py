"""Truncated SVD of a BTF larger than memory: streamed passes over column blocks.

Two backends, the same mathematics as the in-memory ones of
:mod:`linbtf.linalg.svd`, reorganised so that the (n, m) matrix B is only ever
read one column block B_j = B[:, a:b] at a time, in a fixed memory budget:

``gram``
    G = sum_j B_j B_j^T accumulated in float64 (one pass; exact for the
    leading components, it loses those below about sqrt(eps_64) sigma_1),
    U and S from its eigenvectors. The right factor needs a second pass,
    X = U^T B and the small SVD of X (the re-factorisation of DESIGN.md 2.3);
    ``factors="US"`` skips it, which is all a common basis needs. Needs the
    n x n float64 matrix in memory.
``randomized``
    Halko, Martinsson and Tropp's range finder with q power iterations,
    2q + 2 passes: Y = B Omega (Omega generated per block from the seed, so
    a resumed run draws the same numbers); then per iteration
    Z = B^T Q, kept on disk as a scratch (m x l) array, orthonormalised
    through its float64 Gram matrix (Z^T Z = sum_j Z_j^T Z_j), and
    Y = B P; ``power_iters="auto"`` stops on the rule of the in-memory
    backend (the rank-k error of the current subspace comes free with each
    orthonormalisation). Memory: a few n x l and l x l arrays, two blocks
    and the (m x k) output.

Every pass reads its next block in a background thread while the current one
is multiplied, shows a progress bar with the read throughput, and, given a
``checkpoint`` folder, saves its accumulators there (atomically, every
``checkpoint_seconds``): a run stopped halfway resumes from the last saved
block, skips finished passes, and gives the same numbers as an uninterrupted
one, since every block's contribution is computed and added in the same order.

References
----------
Halko, Martinsson, Tropp, SIAM Review 53(2), 2011, Algorithms 4.3/4.4 and
section 6 (pass-efficient variants); den Brok, Weinmann, Klein 2015, section 3.
"""

from __future__ import annotations

import concurrent.futures
import json
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.linalg

from .._atomic import atomic_write
from ..errors import LinbtfError, ShapeError
from ..linalg.svd import (GRAM_MAX_N, MAX_POWER_ITERS, SvdInfo, _converged, _default_oversample, _norm2,
                          _rank_k_error, _svd_small)
from .source import ColumnSource, as_source, memory_budget

__all__ = ["svd", "gram_matrix", "plan", "top_eigh", "OutOfCoreInfo", "CheckpointMismatch", "Interrupted"]

log = logging.getLogger("linbtf.scale")


class CheckpointMismatch(LinbtfError):
    """A checkpoint folder that belongs to another job (other data, rank or settings)."""


class Interrupted(LinbtfError):
    """Raised by the ``stop_after_blocks`` test hook: the run stopped as if killed."""


@dataclass
class OutOfCoreInfo(SvdInfo):
    """What an out-of-core SVD did; :class:`~linbtf.linalg.svd.SvdInfo` plus the I/O.

    Attributes
    ----------
    block_columns : int
        Columns per block.
    memory_budget : int
        Bytes planned for.
    planned_bytes : int
        Bytes the plan allocates at most (fixed arrays plus two blocks).
    bytes_read : int
        Bytes of B read, all passes.
    read_seconds : float
        Time spent waiting for blocks (not hidden behind computation).
    blocks_done, blocks_resumed : int
        Blocks processed in this run, and blocks skipped because a checkpoint
        had them.
    norm2 : float
        ||B||^2, accumulated in float64 during the first pass.
    pass_seconds : list of float
        Wall time of each pass over B.
    """

    block_columns: int = 0
    memory_budget: int = 0
    planned_bytes: int = 0
    bytes_read: int = 0
    read_seconds: float = 0.0
    blocks_done: int = 0
    blocks_resumed: int = 0
    norm2: float = float("nan")
    pass_seconds: list = field(default_factory=list)

    @property
    def read_throughput(self) -> float:
        """Bytes of B per second of wall time over the passes."""
        total = sum(self.pass_seconds)
        return self.bytes_read / total if total > 0 else float("nan")


# -- planning --------------------------------------------------------------------------------------

#: The store reader's buffers besides the block itself: zarr decodes up to ``async.concurrency``
#: (default 10) inner chunks of 256 KiB at once.
READER_BYTES = 16 * 256 * 1024

#: Balance of compute and I/O for the ``auto`` choice: flops that take as long as reading one byte
#: (about 100 GFLOP/s of GEMM against 0.5 GB/s of disk).
FLOPS_PER_BYTE = 200


def _gram_fixed(n: int, m: int, k: int, factors: str) -> int:
    # G and eigh's copy of it, plus X = U^T B (k x m) and gesdd's workspace for it.
    return 2 * 8 * n * n + (3 * 4 * k * m if factors == "USV" else 0) + 4 * n * k * 2


def _rand_fixed(n: int, m: int, k: int, l: int, factors: str) -> int:
    # Y (float64), Q and its QR copy, small l x l matrices, and the (m x k) right factor.
    return 8 * n * l + 2 * 4 * n * l + 8 * 8 * l * l + (4 * m * k if factors == "USV" else 0)


def _per_column(n: int, l: int, method: str) -> int:
    # Two blocks in flight (the current one and the prefetch), the shard the reader holds while
    # it fills the prefetched block (at most a block's width of it), and the block's temporaries.
    if method == "gram":
        return 3 * 4 * n + 8 * n
    return 3 * 4 * n + 3 * 4 * l + 8 * l


def plan(n: int, m: int, k: int, *, memory: int, method: str = "auto", oversample: int | None = None,
         factors: str = "USV", align: int = 1) -> tuple[str, int, int, str]:
    """Backend, block width and planned bytes for an out-of-core rank-k SVD of an (n, m) matrix.

    ``auto`` chooses the Gram backend where its n x n float64 matrix fits the
    budget (and n <= GRAM_MAX_N) and its cost, counting I/O as
    :data:`FLOPS_PER_BYTE` flops a byte, is below that of ~6 randomized passes:
    small n (up to about 1,600 + 6 l angle pairs). Blocks are as wide as the
    rest of the budget allows, in multiples of ``align``.

    Returns
    -------
    method : str
    block_columns : int
    planned_bytes : int
    reason : str

    Raises
    ------
    ShapeError
        The budget cannot hold the fixed arrays and one aligned block; the
        message says how much is needed.
    """
    l = min(n, k + (_default_oversample(k) if oversample is None else int(oversample)))
    gram_fixed = _gram_fixed(n, m, k, factors) + READER_BYTES
    if method == "auto":
        fits = n <= GRAM_MAX_N and gram_fixed + _per_column(n, l, "gram") * max(align, 1) <= memory
        # Cost per column, in flops, a pass of 4n bytes counted as FLOPS_PER_BYTE flops each: the
        # Gram method makes 2 passes (1 with factors="US") and n^2 float64 multiply-adds (twice
        # the float32 cost); the randomized one about 6 passes of 2 n l flops.
        passes_gram = 2 if factors == "USV" else 1
        cost_gram = passes_gram * 4 * n * FLOPS_PER_BYTE + 2 * 2 * n * n
        cost_rand = 6 * (4 * n * FLOPS_PER_BYTE + 2 * n * l)
        if fits and cost_gram <= cost_rand:
            method, reason = "gram", (f"the {n} x {n} Gram matrix fits the budget and costs less than ~6 "
                                      f"randomized passes of width {l}")
        else:
            method = "randomized"
            reason = (f"~6 passes of width {l} cost less than the {n} x {n} Gram matrix" if fits else
                      f"the {n} x {n} Gram matrix does not fit {memory / 2**30:.2f} GiB (or n > {GRAM_MAX_N})")
    elif method in ("gram", "randomized"):
        reason = "requested"
        if method == "gram" and n > GRAM_MAX_N:
            raise ShapeError(f"method='gram' needs an {n} x {n} Gram matrix; above {GRAM_MAX_N} the bundled "
                             "LAPACK has crashed on this machine: use method='randomized'")
    else:
        raise ValueError(f"unknown out-of-core method {method!r}; available: auto, gram, randomized")
    fixed = gram_fixed if method == "gram" else _rand_fixed(n, m, k, l, factors) + READER_BYTES
    per_col = _per_column(n, l, method)
    # Whole shards read sequentially; where the budget cannot hold one, whole inner chunks (256
    # columns, still one read per chunk), then any width.
    width = 0
    for step in dict.fromkeys((max(1, int(align)), min(256, max(1, int(align))), 1)):
        width = (memory - fixed) // per_col // step * step
        if width >= step:
            break
    if width < 1:
        need = fixed + per_col * max(1, int(align))
        raise ShapeError(f"a memory budget of {memory / 2**20:.0f} MiB cannot hold the {method} method's "
                         f"arrays and one block of columns for a {n} x {m} matrix at rank {k}: "
                         f"it needs at least {need / 2**20:.0f} MiB")
    width = min(width, m)
    return method, int(width), int(fixed + per_col * width), reason


# -- checkpoints -----------------------------------------------------------------------------------

class _Checkpoint:
    """Accumulators of finished and unfinished passes in a folder, written atomically.

    ``<stage>.npz`` holds a stage's arrays *and* the next block to do, in one
    file renamed into place, so that a kill at any instant leaves a
    consistent pair (a separate index file could disagree with the arrays it
    describes and make a resumed run add a block twice). ``state.json``
    records the job's key (data, method, rank, sketch, block width), written
    before any stage, and lists the stages saved so far (for people and
    tests; readers trust the ``.npz`` files). The scratch matrix Z lives in
    ``Z.f32`` as raw float32.
    """

    _NEXT = "__next_block__"

    def __init__(self, folder: Path | None, key: dict, every: float):
        self.folder, self.key, self.every = folder, key, every
        self.stages: dict[str, int] = {}
        if folder is None:
            return
        folder.mkdir(parents=True, exist_ok=True)
        state = folder / "state.json"
        if state.exists():
            saved = json.loads(state.read_text())
            if saved.get("key") != key:
                diff = sorted(k for k in set(key) | set(saved.get("key", {}))
                              if key.get(k) != saved.get("key", {}).get(k))
                raise CheckpointMismatch(f"{folder}: the checkpoint belongs to another job (differs in "
                                         f"{', '.join(diff)}); remove it or use another folder")
            self.stages = {k: int(v) for k, v in saved.get("stages", {}).items()}
        else:
            self._write_state()

    def _write_state(self) -> None:
        with atomic_write(self.folder / "state.json", "w") as fh:
            json.dump({"key": self.key, "stages": self.stages}, fh)

    def load(self, stage: str) -> tuple[int, dict | None]:
        """Next block and saved arrays of ``stage`` (0 and None when it has not begun)."""
        f = None if self.folder is None else self.folder / f"{stage}.npz"
        if f is None or not f.exists():
            return 0, None
        with np.load(f) as z:
            arrays = {k: z[k] for k in z.files if k != self._NEXT}
            return int(z[self._NEXT]), arrays

    def save(self, stage: str, next_block: int, arrays: dict) -> None:
        if self.folder is None:
            return
        with atomic_write(self.folder / f"{stage}.npz") as fh:
            np.savez(fh, **arrays, **{self._NEXT: np.array(next_block)})
        self.stages[stage] = next_block
        self._write_state()


class _Scratch:
    """The (m x l) float32 matrix Z on disk, read and written one row block at a time."""

    def __init__(self, path: Path, m: int, l: int):
        self.path, self.m, self.l = path, m, l
        if not path.exists() or path.stat().st_size != 4 * m * l:
            with open(path, "wb") as fh:
                fh.truncate(4 * m * l)

    def write(self, a: int, block: np.ndarray) -> None:
        with open(self.path, "r+b") as fh:
            fh.seek(4 * a * self.l)
            fh.write(np.ascontiguousarray(block, dtype=np.float32).tobytes())

    def read(self, a: int, b: int) -> np.ndarray:
        with open(self.path, "rb") as fh:
            fh.seek(4 * a * self.l)
            out = np.fromfile(fh, dtype=np.float32, count=(b - a) * self.l)
        return out.reshape(b - a, self.l)


# -- the pass machinery ----------------------------------------------------------------------------

class _Runner:
    """Runs passes over the blocks of a source with prefetch, progress, checkpoints and accounting."""

    def __init__(self, source: ColumnSource, width: int, info: OutOfCoreInfo, ckpt: _Checkpoint,
                 progress: bool, stop_after_blocks: int | None):
        self.source, self.info, self.ckpt, self.progress = source, info, ckpt, progress
        self.blocks = source.blocks(width)
        self.stop_after = stop_after_blocks
        self.done_this_run = 0

    def run(self, stage: str, acc: dict, step, *, reads_data: bool = True, flops_per_col: float = 0.0):
        """Apply ``step(j, a, b, block, acc)`` to every block from the checkpoint on; the accumulators.

        ``acc`` maps names to arrays updated in place by ``step``; they (and the
        next block index) are what a checkpoint stores. A finished stage is
        returned from the checkpoint without reading anything.
        """
        from tqdm.auto import tqdm

        start, saved = self.ckpt.load(stage)
        if saved is not None:
            for k in acc:
                acc[k][...] = saved[k]
            self.info.blocks_resumed += start
        if start >= len(self.blocks):
            return acc
        todo = self.blocks[start:]
        total = sum(b - a for a, b in todo) * self.source.n * 4
        t0 = time.perf_counter()
        last_save = t0
        reader = self.source.read if reads_data else (lambda a, b: None)
        with concurrent.futures.ThreadPoolExecutor(max_workers=1) as pool, \
                tqdm(total=total, unit="B", unit_scale=True, unit_divisor=1024, desc=stage,
                     disable=not self.progress or not reads_data, leave=False) as bar:
            nxt = pool.submit(reader, *todo[0])
            for i, (a, b) in enumerate(todo):
                tw = time.perf_counter()
                block = nxt.result()
                self.info.read_seconds += time.perf_counter() - tw
                if i + 1 < len(todo):
                    nxt = pool.submit(reader, *todo[i + 1])
                tg = time.perf_counter()
                step(start + i, a, b, block, acc)
                self.info.gemm_seconds += time.perf_counter() - tg
                self.info.gemm_flops += flops_per_col * (b - a)
                del block
                if reads_data:
                    self.info.bytes_read += (b - a) * self.source.n * 4
                    bar.update((b - a) * self.source.n * 4)
                self.info.blocks_done += 1
                self.done_this_run += 1
                now = time.perf_counter()
                last = i + 1 == len(todo)
                if last or now - last_save >= self.ckpt.every:
                    self.ckpt.save(stage, start + i + 1, acc)
                    last_save = now
                if self.stop_after is not None and self.done_this_run >= self.stop_after and not last:
                    self.ckpt.save(stage, start + i + 1, acc)
                    raise Interrupted(f"stopped after {self.done_this_run} blocks (test hook)")
        if reads_data:
            self.info.passes += 1
            self.info.pass_seconds.append(time.perf_counter() - t0)
        return acc


def _omega(seed: int, a: int, b: int, l: int) -> np.ndarray:
    """Rows a:b of the Gaussian sketch: a function of (seed, a) only, so resumes and workers agree."""
    return np.random.default_rng([seed, a]).standard_normal((b - a, l), dtype=np.float32)


def _sym_eig_desc(G: np.ndarray):
    w, W = scipy.linalg.eigh(G, check_finite=False)
    return w[::-1], W[:, ::-1]


def _orth_from_gram(G: np.ndarray):
    """C, M and singular values with P = Z C orthonormal and Z = P M, from G = Z^T Z (float64)."""
    w, W = _sym_eig_desc(G)
    if w[-1] <= 1e-13 * w[0]:
        raise LinbtfError("the sketch is numerically rank deficient: the data has lower rank than "
                          "k + oversample; use a smaller rank or method='gram'")
    sw = np.sqrt(w)
    return (W / sw), sw[:, None] * W.T, sw


def _power_step(G: np.ndarray, k: int, norm2: float, info: OutOfCoreInfo, last: bool, auto: bool):
    """After Z = B^T Q: its orthonormaliser C (float32), Z = P M, and whether to stop iterating.

    The singular values of M are those of Q^T B, the current rank-l model, so
    the rank-k error of this subspace (``info.history``) decides the automatic
    stop as in :func:`linbtf.linalg.truncated_svd`.
    """
    C, M, S = _orth_from_gram(G)
    err = _rank_k_error(S, k, norm2)
    info.history.append(err)
    info.error_estimate = err
    return C.astype(np.float32), M, last or (auto and _converged(info.history))


def _final_factors(G2: np.ndarray, M: np.ndarray, Q: np.ndarray, k: int):
    """U, S and T (l x k, V_j = (Z_j C) T) from the Gram matrix G2 of P = Z C.

    P is orthonormal only to eps_32 cond(Z); its second Gram step
    P2 = P C2 (P = P2 M2) is orthonormal to float32 rounding, and
    Q^T B = Z^T = (M2 M)^T P2^T gives the small SVD, as in the in-memory backend.
    """
    C2, M2, _ = _orth_from_gram(G2)
    Wm, S, Vmt = _svd_small((M2 @ M).T)
    U = Q @ Wm[:, :k].astype(np.float32)
    return U, S[:k], (C2 @ Vmt[:k].T).astype(np.float32)


# -- backends --------------------------------------------------------------------------------------

def _gram_pass(runner: _Runner) -> tuple[np.ndarray, float]:
    """G = sum_j B_j B_j^T and ||B||^2 in float64, one pass."""
    n = runner.source.n

    def gram_step(j, a, b, block, acc):
        blk = block.astype(np.float64)
        acc["G"] += blk @ blk.T          # numpy's syrk path, as in linalg.svd._gram_matrix
        acc["norm2"] += np.einsum("ij,ij->", blk, blk)

    acc = runner.run("gram", {"G": np.zeros((n, n)), "norm2": np.zeros(())}, gram_step,
                     flops_per_col=float(n) * n)
    return acc["G"], float(acc["norm2"])


def top_eigh(G: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The k leading eigenpairs of a symmetric G, descending: eigenvectors (n, k), eigenvalues >= 0."""
    n = G.shape[0]
    w, U = scipy.linalg.eigh(G, subset_by_index=(n - k, n - 1), check_finite=False, overwrite_a=True,
                             driver="evr")
    return np.ascontiguousarray(U[:, ::-1]), w[::-1].clip(min=0)


def _gram(src: ColumnSource, k: int, runner: _Runner, info: OutOfCoreInfo, factors: str):
    n = src.n
    G, norm2 = _gram_pass(runner)
    U, w = top_eigh(G, k)
    info.error_estimate = _rank_k_error(np.sqrt(w), k, norm2)
    if factors == "US":
        return U.astype(np.float32), np.sqrt(w).astype(np.float32), None, norm2
    U32 = U.astype(np.float32)
    X = np.empty((k, src.m), dtype=np.float32)

    def project_step(j, a, b, block, acc):
        acc["X"][:, a:b] = U32.T @ block

    runner.run("project", {"X": X}, project_step, flops_per_col=2.0 * n * k)
    # The re-factorisation: orthonormal V without dividing by S (DESIGN.md 2.3).
    Ux, S, Vt = _svd_small(X)
    return U32 @ Ux, S, Vt, norm2


def _randomized(src: ColumnSource, k: int, runner: _Runner, info: OutOfCoreInfo, factors: str, *,
                l: int, power_iters, seed: int, scratch: _Scratch):
    n, m = src.n, src.m
    auto = power_iters == "auto"
    q_max = MAX_POWER_ITERS if auto else int(power_iters)

    def sketch_step(j, a, b, block, acc):
        acc["Y"] += block @ _omega(seed, a, b, l)
        acc["norm2"] += _norm2(block)

    acc = runner.run("sketch", {"Y": np.zeros((n, l)), "norm2": np.zeros(())}, sketch_step,
                     flops_per_col=2.0 * n * l)
    norm2 = float(acc["norm2"])
    Q = scipy.linalg.qr(acc["Y"], mode="economic", check_finite=False)[0].astype(np.float32)
    it = 0
    while True:
        def z_step(j, a, b, block, acc, Q=Q):
            Zj = (Q.T @ block).T                        # (b - a, l): B_j^T Q
            scratch.write(a, Zj)
            Zj = Zj.astype(np.float64)
            acc["G"] += Zj.T @ Zj

        G = runner.run(f"Z{it}", {"G": np.zeros((l, l))}, z_step, flops_per_col=2.0 * n * l)["G"]
        C32, M, done = _power_step(G, k, norm2, info, it >= q_max, auto)
        if done:
            break

        def y_step(j, a, b, block, acc, C32=C32):
            acc["Y"] += block @ (scratch.read(a, b) @ C32)   # B_j P_j, P = Z C orthonormal

        Y = runner.run(f"Y{it}", {"Y": np.zeros((n, l))}, y_step, flops_per_col=2.0 * n * l)["Y"]
        Q = scipy.linalg.qr(Y, mode="economic", check_finite=False)[0].astype(np.float32)
        it += 1
    info.power_iters = it
    # P = Z C is orthonormal only to eps_32 cond(Z): a second Gram step on the scratch (no pass over
    # B) makes P2 = P C2 orthonormal to float32 rounding, as in the in-memory backend.

    def p_gram_step(j, a, b, _, acc):
        P = scratch.read(a, b) @ C32
        P = P.astype(np.float64)
        acc["G2"] += P.T @ P

    G2 = runner.run(f"P{it}", {"G2": np.zeros((l, l))}, p_gram_step, reads_data=False)["G2"]
    U, S, T = _final_factors(G2, M, Q, k)
    if factors == "US":
        return U, S, None, norm2
    V = np.empty((m, k), dtype=np.float32)

    def v_step(j, a, b, _, acc):
        acc["V"][a:b] = (scratch.read(a, b) @ C32) @ T

    runner.run(f"V{it}", {"V": V}, v_step, reads_data=False)
    return U, S, np.ascontiguousarray(V.T), norm2


# -- entry point -----------------------------------------------------------------------------------

def _prepare(n: int, m: int, k, method: str, memory, oversample, power_iters, factors: str, align: int):
    """Checked arguments and the plan of an out-of-core or distributed SVD: (k, l, info).

    One home for both entry points' refusals (a rank out of range, a tall
    matrix, unknown factors or power iterations) and for the block plan.
    """
    r = min(n, m)
    if not isinstance(k, (int, np.integer)) or isinstance(k, bool) or not 1 <= k <= r:
        raise ShapeError(f"rank k must be an integer in [1, {r}] for a {n} x {m} matrix, got {k!r}")
    if n > m:
        raise ShapeError(f"out-of-core SVD expects a short, wide matrix (angle pairs x texels); got {n} x {m}")
    if factors not in ("USV", "US"):
        raise ValueError(f"factors must be 'USV' or 'US', got {factors!r}")
    if power_iters != "auto" and (not isinstance(power_iters, (int, np.integer)) or power_iters < 0):
        raise ValueError(f"power_iters must be a non-negative integer or 'auto', got {power_iters!r}")
    k = int(k)
    budget = memory_budget(memory)
    l = min(n, k + (_default_oversample(k) if oversample is None else int(oversample)))
    method, width, planned, reason = plan(n, m, k, memory=budget, method=method, oversample=oversample,
                                          factors=factors, align=align)
    return k, l, OutOfCoreInfo(method=method, reason=reason, block_columns=width, memory_budget=budget,
                               planned_bytes=planned)


def svd(source, k: int, method: str = "auto", *, channel=None, memory=None, oversample: int | None = None,
        power_iters: int | str = "auto", rng: int = 0, factors: str = "USV", checkpoint=None,
        checkpoint_seconds: float = 30.0, progress: bool = True, return_info: bool = False,
        stop_after_blocks: int | None = None):
    """Rank-k truncated SVD of a matrix on disk, in bounded memory.

    Parameters
    ----------
    source : BtfStore, path of a store, zarr.Array, numpy.memmap or ndarray, shape (n, m)
        See :func:`linbtf.scale.source.as_source`; ``channel`` picks a store's
        channel (default ``logY`` where there is one).
    k : int
        Rank, 1 <= k <= min(n, m).
    method : {"auto", "gram", "randomized"}
        ``auto``: Gram where the n x n float64 matrix fits ``memory``.
    memory : int or str, optional
        Budget in bytes (or ``"2G"``); default half of the memory available.
    oversample, power_iters
        As :func:`linbtf.linalg.truncated_svd` (randomized only).
    rng : int
        Seed of the sketch; a given seed gives the same result, resumed or not.
    factors : {"USV", "US"}
        ``"US"`` skips the right factor (Vt is None): what training a common
        basis needs, one pass fewer.
    checkpoint : path, optional
        Folder for resumable state. A second call with the same folder and
        job continues where the first stopped.
    checkpoint_seconds : float
        Least time between two checkpoint writes.
    progress : bool
        Progress bars with throughput.
    return_info : bool
        Also return an :class:`OutOfCoreInfo`.
    stop_after_blocks : int, optional
        Test hook: raise :class:`Interrupted` after this many blocks, as a
        killed run would stop (its checkpoint saved).

    Returns
    -------
    U : ndarray, (n, k) float32
    S : ndarray, (k,)
    Vt : ndarray, (k, m) float32, or None with ``factors="US"``
    info : OutOfCoreInfo, optional

    Raises
    ------
    ShapeError
        A rank out of range, a budget too small (with the size needed), data
        holding NaN or Inf.
    CheckpointMismatch
        ``checkpoint`` holds another job's state.
    """
    t0 = time.perf_counter()
    src = source if isinstance(source, ColumnSource) else as_source(source, channel)
    n, m = src.n, src.m
    k, l, info = _prepare(n, m, k, method, memory, oversample, power_iters, factors, src.align)
    method, width, budget, planned = info.method, info.block_columns, info.memory_budget, info.planned_bytes
    log.info("out-of-core %s: %s; blocks of %d columns, %.0f MiB planned of %.0f MiB", method, info.reason, width,
             planned / 2**20, budget / 2**20)
    key = {"data": src.identity or src.name, "n": n, "m": m, "k": k, "method": method, "width": width,
           "l": l if method == "randomized" else None, "power_iters": str(power_iters), "seed": int(rng),
           "factors": factors}
    folder = Path(checkpoint) if checkpoint is not None else None
    ckpt = _Checkpoint(folder, key, checkpoint_seconds)
    runner = _Runner(_checked(src), width, info, ckpt, progress, stop_after_blocks)
    if method == "gram":
        U, S, Vt, norm2 = _gram(runner.source, k, runner, info, factors)
    else:
        tmp_dir = None
        if folder is None:
            import tempfile

            tmp_dir = tempfile.TemporaryDirectory(prefix="linbtf-ooc-")
            scratch_path = Path(tmp_dir.name) / "Z.f32"
        else:
            scratch_path = folder / "Z.f32"
        try:
            U, S, Vt, norm2 = _randomized(runner.source, k, runner, info, factors, l=l,
                                          power_iters=power_iters, seed=int(rng),
                                          scratch=_Scratch(scratch_path, m, l))
        finally:
            if tmp_dir is not None:
                tmp_dir.cleanup()
    info.rank = k
    info.norm2 = norm2
    info.seconds = time.perf_counter() - t0
    U = np.ascontiguousarray(U, dtype=np.float32)
    S = np.asarray(S, dtype=np.float32)
    out = (U, S, None if Vt is None else np.ascontiguousarray(Vt, dtype=np.float32))
    return (*out, info) if return_info else out


def gram_matrix(source, *, channel=None, memory=None, checkpoint=None, checkpoint_seconds: float = 30.0,
                progress: bool = True, stop_after_blocks: int | None = None) -> tuple[np.ndarray, float]:
    """``B B^T`` (n x n, float64) and ``||B||^2`` of a matrix on disk, in one pass and bounded memory.

    What the exact common-basis training sums over materials (DESIGN.md 2.2);
    parameters as :func:`svd`.
    """
    src = source if isinstance(source, ColumnSource) else as_source(source, channel)
    budget = memory_budget(memory)
    _, width, planned, _ = plan(src.n, src.m, 1, memory=budget, method="gram", factors="US", align=src.align)
    info = OutOfCoreInfo(method="gram", block_columns=width, memory_budget=budget, planned_bytes=planned)
    key = {"data": src.identity or src.name, "n": src.n, "m": src.m, "method": "gram-matrix", "width": width}
    ckpt = _Checkpoint(Path(checkpoint) if checkpoint is not None else None, key, checkpoint_seconds)
    return _gram_pass(_Runner(_checked(src), width, info, ckpt, progress, stop_after_blocks))


def _checked(src: ColumnSource) -> ColumnSource:
    """The source with every block checked for NaN and Inf as it is read (no extra pass)."""
    def read(a, b):
        block = src.read(a, b)
        if not np.isfinite(block.sum(dtype=np.float64)):
            raise ShapeError(f"{src.name}: columns {a}:{b} hold NaN or Inf")
        return block

    return ColumnSource(read, src.n, src.m, src.name, src.align, src.identity)

