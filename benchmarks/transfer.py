"""Sparse acquisition with a basis brought from other directions (`linbtf.render.transfer_basis`).

Two real captures, each split so that the basis is trained at other lights
than the ones the reconstruction measures:

- rti-lion (240 lights): a random half of the pixels at the even-numbered
  lights trains the basis; it is transferred to the odd-numbered lights, where
  the other half of the pixels is reconstructed from s measured images;
- psm (6 objects x 12 lights): leave one object out and one light out; the
  other five objects at 11 lights train the basis, transferred to all 12
  lights of the held-out object (every light left out in turn).

Per budget s: PSNR (log Y, the sparse experiment's measure) of Tikhonov and
MAP with the transferred basis (smooth and barycentric transfer), with the
basis trained at the target lights themselves (the upper reference), and of
PTM and HSH fitted to the same s images.

Run: ``.venv/bin/python benchmarks/transfer.py`` (writes
``benchmarks/results/transfer.json``; 21 minutes on the 2 shared cores, 72 psm rounds).
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _machine import describe  # noqa: E402  (benchmarks/ is not a package)

from linbtf.acquisition import sparse as sp  # noqa: E402
from linbtf.basis import train_gram  # noqa: E402
from linbtf.btf import Btf  # noqa: E402
from linbtf.experiments.sparse import evaluate  # noqa: E402
from linbtf.render import transfer_basis  # noqa: E402

DATA = ROOT.parent / "shared" / "data"
METHODS = ("tikhonov", "map")
BASELINES = ("ptm", "hsh2", "hsh3", "naive")
TRANSFERS = ("smooth", "interpolate")


def _log_y(btf) -> np.ndarray:
    return np.ascontiguousarray(btf.to_color_model("ubo2014").matrix("logY"), dtype=np.float32)


def _basis(B, sampling, cols, name):
    btf = Btf(np.ascontiguousarray(B[:, cols])[None], sampling, (1, cols.size), color_model="custom",
              channels=("logY",), name=name)
    return train_gram([btf], min(B.shape[0], cols.size), channel="logY", color_model="custom", name=name)


def _prior(U):
    return np.asarray(U.meta["coefficient_mean"]), np.asarray(U.meta["coefficient_var"])


def _round(bases: dict, B, cols, budgets, seed) -> dict:
    """PSNR per budget of each basis' Tikhonov and MAP, and of the baselines, on the columns ``cols``."""
    out: dict = {}
    for s in budgets:
        # the rows a user would plan with the basis at hand: the transferred (smooth) one
        rows = sp.plan_acquisition(bases["smooth"], s, method="greedy", rng=seed).rows
        for label, U in bases.items():
            errs, _ = evaluate(U, B, rows, prior=_prior(U), cols=cols, baselines=label == "native")
            for m in METHODS:
                out.setdefault(f"{m} ({label})", []).append(errs[m]["psnr_db"])
            if label == "native":
                for b in BASELINES:
                    out.setdefault(b, []).append(errs[b]["psnr_db"])
    return out


def lion(seed: int = 0) -> dict:
    from linbtf.io.photographs import import_photographs

    btf = import_photographs(DATA / "rti-lion")
    B = _log_y(btf)
    even, odd = np.arange(0, btf.n, 2), np.arange(1, btf.n, 2)
    perm = np.random.default_rng(seed).permutation(B.shape[1])
    train, test = np.sort(perm[: perm.size // 2]), np.sort(perm[perm.size // 2:])
    source = _basis(B[even], btf.sampling.subset(even), train, "lion-even")
    target = btf.sampling.subset(odd)
    bases = {t: transfer_basis(source, target, method=t) for t in TRANSFERS}
    bases["native"] = _basis(B[odd], target, train, "lion-odd")
    budgets = [6, 9, 12, 16, 24, 32, 48, 64]
    return {"budgets": budgets, "psnr": _round(bases, B[odd], test, budgets, seed)}


def psm(seed: int = 0) -> dict:
    from linbtf.io import load_psm, psm_objects

    names = [o for o in psm_objects(DATA / "psm") if o != "chrome"]
    Y, masks = {}, {}
    for name in names:
        btf = load_psm(DATA / "psm", name)  # the object's pixels (its mask), linear RGB
        Y[name] = _log_y(btf)[:, ::2]  # every second pixel: the statistics, at half the work
        masks[name] = np.arange(Y[name].shape[1])
        sampling = btf.sampling
    n = sampling.n
    budgets = list(range(6, n))
    total: dict = {}
    rounds = 0
    for test in names:
        train = [o for o in names if o != test]
        native = train_gram([Btf(Y[o][:, masks[o]][None], sampling, (1, masks[o].size), color_model="custom",
                                 channels=("logY",), name=o) for o in train], n, channel="logY",
                            color_model="custom")
        for drop in range(n):
            keep = np.array([r for r in range(n) if r != drop])
            src = train_gram([Btf(Y[o][keep][:, masks[o]][None], sampling.subset(keep), (1, masks[o].size),
                                  color_model="custom", channels=("logY",), name=o) for o in train],
                             keep.size, channel="logY", color_model="custom")
            bases = {t: transfer_basis(src, sampling, method=t) for t in TRANSFERS}
            bases["native"] = native
            got = _round(bases, Y[test], masks[test], budgets, seed)
            for key, vals in got.items():
                acc = total.setdefault(key, [0.0] * len(budgets))
                for i, v in enumerate(vals):
                    acc[i] = None if (v is None or acc[i] is None) else acc[i] + v
            rounds += 1
    return {"budgets": budgets, "rounds": rounds,
            "psnr": {k: [None if v is None else v / rounds for v in vals] for k, vals in total.items()}}


def _table(name: str, res: dict) -> str:
    keys = [f"{m} ({t})" for t in ("native",) + TRANSFERS for m in METHODS] + list(BASELINES)
    lines = [f"{name}: mean PSNR (dB, log Y) at s measured images",
             "| s | " + " | ".join(keys) + " |", "|" + "---|" * (len(keys) + 1)]
    for i, s in enumerate(res["budgets"]):
        vals = [res["psnr"][k][i] for k in keys]
        lines.append(f"| {s} | " + " | ".join("-" if v is None else f"{v:.2f}" for v in vals) + " |")
    return "\n".join(lines)


def main() -> None:
    t0 = time.perf_counter()
    out = {"machine": describe(), "rti-lion": lion(), "psm": psm()}
    out["seconds"] = time.perf_counter() - t0
    dest = ROOT / "benchmarks" / "results" / "transfer.json"
    dest.write_text(json.dumps(out, indent=1))
    print(_table("rti-lion (basis from the even lights, measured at the odd)", out["rti-lion"]))
    print(_table(f"psm (basis from 5 objects at 11 lights, {out['psm']['rounds']} rounds)", out["psm"]))
    print(f"{out['seconds']:.0f} s; wrote {dest}")


if __name__ == "__main__":
    main()
