"""Choosing the angle pairs to measure: greedy on kappa(M U) (Matusik et al. 2003) and Nielsen et al. 2015.

References
----------
.. [1] W. Matusik, H. Pfister, M. Brand, L. McMillan, "Efficient isotropic
   BRDF measurement", EGSR 2003.
.. [2] J. B. Nielsen, H. W. Jensen, R. Ramamoorthi, "On optimal, minimal BRDF
   sampling for reflectance acquisition", ACM TOG 34(6), 2015.
"""

from __future__ import annotations

import numpy as np

from ...errors import AcquisitionError
from ...linalg.kernels import one_thread
from ...rng import as_generator
from ...sampling import Sampling
from ..checks import basis_parts, check_budget, check_sampling
from .conditioning import condition_number, eig_rows, kappa_adding_rows, kappa_adding_units

__all__ = ["select", "row_groups", "SELECT_METHODS"]

SELECT_METHODS = ("greedy", "nielsen")


def row_groups(sampling: Sampling, by: str) -> np.ndarray:
    """Label of every row's camera position (``by="view"``) or light (``by="light"``).

    On a tensor-product sampling the labels come from the grid (row =
    light + nL * view); otherwise rows with the same direction share a label.

    Returns
    -------
    ndarray of int, shape (n,)
    """
    if by not in ("view", "light"):
        raise AcquisitionError(f"groups must be 'view', 'light', or an array of labels; got {by!r}")
    if sampling.grid is not None:
        nl, _ = sampling.grid
        idx = np.arange(sampling.n)
        return idx // nl if by == "view" else idx % nl
    dirs = sampling.view if by == "view" else sampling.light
    _, labels = np.unique(np.round(dirs, 9), axis=0, return_inverse=True)
    return labels.reshape(-1)


def _units(groups, n: int, sampling: Sampling | None) -> list[np.ndarray] | None:
    if groups is None:
        return None
    if isinstance(groups, str):
        if sampling is None:
            raise AcquisitionError(f"groups={groups!r} needs the sampling: pass a Basis or sampling=")
        labels = row_groups(sampling, groups)
    else:
        labels = np.asarray(groups)
        if labels.shape != (n,) or not np.issubdtype(labels.dtype, np.integer):
            raise AcquisitionError(
                f"group labels must be an integer array of shape ({n},), got {labels.shape} {labels.dtype}"
            )
    order = np.argsort(labels, kind="stable")
    bounds = np.flatnonzero(np.diff(labels[order])) + 1
    return [np.sort(u) for u in np.split(order, bounds)]


def select(
    U,
    budget: int,
    *,
    method: str = "greedy",
    rng=0,
    groups=None,
    candidates: int | None = None,
    sweeps: int = 2,
    sampling: Sampling | None = None,
    progress: bool = False,
) -> np.ndarray:
    """Choose the angle pairs to measure: rows of U keeping kappa(M U) low.

    Parameters
    ----------
    U : Basis or ndarray, shape (n, k)
        The basis the data will be reconstructed with.
    budget : int
        Images (rows) to measure, in [1, n]. With ``groups`` the selection is
        made of whole groups and holds at most ``budget`` rows.
    method : {"greedy", "nielsen"}
        ``greedy``: Matusik et al. 2003, every step adds the row (or group)
        whose addition gives the smallest kappa, scoring every remaining
        candidate (or ``candidates`` random ones). ``nielsen``: Nielsen, Jensen
        and Ramamoorthi 2015, each step scores ``candidates`` random candidates
        (default ``max(64, 2 k)``), then ``sweeps`` rounds of local swaps
        replace a selected row (group) by a random candidate whenever that
        lowers kappa.
    rng : numpy.random.Generator or int
        Source of the random candidates (:func:`linbtf.rng.as_generator`;
        default 0, reproducible).
    groups : {"view", "light"} or ndarray of int, shape (n,), optional
        Select whole camera positions or whole lights (or any labelled groups).
    candidates : int, optional
        Candidates scored per step (default: all for ``greedy``).
    sweeps : int
        Swap rounds of ``nielsen``.
    sampling : Sampling, optional
        The sampling, for ``groups`` given by name when U is a matrix; must
        equal the basis' own when U is a Basis.
    progress : bool

    Returns
    -------
    ndarray of int64, shape (s,)
        Row indices in the order chosen (a greedy selection's prefixes are
        its selections for smaller budgets).

    Raises
    ------
    AcquisitionError
        A budget outside [1, n], smaller than every group, or unknown method.
    SamplingError
        ``sampling`` differs from the basis' own.
    """
    if method not in SELECT_METHODS:
        raise AcquisitionError(f"unknown selection method {method!r}; choose one of {SELECT_METHODS}")
    U, _, bsamp = basis_parts(U)
    check_sampling(bsamp, sampling, "the selection")
    n, k = U.shape
    budget = check_budget(budget, n)
    gen = as_generator(rng)
    units = _units(groups, n, sampling or bsamp)
    if units is None:
        units = [np.array([i]) for i in range(n)]
        singletons = True
    else:
        singletons = all(u.size == 1 for u in units)
        if min(u.size for u in units) > budget:
            raise AcquisitionError(
                f"a budget of {budget} images holds no whole group (the smallest has {min(u.size for u in units)} rows)"
            )
    if candidates is None and method == "nielsen":
        candidates = max(64, 2 * k)
    if candidates is not None and candidates < 1:
        raise AcquisitionError(f"candidates must be positive, got {candidates}")
    # Thousands of small factorisations: threads only contend (35x slower on a loaded 2-core machine).
    with one_thread():
        return _select(U, budget, method, gen, units, singletons, candidates, sweeps, progress)


