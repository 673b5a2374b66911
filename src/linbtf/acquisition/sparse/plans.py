"""Acquisition plans: the rows to measure with kappa and noise gain of the basis actually used."""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..._atomic import atomic_write
from ...basis import Basis
from ...errors import AcquisitionError, SamplingError
from ...sampling import Sampling
from ..checks import check_rows
from .conditioning import condition_number, noise_gain
from .selection import select

__all__ = ["Plan", "plan_acquisition", "sampling_digest"]

_PLAN_FORMAT = "linbtf-sparse-plan"
_PLAN_VERSION = 2


def sampling_digest(sampling: Sampling) -> str:
    """SHA-256 of a sampling's directions (rounded to 1e-9): how a plan names its sampling by reference."""
    h = hashlib.sha256()
    for arr in (sampling.light, sampling.view):
        h.update(np.ascontiguousarray(np.round(np.asarray(arr, dtype=np.float64), 9)).tobytes())
    return h.hexdigest()


@dataclass
class Plan:
    """An acquisition plan: which angle pairs to measure, and what to expect.

    Attributes
    ----------
    rows : ndarray of int64, shape (s,)
        Angle pairs to measure, in the order chosen.
    sampling : Sampling
        The full sampling (n pairs) the rows index.
    k : int
        Basis vectors the plan was made for: the basis' size, or the first
        ``budget`` vectors when the budget is smaller (kappa and the noise
        gain are those of this basis).
    kappa : float
        kappa(M U_k).
    noise_gain : float
        See :func:`~linbtf.acquisition.sparse.conditioning.noise_gain`.
    method : str
    groups : str or None
    basis : dict
        Provenance of the basis (name, channel, colour model, materials, its full size).
    budget : int
        The images asked for; with ``groups`` the rows chosen may be fewer.
    """

    rows: np.ndarray
    sampling: Sampling
    k: int
    kappa: float
    noise_gain: float
    method: str
    groups: str | None = None
    basis: dict[str, Any] = field(default_factory=dict)
    budget: int | None = None

    def __post_init__(self):
        if self.budget is None:
            self.budget = int(self.rows.size)

    @property
    def chosen(self) -> int:
        """Rows chosen (at most the budget)."""
        return int(self.rows.size)

    @property
    def fraction(self) -> float:
        return self.rows.size / self.sampling.n

    def summary(self) -> dict:
        """The plan's numbers without its rows (what the CLI prints)."""
        return {
            "budget": self.budget,
            "rows_chosen": self.chosen,
            "n": self.sampling.n,
            "fraction": self.fraction,
            "k": self.k,
            "basis_k": self.basis.get("k", self.k),
            "kappa": self.kappa if np.isfinite(self.kappa) else None,
            "noise_gain": self.noise_gain if np.isfinite(self.noise_gain) else None,
            "method": self.method,
            "groups": self.groups,
        }

    def to_dict(self, *, embed_sampling: bool = True) -> dict:
        """JSON-able dict; ``embed_sampling=False`` names the sampling by digest instead of listing it."""
        s = self.sampling
        d = {
            "format": _PLAN_FORMAT,
            "version": _PLAN_VERSION,
            **self.summary(),
            "basis": self.basis,
            "rows": self.rows.tolist(),
            "pairs": [
                {
                    "row": int(r),
                    "light": s.light[r].tolist(),
                    "view": s.view[r].tolist(),
                    "light_theta_deg": float(np.rad2deg(s.light_theta[r])),
                    "light_phi_deg": float(np.rad2deg(s.light_phi[r])),
                    "view_theta_deg": float(np.rad2deg(s.view_theta[r])),
                    "view_phi_deg": float(np.rad2deg(s.view_phi[r])),
                }
                for r in self.rows
            ],
        }
        if embed_sampling:
            d["sampling"] = s.to_dict()
        else:
            d["sampling_ref"] = {"name": s.name, "n": s.n, "sha256": sampling_digest(s)}
        return d

    @classmethod
    def from_dict(cls, d: dict, *, sampling: Sampling | None = None) -> Plan:
        """The plan of :meth:`to_dict`; a plan naming its sampling by reference needs ``sampling`` (checked)."""
        if not isinstance(d, dict) or d.get("format") != _PLAN_FORMAT:
            raise AcquisitionError(f"not a linbtf acquisition plan (format != {_PLAN_FORMAT!r})")
        if d.get("version") not in (1, _PLAN_VERSION):
            raise AcquisitionError(f"unsupported plan version {d.get('version')!r}")
        try:
            if "sampling" in d:
                own = Sampling.from_dict(d["sampling"])
                if sampling is not None and own != sampling:
                    raise SamplingError(
                        f"the plan was made for the sampling {own.name!r} ({own.n} pairs), "
                        f"not {sampling.name!r} ({sampling.n} pairs)"
                    )
                sampling = own
            else:
                ref = d["sampling_ref"]
                if sampling is None:
                    raise AcquisitionError(
                        f"the plan names its sampling {ref.get('name')!r} by reference: load it "
                        "with the basis it was made for (Plan.load(path, sampling=basis.sampling))"
                    )
                if sampling.n != ref["n"] or sampling_digest(sampling) != ref["sha256"]:
                    raise SamplingError(
                        f"the plan was made for the sampling {ref.get('name')!r} ({ref['n']} pairs), "
                        f"not {sampling.name!r} ({sampling.n} pairs): directions differ"
                    )
            rows = check_rows(np.asarray(d["rows"], dtype=np.int64), sampling.n)
            nan = float("nan")
            budget = d.get("budget")
            return cls(
                rows,
                sampling,
                int(d["k"]),
                float(d["kappa"]) if d["kappa"] is not None else nan,
                float(d["noise_gain"]) if d["noise_gain"] is not None else nan,
                str(d["method"]),
                d.get("groups"),
                dict(d.get("basis") or {}),
                int(budget) if budget is not None else None,
            )
        except KeyError as exc:
            raise AcquisitionError(f"the plan lacks the field {exc.args[0]!r}") from None
        except (TypeError, ValueError) as exc:
            if isinstance(exc, (AcquisitionError, SamplingError)):
                raise
            raise AcquisitionError(f"the plan holds an invalid value ({exc})") from None

    def save(self, path: str | os.PathLike, *, embed_sampling: bool = True) -> Path:
        """Write the plan as JSON (atomically); ``embed_sampling=False`` names the sampling by digest."""
        path = Path(path)
        with atomic_write(path, "w") as fh:
            json.dump(self.to_dict(embed_sampling=embed_sampling), fh, indent=1)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike, *, sampling: Sampling | None = None) -> Plan:
        try:
            with open(path, encoding="utf-8") as fh:
                d = json.load(fh)
        except FileNotFoundError:
            raise AcquisitionError(f"{path}: no such plan file") from None
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise AcquisitionError(f"{path}: not valid JSON ({exc})") from None
        try:
            return cls.from_dict(d, sampling=sampling)
        except (AcquisitionError, SamplingError) as exc:
            raise type(exc)(f"{path}: {exc}") from None


