"""The model of the one-pass method: an incremental SVD updated a group of columns at a time.

:func:`linbtf.linalg.algorithms.one_pass_svd` feeds it the data's column
blocks; each update is the rank-l SVD of ``[U diag(S), A_j]`` (Brand 2006),
computed from that matrix' small Gram matrix, with the Householder QR of the
residual where the model is rank deficient.

References
----------
.. [1] Brand, "Fast low-rank modifications of the thin singular value
   decomposition", Linear Algebra Appl. 415(1), 2006.
"""

from __future__ import annotations

import collections
import threading
import time

import numpy as np

from ..errors import ArgumentError, NonFiniteError
from .kernels import UPDATE_COLUMNS, fast_norm2, one_thread, run_parts, small_svd, top_eigh
from .kernels import cores as process_cores

__all__ = ["IncrementalSvd", "GRAM_UPDATE_RTOL", "ThreadChoice", "UPDATE_PARTS", "row_parts"]

#: The one-pass update through the Gram matrix of ``[U diag(S), A_j]`` hands a group to Householder
#: where its worst-case bound on the loss of orthonormality of the new U,
#: eps ||A_j|| (||A_j|| + sigma_1) / sigma_l^2, reaches this: the model then has a lower numerical rank
#: than l. Rounding errors are not worst-case: on the benchmark matrix the bound is 3e-3 to 1e-2 and the
#: measured loss 3e-7 to 3e-6; and each update measures U^T U rather than assuming it, so a loss does not
#: accumulate over the groups.
GRAM_UPDATE_RTOL = 1.0


#: The update's products with the data's r rows run as this many row parts (fewer for small r, at least
#: MIN_PART_ROWS rows each), every part on one BLAS thread: on the cores at once where that is faster
#: (:class:`ThreadChoice`), one after another where not. The parts and the order in which their partial
#: sums are added depend on r alone, so with one BLAS build the model is the same to the bit whichever way
#: they ran, on any number of cores (OpenBLAS' own threads change a GEMM's rounding with their number).
UPDATE_PARTS = 8
MIN_PART_ROWS = 256


