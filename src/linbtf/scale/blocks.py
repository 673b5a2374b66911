"""The column-block provider of the pass interface: a matrix on disk, within a memory budget.

:class:`BlockPasses` implements :class:`linbtf.linalg.passes.Passes` over a
:class:`~linbtf.scale.source.ColumnSource` (a store's channel, a lazy
``.btf``, a memory map, an array), reading one column block B_j = B[:, a:b]
at a time:

- every pass reads its next block in a background thread while the current
  one is multiplied, and shows a progress bar with the read throughput;
- given a checkpoint folder, it saves each pass' accumulators there
  (atomically, every ``checkpoint_seconds``): a run stopped halfway resumes
  from the last saved block, skips finished passes, and gives the same
  numbers as an uninterrupted one, since every block's contribution is
  computed and added in the same order;
- long-side arrays (M x l) of a wide matrix live in a float32 scratch file,
  written once per ``rmatmul`` and read back a row block at a time; the
  l x l factors the algorithms apply to them are composed lazily
  (:meth:`apply` reads nothing). For a tall matrix (presented as its
  transpose) the long side is the matrix' rows, held in memory.

References
----------
Halko, Martinsson, Tropp, SIAM Review 53(2), 2011, section 6 (pass-efficient
variants); Demmel et al., SIAM J. Sci. Comput. 34(1), 2012 (TSQR, used by
:meth:`BlockPasses.qr`).
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import json
import logging
import time
from pathlib import Path

import numpy as np
import scipy.linalg

from .._atomic import atomic_write
from ..errors import ArgumentError, LinbtfError, NonFiniteError
from ..linalg.kernels import add_gram, fast_norm2, gram64, one_thread, sketch_rows
from ..linalg.passes import apply_inplace, apply_parts
from .source import ColumnSource

#: Blocks whose products ``B_j X`` are summed in a float32 partial sum (one GEMM with beta = 1 each, in
#: place) before it is added to the pass' float64 sum. The in-memory product sums all m columns in float32
#: inside one GEMM, so a float32 partial over 16 blocks rounds no worse; the grid is the blocks' own
#: indices, so a resumed run adds the same partials (the checkpoint keeps the partial beside the sum).
PARTIAL_BLOCKS = 16

log = logging.getLogger("linbtf.scale")

__all__ = ["BlockPasses", "CheckpointMismatch", "Interrupted", "resolve_backend"]


class CheckpointMismatch(LinbtfError):
    """A checkpoint folder that belongs to another job (other data, rank or settings)."""


class Interrupted(LinbtfError):
    """Raised by the ``stop_after_blocks`` test hook: the run stopped as if killed."""


# -- checkpoints -----------------------------------------------------------------------------------


class _Checkpoint:
    """Accumulators of finished and unfinished passes in a folder, written atomically.

    ``<stage>.npz`` holds a stage's arrays *and* the next block to do, in one
    file renamed into place, so that a kill at any instant leaves a
    consistent pair (a separate index file could disagree with the arrays it
    describes and make a resumed run add a block twice). ``state.json``
    records the job's key (data, method, rank, sketch, block width), written
    before any stage, and lists the stages saved so far (for people and
    tests; readers trust the ``.npz`` files). Scratch matrices live in
    ``*.f32`` files as raw float32.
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
                diff = sorted(
                    k for k in set(key) | set(saved.get("key", {})) if key.get(k) != saved.get("key", {}).get(k)
                )
                raise CheckpointMismatch(
                    f"{folder}: the checkpoint belongs to another job (differs in "
                    f"{', '.join(diff)}); remove it or use another folder"
                )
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
    """An (M x l) float32 matrix in a file, read and written one row block at a time."""

    def __init__(self, path: Path, rows: int, cols: int):
        self.path, self.rows, self.cols = path, rows, cols
        if not path.exists() or path.stat().st_size != 4 * rows * cols:
            with open(path, "wb") as fh:
                fh.truncate(4 * rows * cols)

    def write(self, a: int, block: np.ndarray) -> None:
        with open(self.path, "r+b") as fh:
            fh.seek(4 * a * self.cols)
            fh.write(np.ascontiguousarray(block, dtype=np.float32).tobytes())

    def read(self, a: int, b: int) -> np.ndarray:
        with open(self.path, "rb") as fh:
            fh.seek(4 * a * self.cols)
            out = np.fromfile(fh, dtype=np.float32, count=(b - a) * self.cols)
        return out.reshape(b - a, self.cols)