def plan_acquisition(basis: Basis, budget: int, *, method: str = "greedy", rng=0, **options) -> Plan:
    """:func:`~linbtf.acquisition.sparse.selection.select` on a basis, with kappa(M U) and the noise gain reported.

    With fewer images than basis vectors (``budget < k``) any ``budget`` rows
    of the whole basis have kappa 1 (there are fewer rows than columns), so
    the selection would score nothing: the plan uses the first ``budget``
    vectors instead and reports kappa and noise gain of that basis (``k`` of
    the plan); with ``groups`` fewer rows than the budget may be chosen, and
    the basis is cut to the rows chosen.

    Parameters
    ----------
    basis : Basis
    budget, method, rng, **options
        As for :func:`~linbtf.acquisition.sparse.selection.select` (``groups``,
        ``candidates``, ``sweeps``, ``progress``).

    Returns
    -------
    Plan
    """
    if not isinstance(basis, Basis):
        raise AcquisitionError(f"a plan needs a linbtf Basis (it records its sampling), got {type(basis).__name__}")
    use = basis.truncate(budget) if isinstance(budget, (int, np.integer)) and 1 <= budget < basis.k else basis
    rows = select(use, budget, method=method, rng=rng, **options)
    k = min(use.k, rows.size)
    A = np.asarray(use.U[rows, :k], dtype=np.float64)
    groups = options.get("groups")
    return Plan(
        rows,
        basis.sampling,
        k,
        condition_number(A),
        noise_gain(A),
        method,
        groups if isinstance(groups, str) or groups is None else "custom",
        {
            "name": basis.meta.get("name"),
            "channel": basis.channel,
            "color_model": basis.color_model,
            "materials": list(basis.materials),
            "k": basis.k,
        },
        int(budget),
    )