def _select(U, budget, method, gen, units, singletons, candidates, sweeps, progress) -> np.ndarray:
    from tqdm.auto import tqdm

    k = U.shape[1]

    def score(rows, G, cand_units):
        if not rows:
            # one row (group) alone: kappa of its own rows (1 for any nonzero row); ties go to the most energy
            if singletons:
                norm2 = np.einsum("ij,ij->i", U[np.concatenate(cand_units)], U[np.concatenate(cand_units)])
                return np.where(norm2 > 0, 1.0 - 1e-12 * norm2, np.inf)
            return np.array([condition_number(U[u]) - 1e-12 * np.sum(U[u] ** 2) for u in cand_units])
        if singletons:
            d, V = eig_rows(U, rows, G)
            return kappa_adding_rows(d, V, k, U[np.concatenate(cand_units)])
        return kappa_adding_units(U, rows, cand_units)

    chosen: list[int] = []  # unit indices
    rows: list[int] = []
    G = np.zeros((k, k))
    free = np.ones(len(units), dtype=bool)
    sizes = np.array([u.size for u in units])
    bar = tqdm(total=budget, desc=f"select ({method})", unit="image", disable=not progress)
    while True:
        room = budget - len(rows)
        pool = np.flatnonzero(free & (sizes <= room))
        if pool.size == 0:
            break
        if candidates is not None and pool.size > candidates:
            pool = gen.choice(pool, candidates, replace=False)
        kap = score(rows, G, [units[i] for i in pool])
        best = int(pool[int(np.argmin(kap))])
        chosen.append(best)
        free[best] = False
        rows.extend(units[best].tolist())
        G += U[units[best]].T @ U[units[best]]
        bar.update(units[best].size)
    bar.close()

    if method == "nielsen" and len(chosen) > 1:
        current = condition_number(U[rows])
        for _ in range(int(sweeps)):
            improved = False
            for pos in range(len(chosen)):
                out_unit = units[chosen[pos]]
                leaving = set(out_unit.tolist())
                rest = [r for r in rows if r not in leaving]
                room = budget - len(rest)
                pool = np.flatnonzero(free & (sizes <= room))
                if pool.size == 0:
                    continue
                if pool.size > candidates:
                    pool = gen.choice(pool, candidates, replace=False)
                Gr = G - U[out_unit].T @ U[out_unit]
                kap = score(rest, Gr, [units[i] for i in pool])
                j = int(np.argmin(kap))
                if kap[j] < current * (1 - 1e-9):
                    new = int(pool[j])
                    free[chosen[pos]], free[new] = True, False
                    chosen[pos] = new
                    rows = rest + units[new].tolist()
                    G = Gr + U[units[new]].T @ U[units[new]]
                    current = float(kap[j])
                    improved = True
            if not improved:
                break
        rows = [r for i in chosen for r in units[i].tolist()]
    return np.asarray(rows, dtype=np.int64)