def row_parts(r: int) -> list[slice]:
    """The fixed row parts of the update's products for data of r rows (see :data:`UPDATE_PARTS`)."""
    parts = max(1, min(UPDATE_PARTS, r // MIN_PART_ROWS))
    edges = np.linspace(0, r, parts + 1).astype(int)
    return [slice(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]


def _ordered_sum(parts: list) -> np.ndarray:
    """The float64 sum of the parts' products, added in the parts' order (the same bits every run)."""
    out = np.array(parts[0], dtype=np.float64)
    for p in parts[1:]:
        out += p
    return out


class ThreadChoice:
    """The parts of a repeated step on all cores at once or one after another, chosen by timing the steps.

    Which is faster depends on what else the machine runs, not on the sizes:
    the one-pass update of the benchmark matrix (6,561 rows, l = 36 to 192)
    ran faster on both cores of the 2-core machine when it was quiet, and no
    faster beside a busy process (``benchmarks/micro.py update [--busy 1]``;
    BENCHMARKS.md). Neither a size rule nor the load average (a container
    sees its host's) tells which; the steps' own times do. The first
    comparable step is not counted (it pays for the first touch of arrays of
    its sizes); the next two run in turn, the third at once (a trial); a trial
    faster than both of the incumbent's latest two steps makes its mode the
    incumbent. The other mode is tried again after ``gap`` steps, ``gap``
    doubling from :attr:`MIN_GAP` up to :attr:`MAX_GAP` each time a trial
    loses (a machine that stays busy pays one slow step in :attr:`MAX_GAP` at
    the end) and starting again from :attr:`MIN_GAP` when one wins. Every part
    runs on one BLAS thread either way (:meth:`map`), so the choice changes the
    time and never the result.

    Parameters
    ----------
    cores : int, optional
        Cores to choose between (default: this process' affinity); with one,
        the parts always run one after another.

    Notes
    -----
    The models of one process share a choice per shape of the update
    (:meth:`shared`): what they learn is the machine's state, so the channels
    of a fit, and a fit after ``auto``'s timed sample, start from what the
    steps before them measured.
    """

    MIN_GAP = 16
    MAX_GAP = 256
    _shared: dict[tuple, ThreadChoice] = {}

    def __init__(self, *, cores: int | None = None):
        self.choice = (process_cores() if cores is None else cores) > 1
        self.best = True  # the faster mode so far (True: one part after another)
        self.one = True  # the mode of the next step
        # the latest comparable steps' times in each mode; the first step is not kept (it pays for the
        # first touch of the arrays of these sizes)
        self.seconds: dict[bool, collections.deque] = {m: collections.deque(maxlen=2) for m in (True, False)}
        self.warm = False
        self.gap = self.MIN_GAP // 2  # the first trial's loss sets MIN_GAP
        self.countdown = 2  # steps of the best mode until the next trial
        self._lock = threading.Lock()  # shared by the process' models, which may step in threads of their own

    @classmethod
    def shared(cls, *shape: int) -> ThreadChoice:
        """This process' choice for steps of this shape (made on first use)."""
        return cls._shared.setdefault(shape, cls())

    @classmethod
    def fixed(cls, one: bool) -> ThreadChoice:
        """Parts always one after another (``one=True``) or always at once (benchmarks compare the modes)."""
        out = cls(cores=1)
        out.one = out.best = one
        return out

    def map(self, fn, items: list) -> list:
        """``[fn(x) for x in items]``, each call on one BLAS thread: at once on the cores in mode all, one after
        another in mode one (:func:`~linbtf.linalg.kernels.run_parts`)."""
        return run_parts(fn, items, at_once=not self.one)

    def record(self, seconds: float) -> None:
        """The time of a comparable step (the same sizes as the others) that ran in mode :attr:`one`."""
        if not self.choice:
            return
        with self._lock:
            if not self.warm:
                self.warm = True
                return
            ran = self.one
            if ran != self.best:  # a trial, against the best mode's latest steps (the incumbent keeps a tie of noise)
                if seconds < min(self.seconds[self.best], default=float("inf")):
                    self.best, self.gap = ran, self.MIN_GAP
                else:
                    self.gap = min(2 * self.gap, self.MAX_GAP)
                self.countdown = self.gap
            else:
                self.countdown -= 1
            self.seconds[ran].append(seconds)
            self.one = self.best if self.countdown > 0 else not self.best


class IncrementalSvd:
    """The one-pass method's state: a rank-l SVD ``U diag(S)`` of the columns seen so far.

    Fed by :func:`~linbtf.linalg.algorithms.one_pass_svd` and
    :func:`~linbtf.linalg.algorithms.one_pass_svds`.

    :meth:`step` takes a column block of A, updates the model a group of
    :data:`~linbtf.linalg.kernels.UPDATE_COLUMNS` columns at a time and
    returns the block's coefficients (rows of the long array X^T) in the
    basis after the block, and records the block's rotation
    ``T = U_after^T U_before`` (l x l, zero-padded while the model has fewer
    than l columns), which carries earlier coefficients forward.

    U is kept in the data's dtype (float32 data: float32 GEMMs for the r-sized
    products, as the randomized method's passes), S and every small matrix in
    float64.
    """

    def __init__(self, r: int, l: int):
        self.l = l
        self.U = np.zeros((r, 0))
        self.S = np.zeros(0)
        self.parts: list = []  # (a, b, T) per block, in order
        self.norm2 = 0.0
        self.dropped = 0.0  # energy truncated by the updates (for the record)
        self.householder_groups = 0  # groups the Gram update handed to Householder (for the record)
        self.threads = ThreadChoice.shared(r, l)
        self._parts = row_parts(r)

    def _update(self, Aj: np.ndarray):
        """One group: the rank-l SVD of ``M = [U diag(S), A_j]`` from its small Gram matrix (Brand 2006).

        With ``C = U^T A_j``, ``R = A_j - U C``, ``H = U^T U`` and ``G = R^T R``
        (with the new U the only products with r rows, GEMMs of the data's dtype),
        ``M^T M = [[S H S, S C], [C^T S, C^T C + C^T (I - H) C + G]]`` exactly
        (H is not assumed to be I, so U's rounding does not accumulate over the
        groups); its top-l eigenpairs ``(sigma^2, V)`` give
        ``U_new = M V / sigma``. Forming G from the residual R, not from A_j,
        keeps the float32 rounding at eps ||R||^2 instead of eps ||A_j||^2.
        U_new loses orthonormality by at most about
        ``eps ||A_j|| (||A_j|| + sigma_1) / sigma_l^2``; where that bound reaches
        :data:`GRAM_UPDATE_RTOL` (a model of lower numerical rank than l) the
        group goes to :meth:`_update_householder`.
        """
        U, S, l = self.U, self.S, self.l
        l0, w = U.shape[1], Aj.shape[1]
        run, parts = self.threads.map, self._parts

        def sums(s):  # the row part's share of C and H
            Us = U[s]
            return Us.T @ Aj[s], Us.T @ Us

        CH = run(sums, parts)
        C = _ordered_sum([c for c, _ in CH]).astype(Aj.dtype)  # the C of R below, and of N
        H = _ordered_sum([h for _, h in CH])

        def residual_gram(s):  # R = A_j - U C and its share of G = R^T R, a row part at a time
            Rs = Aj[s] - U[s] @ C
            return Rs.T @ Rs

        G = _ordered_sum(run(residual_gram, parts))
        C = np.asarray(C, np.float64)
        N = np.empty((l0 + w, l0 + w))
        N[:l0, :l0] = S[:, None] * H * S
        N[:l0, l0:] = S[:, None] * C
        N[l0:, :l0] = N[:l0, l0:].T
        N[l0:, l0:] = C.T @ C + C.T @ ((np.eye(l0) - H) @ C) + G
        ln = min(l, l0 + w)
        sig2, V = top_eigh(N, ln)
        # U_new^T U_new - I is about ||dN|| / sigma_l^2, dN the rounding of N: eps ||A_j|| (||A_j|| + sigma_1).
        a = np.sqrt(max(float(np.trace(N[l0:, l0:])), 0.0))
        if sig2[-1] * GRAM_UPDATE_RTOL <= np.finfo(Aj.dtype).eps * a * (a + (S[0] if l0 else 0.0)):
            return self._update_householder(Aj)
        sig = np.sqrt(sig2)
        F = V / sig  # M F = U_new
        Ft, Fb = F[:l0], F[l0:]
        Xt, Xb = (S[:, None] * Ft).astype(U.dtype), Fb.astype(Aj.dtype)
        Unew = np.empty((U.shape[0], ln), dtype=U.dtype)

        def new_rows(s):  # U_new = U diag(S) F_t + A_j F_b, a row part at a time
            np.matmul(U[s], Xt, out=Unew[s])
            Unew[s] += Aj[s] @ Xb

        run(new_rows, parts)
        self.U = Unew
        self.S = sig
        # What the truncation drops: ||M||^2 - sum(sigma^2), the trace of M^T M beyond the kept part.
        self.dropped += max(float(np.trace(N)) - float(np.sum(sig2)), 0.0)
        X = np.zeros((l, w))
        X[:ln] = F.T @ N[:, l0:]  # U_new^T A_j = F^T M^T A_j
        T = np.zeros((l, l))
        T[:ln, :l0] = (H @ (S[:, None] * Ft) + C @ Fb).T  # U_new^T U_old
        return X, T

    def _update_householder(self, Aj: np.ndarray):
        """One group in float64 through Householder QRs: ``[U diag(S), A_j] = [Q_U, Q_R] K``.

        ``U = Q_U R_U`` first: U is stored in the data's dtype, orthonormal only
        to its rounding, and a residual at that level (data of lower rank than
        l) would otherwise overlap U. Robust where the Gram update is not (a
        model of lower numerical rank than l); several times its cost.
        """
        self.householder_groups += 1
        S, l = self.S, self.l
        A64 = np.asarray(Aj, np.float64)
        l0, w = self.U.shape[1], Aj.shape[1]
        Qu, Ru = np.linalg.qr(np.asarray(self.U, np.float64))
        C = Qu.T @ A64
        Qr, Rr = np.linalg.qr(A64 - Qu @ C)
        K = np.zeros((l0 + Rr.shape[0], l0 + w))
        K[:l0, :l0] = Ru * S
        K[:l0, l0:] = C
        K[l0:, l0:] = Rr
        W, sig, _ = small_svd(K)
        ln = min(l, sig.size)
        Wl = W[:, :ln]
        self.U = (np.hstack([Qu, Qr]) @ Wl).astype(Aj.dtype)
        self.S = sig[:ln]
        self.dropped += float(np.sum(sig[ln:] ** 2))
        X = np.zeros((l, w))
        X[:ln] = Wl.T @ K[:, l0:]  # the group's coefficients U_new^T A_j
        T = np.zeros((l, l))
        T[:ln, :l0] = Wl[:l0].T @ Ru  # U_new^T U_old = Wl^T [Q_U, Q_R]^T Q_U R_U
        return X, T

    def step(self, a: int, b: int, block) -> np.ndarray:
        """Rows a:b of the long array (the block's coefficients), the model updated by the block."""
        if a % UPDATE_COLUMNS:
            raise ArgumentError(
                f"internal error: the one-pass method reads blocks on a grid of {UPDATE_COLUMNS} "
                f"columns, got one starting at {a}"
            )
        Aj = np.asarray(block)
        if Aj.dtype not in (np.float32, np.float64):
            Aj = Aj.astype(np.float64)
        if self.U.dtype != Aj.dtype:
            self.U = self.U.astype(Aj.dtype)
        n2 = fast_norm2(Aj)
        # NaN or Inf would reach the eigensolver (and fail there obscurely): refused at the block, for every
        # provider. The norm is needed anyway; the full scan runs only where it is not finite (float32
        # squares of finite values beyond 1.8e19 overflow too, and are let through as before).
        if not np.isfinite(n2) and not np.isfinite(Aj).all():
            raise NonFiniteError(f"columns {a}:{b} hold NaN or Inf")
        self.norm2 += n2
        groups, G = [], None
        for g0 in range(0, b - a, UPDATE_COLUMNS):
            G = Aj[:, g0 : g0 + UPDATE_COLUMNS]
            # Steps of the same sizes are compared: a full model and a full group.
            comparable = self.U.shape[1] == self.l and G.shape[1] == UPDATE_COLUMNS
            # On one BLAS thread throughout (the small matrices too): the update's parallelism is its row parts.
            with one_thread():
                t0 = time.perf_counter()
                groups.append((g0, *self._update(G)))
                if comparable:
                    self.threads.record(time.perf_counter() - t0)
        del Aj, G
        with one_thread(self.l):
            # Carry each group's coefficients to the basis after the block: P = T_last ... T_(g+1).
            rows = np.empty((b - a, self.l))
            P = np.eye(self.l)
            for g0, X, T in reversed(groups):
                rows[g0 : g0 + X.shape[1]] = (P @ X).T
                P = P @ T
        self.parts.append((a, b, P))  # P = the block's rotation, T_last ... T_first
        return rows

    def copy(self) -> IncrementalSvd:
        """A copy of the model (U, S) and its thread choice, without the blocks' record: to time a step and keep this state."""
        out = IncrementalSvd(self.U.shape[0], self.l)
        out.U, out.S = self.U.copy(), self.S.copy()
        out.threads = self.threads  # the copy's steps teach the same choice
        return out

    def to_final(self) -> list:
        """(a, b, C) per block: its rows times C are the coefficients in the final basis."""
        out: list = [None] * len(self.parts)
        P = np.eye(self.l)
        for j in range(len(self.parts) - 1, -1, -1):
            a, b, T = self.parts[j]
            out[j] = (a, b, P.T)
            P = P @ T
        return out
