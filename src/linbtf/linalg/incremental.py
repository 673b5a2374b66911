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
import contextlib
import os
import threading
import time

import numpy as np

from ..errors import ArgumentError, NonFiniteError
from .kernels import UPDATE_COLUMNS, fast_norm2, one_thread, small_svd, top_eigh

__all__ = ["IncrementalSvd", "GRAM_UPDATE_RTOL", "ThreadChoice"]

#: The one-pass update through the Gram matrix of ``[U diag(S), A_j]`` hands a group to Householder
#: where its worst-case bound on the loss of orthonormality of the new U,
#: eps ||A_j|| (||A_j|| + sigma_1) / sigma_l^2, reaches this: the model then has a lower numerical rank
#: than l. Rounding errors are not worst-case: on the benchmark matrix the bound is 3e-3 to 1e-2 and the
#: measured loss 3e-7 to 3e-6; and each update measures U^T U rather than assuming it, so a loss does not
#: accumulate over the groups.
GRAM_UPDATE_RTOL = 1.0


def _cores() -> int:
    """The cores this process may run on (its affinity where the platform has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


class ThreadChoice:
    """One BLAS thread or all of them for a repeated step, chosen by timing the steps themselves.

    Which is faster depends on what else the machine runs, not on the sizes:
    the one-pass update of the benchmark matrix (6,561 rows, l = 36 to 192)
    ran 1.3x-1.4x faster on both cores of the 2-core machine when it was quiet,
    and 1.3x-1.9x faster on one thread beside one busy process
    (``benchmarks/micro.py update --busy 1``). Neither a size rule nor the
    load average (a container sees its host's) tells which; the steps' own
    times do. The first comparable step is not counted (it pays for the first
    touch of arrays of its sizes); the next two run on one thread, the third
    on all (a trial); a trial faster than both of the incumbent's latest two
    steps makes its mode the incumbent. The other mode is tried again after
    ``gap`` steps, ``gap`` doubling from :attr:`MIN_GAP` up to
    :attr:`MAX_GAP` each time a trial loses (a machine that stays busy pays
    one slow step in :attr:`MAX_GAP` at the end) and starting again from
    :attr:`MIN_GAP` when one wins. Only the BLAS' threads change, so the
    results do not, beyond the BLAS' rounding.

    Parameters
    ----------
    cores : int, optional
        Cores to choose between (default: this process' affinity); with one,
        every step runs on one thread.
    clock : callable, optional
        Seconds, monotonic (default :func:`time.perf_counter`; tests pass their own).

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

    def __init__(self, *, cores: int | None = None, clock=time.perf_counter):
        self.choice = (_cores() if cores is None else cores) > 1
        self.clock = clock
        self.best = True  # the faster mode so far (True: one thread)
        self.one = True  # the mode of the next step
        # the latest comparable steps' times in each mode; the first step is not kept (it pays for the
        # first touch of the arrays of these sizes)
        self.seconds: dict[bool, collections.deque] = {m: collections.deque(maxlen=2) for m in (True, False)}
        self.warm = False
        self.gap = self.MIN_GAP // 2  # the first trial's loss sets MIN_GAP
        self.countdown = 2  # steps of the best mode until the next trial
        self._lock = threading.Lock()  # a fit's channels may step in threads of their own

    @classmethod
    def shared(cls, *shape: int) -> ThreadChoice:
        """This process' choice for steps of this shape (made on first use)."""
        return cls._shared.setdefault(shape, cls())

    @classmethod
    def fixed(cls, one: bool) -> ThreadChoice:
        """Every step on one thread (``one=True``) or on all (benchmarks compare the modes with it)."""
        out = cls(cores=1)
        out.one = out.best = one
        return out

    def context(self):
        """The BLAS context of the next step: one thread, or as the caller left it."""
        return one_thread() if self.one else contextlib.nullcontext()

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
        C = U.T @ Aj
        R = Aj - U @ C
        G = np.asarray(R.T @ R, np.float64)
        H = np.asarray(U.T @ U, np.float64)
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
        self.U = U @ (S[:, None] * Ft).astype(U.dtype) + Aj @ Fb.astype(Aj.dtype)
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
            with self.threads.context():
                t0 = self.threads.clock()
                groups.append((g0, *self._update(G)))
                if comparable:
                    self.threads.record(self.threads.clock() - t0)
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