class _Long:
    """A long array on disk: ``rows(scratch) @ C`` (C composed lazily; None is the identity).

    ``parts`` (from :meth:`BlockPasses.apply_rows`): ``(a, b, C_ab)`` applied to
    rows a:b before C. ``generation`` guards against reading a scratch file
    that a later pass has overwritten (the algorithms never do; a bug would
    be caught here).
    """

    def __init__(self, scratch: _Scratch, generation: int, C: np.ndarray | None = None, parts=None):
        self.scratch, self.generation, self.C, self.parts = scratch, generation, C, parts

    @property
    def shape(self) -> tuple[int, int]:
        cols = self.scratch.cols if not self.parts else np.shape(self.parts[0][2])[1]
        return self.scratch.rows, cols if self.C is None else self.C.shape[1]


class BlockPasses:
    """Passes over a column source in blocks of ``width`` columns (see the module notes).

    Parameters
    ----------
    source : ColumnSource
        The matrix B (n, m); presented as A = B^T when n > m.
    width : int
        Columns per block (from :func:`linbtf.scale.outofcore.plan_blocks`).
    info : OutOfCoreInfo
        Accounting: passes, bytes read, read and GEMM time, blocks done.
    checkpoint : path, optional
        Folder for resumable state (and the scratch files); default a
        temporary folder removed by :meth:`close`.
    key : dict
        The job's identity, stored with a checkpoint and compared on resume.
    checkpoint_seconds : float
        Least time between two checkpoint writes.
    progress : bool
        Progress bars.
    stop_after_blocks : int, optional
        Test hook: raise :class:`Interrupted` after this many blocks, as a
        killed run would stop (its checkpoint saved).
    backend : Backend, optional
        Array backend of the block products ``B_j X`` and ``B_j^T Y``
        (:mod:`linbtf.linalg.backends`; default numpy), resolved by the entry
        (:func:`resolve_backend`: ``"auto"`` measured there, once): each block
        read is handed to it (a view on the CPU, one copy per block to a device).
    transpose : bool
        Present a tall source as its transpose (default); the one-pass method
        streams the source's column blocks whatever the shape.
    """

    def __init__(
        self,
        source: ColumnSource,
        width: int,
        info,
        *,
        checkpoint=None,
        key: dict | None = None,
        checkpoint_seconds: float = 30.0,
        progress: bool = True,
        stop_after_blocks: int | None = None,
        backend=None,
        transpose: bool = True,
    ):
        import tempfile

        from ..linalg.backends import get_backend

        self.backend = get_backend("numpy") if backend is None else backend

        self.source, self.info, self.progress = source, info, progress
        self.blocks = source.blocks(width)
        self.transposed = transpose and source.n > source.m
        self.shape = (source.m, source.n) if self.transposed else (source.n, source.m)
        self.dtype = np.dtype(np.float32)
        self.stop_after = stop_after_blocks
        self.done_this_run = 0
        self._tmp = None
        if checkpoint is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="linbtf-ooc-")
            self.folder = Path(self._tmp.name)
            self.ckpt = _Checkpoint(None, key or {}, checkpoint_seconds)
        else:
            self.folder = Path(checkpoint)
            self.ckpt = _Checkpoint(self.folder, key or {}, checkpoint_seconds)
        self._stage_no = 0
        self._generation = 0
        self._written: dict[str, int] = {}
        self._block_no = {blk: j for j, blk in enumerate(self.blocks)}

    def close(self) -> None:
        """Remove the temporary scratch folder (a checkpoint folder is kept)."""
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    @property
    def channels(self) -> tuple:
        """The channels of a multi-channel source (:meth:`stream_channels`); empty for a matrix."""
        return self.source.channels

    # -- the pass machinery ----------------------------------------------------------------------
    def _stage(self, kind: str) -> str:
        self._stage_no += 1
        return f"{self._stage_no:02d}-{kind}"

    def _run(self, kind: str, acc: dict, step, *, reads_data: bool = True, flops_per_col: float = 0.0):
        """Apply ``step(a, b, block, acc)`` to every block from the checkpoint on; the accumulators.

        ``acc`` maps names to arrays updated in place by ``step``; they (and the
        next block index) are what a checkpoint stores. A finished stage is
        returned from the checkpoint without reading anything.
        """
        from tqdm.auto import tqdm

        stage = self._stage(kind)
        start, saved = self.ckpt.load(stage)
        if saved is not None:
            for k in acc:
                if k in saved:  # a checkpoint written before the float32 partial sums has none: zero
                    acc[k][...] = saved[k]
            self.info.blocks_resumed += start
        if start >= len(self.blocks):  # finished before: not read (and not counted) again
            return acc
        todo = self.blocks[start:]
        per_col = self.source.bytes_per_column  # what a column costs the read (every channel converted)
        total = sum(b - a for a, b in todo) * per_col
        t0 = time.perf_counter()
        last_save = t0
        reader = self.source.read if reads_data else (lambda a, b: None)
        with (
            concurrent.futures.ThreadPoolExecutor(max_workers=1) as pool,
            tqdm(
                total=total,
                unit="B",
                unit_scale=True,
                unit_divisor=1024,
                desc=kind,
                disable=not self.progress or not reads_data,
                leave=False,
            ) as bar,
        ):
            nxt = pool.submit(reader, *todo[0])
            for i, (a, b) in enumerate(todo):
                tw = time.perf_counter()
                block = nxt.result()
                self.info.read_seconds += time.perf_counter() - tw
                if i + 1 < len(todo):
                    nxt = pool.submit(reader, *todo[i + 1])
                tg = time.perf_counter()
                with one_thread() if not reads_data else contextlib.nullcontext():
                    step(a, b, block, acc)  # passes over long arrays only: all of it small products
                self.info.step_seconds += time.perf_counter() - tg
                self.info.gemm_flops += flops_per_col * (b - a)
                del block
                if reads_data:
                    self.info.bytes_read += (b - a) * per_col
                    bar.update((b - a) * per_col)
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
            seconds = time.perf_counter() - t0
            self.info.pass_seconds.append(seconds)
            # One line per pass as it ends (a long run that is killed still tells its rates).
            log.info(
                "%s pass %d (%s): %.1f s, %.0f MB/s of data, GEMM %.0f GFLOP/s so far",
                self.source.name,
                self.info.passes,
                kind,
                seconds,
                total / max(seconds, 1e-9) / 1e6,
                self.info.gemm_flops / max(self.info.gemm_seconds, 1e-9) / 1e9,
            )
        return acc

    def _new_scratch(self, name: str, cols: int) -> _Long:
        self._generation += 1
        self._written[name] = self._generation
        return _Long(_Scratch(self.folder / f"{name}.f32", self.shape[1], cols), self._generation)

    def _read_long(self, Z: _Long, a: int, b: int) -> np.ndarray:
        if self._written.get(Z.scratch.path.stem) != Z.generation:
            raise AssertionError("internal error: a long array was read after a later pass overwrote it")
        blk = Z.scratch.read(a, b)
        if Z.parts:
            with one_thread():
                blk = apply_parts(blk, a, b, Z.parts)
        if Z.C is None:
            return blk
        with one_thread():
            return blk @ Z.C

    def _finite(self, part, a: int, b: int):
        """``part``, a block's product, checked: NaN or Inf in a block propagates into its products,
        so this check of the small result replaces a separate scan of the block in the reader."""
        if not np.isfinite(np.sum(part, dtype=np.float64)):
            raise NonFiniteError(f"{self.source.name}: columns {a}:{b} hold NaN or Inf")
        return part

    def _timed(self, product):
        """Run ``product()``, a product with the data, and add its time to ``info.gemm_seconds``.

        Only the products with B count, as in the in-memory provider
        (:class:`~linbtf.linalg.passes.ArrayPasses`), so that ``gemm_gflops``
        means one thing for every provider; the rest of a block step (sketch
        generation, finiteness checks, scratch writes, the small Grams) is in
        ``info.step_seconds`` beside it.
        """
        t0 = time.perf_counter()
        out = product()
        self.info.gemm_seconds += time.perf_counter() - t0
        return out

    def _add_right(self, acc: dict, a: int, b: int, block, X) -> None:
        """``acc["Y"] += B_j @ X`` through the float32 partial sum ``acc["P"]`` (F-ordered, as ``acc["Y"]``'s
        shape): on numpy one SGEMM with beta = 1 into it, in place (no product array, no float64 add per
        block); folded into the float64 ``acc["Y"]`` every :data:`PARTIAL_BLOCKS` blocks and after the last."""
        P = acc["P"]
        X = np.ascontiguousarray(X, dtype=np.float32)
        if getattr(self.backend, "name", None) == "numpy" and block.dtype == np.float32 and block.flags.c_contiguous:
            sgemm = scipy.linalg.blas.sgemm
            # P (n x l, F-ordered) += B_j X: B_j^T and X^T are the F-ordered views BLAS takes without a copy.
            self._timed(lambda: sgemm(1.0, block.T, X.T, beta=1.0, c=P, trans_a=1, trans_b=1, overwrite_c=1))
        else:
            op = self.backend.operand(block)  # a view on the CPU, the block's one copy to a device
            P += self._timed(lambda: op.right(X))
        self._finite(P, a, b)  # the earlier blocks were finite: a NaN or Inf here is this block's
        j = self._block_no[(a, b)]
        if (j + 1) % PARTIAL_BLOCKS == 0 or j + 1 == len(self.blocks):
            acc["Y"] += P
            P[...] = 0.0

    def _partial(self, rows: int, cols: int) -> dict:
        """The accumulators of a pass of ``B_j X`` products: the float64 sum Y and the float32 partial P."""
        return {"Y": np.zeros((rows, cols)), "P": np.zeros((rows, cols), dtype=np.float32, order="F")}

    def _left(self, block, Y, *, direct: bool = False):
        """``B_j^T @ Y`` on the backend; ``direct``: on numpy as the transposed call ``B_j.T @ Y``
        (the orientation the engine measured fastest for that block product; see rmatmul)."""
        if direct and getattr(self.backend, "name", None) == "numpy" and not self.backend.calibrated:
            return self._timed(lambda: block.T @ Y)
        op = self.backend.operand(block)
        return self._timed(lambda: op.left(Y))

    def orthonormalize_short(self, Y, *, values: bool = False):
        """Q, R (and with ``values`` Y's singular values) of a short-side (r x l) array from its float64 Gram,
        products on the backend (:func:`linbtf.linalg.backends.orth.gram_qr`; Householder where Y is rank
        deficient)."""
        from ..linalg.backends.orth import gram_qr

        return gram_qr(self.backend, Y, values=values)

    # -- passes ----------------------------------------------------------------------------------
    def sketch(self, l: int, seed: int):
        n = self.source.n
        if self.transposed:
            omega = sketch_rows(seed, 0, n, l)  # (n, l): B's rows are A's columns

            def step(a, b, block, acc):
                acc["Y"][a:b] = self._finite(self._left(block, omega), a, b)  # rows a:b of A Omega = B_j^T Omega
                acc["norm2"] += fast_norm2(block)

            acc = self._run(
                "sketch",
                {"Y": np.zeros((self.shape[0], l), np.float32), "norm2": np.zeros(())},
                step,
                flops_per_col=2.0 * n * l,
            )
        else:

            def step(a, b, block, acc):
                self._add_right(acc, a, b, block, sketch_rows(seed, a, b, l))
                acc["norm2"] += fast_norm2(block)

            acc = self._run("sketch", {**self._partial(n, l), "norm2": np.zeros(())}, step, flops_per_col=2.0 * n * l)
        return acc["Y"].astype(np.float32), float(acc["norm2"])

    def rmatmul(self, Q: np.ndarray):
        n = self.source.n
        Q = np.asarray(Q, dtype=np.float32)
        l = Q.shape[1]
        if self.transposed:

            def step(a, b, block, acc):
                self._add_right(acc, a, b, block, Q[a:b])  # A^T Q = B Q = sum_j B_j Q_j

            Z = self._run("rmatmul", self._partial(n, l), step, flops_per_col=2.0 * n * l)["Y"]
            Z = Z.astype(np.float32)
            return Z, gram64(Z)
        Z = self._new_scratch("Z", l)

        def step(a, b, block, acc):
            # B_j^T Q as the transposed call: on a block (K = n long, N = w) OpenBLAS runs the swapped
            # (Q^T B_j)^T at a third of the rate (benchmarks/scale.py, BENCHMARKS.md "page-cached").
            Zj = self._finite(self._left(block, Q, direct=True), a, b)  # (b - a, l), C-ordered
            Z.scratch.write(a, Zj)
            Zj = Zj.astype(np.float64)
            with one_thread():
                acc["G"] += Zj.T @ Zj

        G = self._run("rmatmul", {"G": np.zeros((l, l))}, step, flops_per_col=2.0 * n * l)["G"]
        return Z, G

    def matmul(self, Z):
        n = self.source.n
        if self.transposed:
            Z = np.asarray(Z, dtype=np.float32)

            def step(a, b, block, acc):
                acc["Y"][a:b] = self._finite(self._left(block, Z), a, b)  # A Z = B^T Z, rows a:b

            return self._run(
                "matmul",
                {"Y": np.zeros((self.shape[0], Z.shape[1]), np.float32)},
                step,
                flops_per_col=2.0 * n * Z.shape[1],
            )["Y"]
        l = Z.shape[1]

        def step(a, b, block, acc):
            self._add_right(acc, a, b, block, self._read_long(Z, a, b))  # B_j P_j

        return self._run("matmul", self._partial(n, l), step, flops_per_col=2.0 * n * l)["Y"].astype(np.float32)

    def gram_matrix(self):
        if self.transposed:
            raise ArgumentError(
                f"method='gram' out of core needs a short, wide matrix (n <= m): the {self.source.n} "
                f"x {self.source.m} source is read in column blocks, which give B B^T, not the "
                "small B^T B; use method='randomized' (or 'auto')"
            )
        n = self.source.n

        def step(a, b, block, acc):
            acc["norm2"] += self._finite(np.einsum("ij,ij->", block, block, dtype=np.float64), a, b)
            self._timed(lambda: add_gram(acc["G"], block))

        acc = self._run("gram", {"G": np.zeros((n, n)), "norm2": np.zeros(())}, step, flops_per_col=2.0 * n * n)
        return acc["G"], float(acc["norm2"])

    def norm2(self) -> float:
        def step(a, b, block, acc):
            acc["norm2"] += self._finite(np.einsum("ij,ij->", block, block, dtype=np.float64), a, b)

        return float(self._run("norm2", {"norm2": np.zeros(())}, step)["norm2"])

    def stream(self, step, l: int):
        """One pass, the blocks in order: rows a:b of a scratch long array are ``step(a, b, B_j)``.

        The step's state is the algorithm's, not the checkpoint's: a one-pass
        run does not resume (it reads the data once either way); refused with
        a checkpoint folder.
        """
        if self.source.channels:
            raise ArgumentError("internal error: a multi-channel source streams through stream_channels")
        return self._stream([step], l, lambda block: [block])[0]

    def stream_channels(self, steps, l: int) -> list:
        """One pass over a multi-channel source (blocks (C, n, w)): per channel c a long array whose rows
        a:b are ``steps[c](a, b, B_j[c])``, every block read (and converted) once for all channels."""
        if len(steps) != len(self.source.channels):
            raise ArgumentError(
                f"internal error: {len(steps)} steps for a source of {len(self.source.channels)} channels"
            )
        return self._stream(steps, l, lambda block: block)

    def _stream(self, steps, l: int, channels_of) -> list:
        if self.transposed:
            raise ArgumentError(
                "internal error: the one-pass method streams the source's own column blocks "
                "(a BlockPasses with transpose=False)"
            )
        if self.ckpt.folder is not None:
            raise ArgumentError(
                "method='one-pass' does not checkpoint (its state is the model so far; a rerun "
                "reads the data once again): drop --checkpoint or use method='randomized'"
            )
        Zs = [self._new_scratch(f"Z{c}", l) for c in range(len(steps))]
        n = self.source.n

        def run(a, b, block, acc):
            for step, Z, Bc in zip(steps, Zs, channels_of(block)):
                rows = self._timed(lambda step=step, Bc=Bc: step(a, b, Bc))
                Z.scratch.write(a, self._finite(rows, a, b))

        self._run("one-pass", {}, run, flops_per_col=2.0 * n * l * len(steps))
        return Zs

    def apply_rows(self, Z, parts):
        if isinstance(Z, np.ndarray):
            for a, b, C in parts:
                Z[a:b] = Z[a:b] @ np.asarray(C, dtype=Z.dtype)
            return Z
        if Z.parts or Z.C is not None:
            raise AssertionError("internal error: apply_rows on a long array already transformed")
        return _Long(Z.scratch, Z.generation, parts=[(a, b, np.asarray(C, np.float32)) for a, b, C in parts])

    # -- long arrays -----------------------------------------------------------------------------
    def gram(self, Z):
        if isinstance(Z, np.ndarray):
            return gram64(Z)
        k = Z.shape[1]

        def step(a, b, _, acc):
            P = self._read_long(Z, a, b).astype(np.float64)
            acc["G"] += P.T @ P

        return self._run("gram-long", {"G": np.zeros((k, k))}, step, reads_data=False)["G"]

    def apply(self, Z, C):
        if isinstance(Z, np.ndarray):
            return apply_inplace(Z, C)
        C = np.asarray(C, dtype=np.float32)
        return _Long(Z.scratch, Z.generation, C if Z.C is None else Z.C @ C, Z.parts)

    def qr(self, Z):
        """Householder TSQR over the row blocks: ``Z_j = Q_j R_j``, ``[R_j] = Q2 R``, ``P_j = Q_j Q2_j``."""
        if isinstance(Z, np.ndarray):
            P, R = scipy.linalg.qr(Z, mode="economic", overwrite_a=True, check_finite=False)
            return P, R.astype(np.float64)
        l = Z.shape[1]
        heights = np.array([min(b - a, l) for a, b in self.blocks])
        offsets = np.concatenate([[0], np.cumsum(heights)])

        def r_step(a, b, _, acc):
            j = self._block_no[(a, b)]
            R = scipy.linalg.qr(self._read_long(Z, a, b), mode="r", check_finite=False)[0][: heights[j]]
            acc["R"][offsets[j] : offsets[j + 1]] = R

        Rs = self._run("tsqr-r", {"R": np.zeros((int(offsets[-1]), l))}, r_step, reads_data=False)["R"]
        Q2, R = scipy.linalg.qr(Rs, mode="economic", check_finite=False)
        out = self._new_scratch(f"qr{self._stage_no}", Q2.shape[1])

        def q_step(a, b, _, acc):
            j = self._block_no[(a, b)]
            Qj = scipy.linalg.qr(self._read_long(Z, a, b), mode="economic", check_finite=False)[0]
            out.scratch.write(a, Qj @ Q2[offsets[j] : offsets[j + 1]])

        self._run("tsqr-q", {"done": np.zeros(())}, q_step, reads_data=False)
        return out, R.astype(np.float64)

    def to_array(self, Z) -> np.ndarray:
        if isinstance(Z, np.ndarray):
            return np.ascontiguousarray(Z, dtype=np.float32)
        V = np.empty(Z.shape, dtype=np.float32)

        def step(a, b, _, acc):
            acc["V"][a:b] = self._read_long(Z, a, b)

        return self._run("to-array", {"V": V}, step, reads_data=False)["V"]


def resolve_backend(backend: str, source: ColumnSource, width: int, l: int, info) -> tuple:
    """The :class:`~linbtf.linalg.backends.Backend` of the block products, resolved once, at the entry.

    Parameters
    ----------
    backend : {"numpy", "torch", "torch-cuda", "auto"}
        A name, or ``"auto"``: :func:`linbtf.linalg.backends.choose` measures
        the available backends on the source's first block of ``width``
        columns (read here once, counted in ``info.bytes_read``) for passes of
        width ``l``.
    source : ColumnSource
    width, l : int
    info : OutOfCoreInfo

    Returns
    -------
    backend : Backend
    reason : str
        Why (for ``"auto"``), else empty.
    """
    from ..linalg.backends import available, choose, get_backend

    if backend != "auto":
        return get_backend(backend), ""
    w = min(int(width), source.m)
    block = source.read(0, w)
    info.bytes_read += w * source.bytes_per_column
    choice = choose(block, l, candidates=available())
    return choice.backend, choice.reason
