"""Where sparse acquisition fails on very specular materials: the error in linear Y, and in the highlights.

    python results/highlights.py [--out results/experiment-sparse/highlights.json] [--kinds wood specular tile]

`linbtf experiment sparse` scores the reconstructions by the relative error of
log Y (the channel the bases are trained on). This script repeats its synthetic
protocol exactly (the same materials, class bases, greedy rows and MAP
reconstruction with the training prior: the log Y errors it prints equal
results/experiment-sparse/results.json to the last digit) and scores the same
reconstructions also

- in linear Y, ``||exp(R) - exp(B)|| / ||exp(B) - eps||`` (what a renderer
  shows: highlights count by their radiance),
- over the highlight entries alone, the brightest 1 % of the held-out
  material's (angle pair, texel) entries in linear Y,

beside the share of the linear-Y energy those entries hold and their share of
the log Y deviation energy (``sum (log Y - mean)^2``), which is what the log Y
error weighs. The basis floor (the held-out material projected onto the whole
class basis) is scored the same way.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from linbtf.acquisition import sparse as sp
from linbtf.color import EPS
from linbtf.experiments.sparse import FRACTIONS, kind_setup
from linbtf.rng import as_generator, seed_of
from linbtf.synth import KINDS


def scores(R: np.ndarray, B: np.ndarray, Y: np.ndarray, hl: np.ndarray) -> dict:
    """Relative errors of a log Y reconstruction R of B (linear Y = exp(B) - eps), all entries and highlights."""
    R = np.asarray(R, dtype=np.float64)
    d = R - B
    dy = (np.exp(R) - EPS) - Y
    return {"log_y": float(np.linalg.norm(d) / np.linalg.norm(B)),
            "linear_y": float(np.linalg.norm(dy) / np.linalg.norm(Y)),
            "linear_y_highlights": float(np.linalg.norm(dy[hl]) / np.linalg.norm(Y[hl]))}


def kind_part(kind: str, *, train_per_kind: int, size: int, sampling: str, k: int, fractions, candidates: int,
              seed: int, quantile: float) -> dict:
    """One kind, as `linbtf experiment sparse` runs it (the same setup: experiments.sparse.kind_setup)."""
    _, _, test, U, B32, budgets, order, prior = kind_setup(
        kind, train_per_kind=train_per_kind, size=size, sampling=sampling, k=k, fractions=fractions,
        candidates=candidates, seed=seed, rng=as_generator(seed))
    B = B32.astype(np.float64)
    Y = np.exp(B) - EPS
    hl = Y >= np.quantile(Y, quantile)
    dev = (B - B.mean()) ** 2
    Uf = U.U.astype(np.float64)
    out = {"test": test.name, "k": U.k, "n": B.shape[0], "m": B.shape[1], "highlight_entries": int(hl.sum()),
           "highlight_share_of_linear_y_energy": float(np.sum(Y[hl] ** 2) / np.sum(Y ** 2)),
           "highlight_share_of_log_y_deviation": float(np.sum(dev[hl]) / np.sum(dev)),
           "floor": scores(Uf @ (Uf.T @ B), B, Y, hl), "map": []}
    for f, s in zip(fractions, budgets):
        rows = order[:s]
        R = sp.reconstruct(U, rows, B32[rows], method="map", prior_mean=prior[0], prior_var=prior[1])
        out["map"].append({"fraction": f, "budget": s, **scores(R, B, Y, hl),
                           "rows_with_a_highlight": int(hl[rows].any(axis=1).sum())})
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path(__file__).parent / "experiment-sparse" / "highlights.json")
    p.add_argument("--kinds", nargs="+", default=list(KINDS), choices=list(KINDS))
    p.add_argument("--fractions", type=float, nargs="+", default=list(FRACTIONS))
    p.add_argument("--quantile", type=float, default=0.99, help="highlights: entries above this quantile of Y")
    args = p.parse_args()
    # the sparse experiment's defaults (experiments.sparse.run): 3 training materials, 24 x 24 on ubo2003,
    # k = 256, 128 candidates, rng 0
    config = {"train_per_kind": 3, "size": 24, "sampling": "ubo2003", "k": 256, "candidates": 128,
              "seed": seed_of(0), "quantile": args.quantile, "fractions": args.fractions}
    res = {"config": config, "kinds": {}}
    t0 = time.perf_counter()
    for kind in args.kinds:
        e = res["kinds"][kind] = kind_part(kind, **{k: v for k, v in config.items()})
        at = [r for r in e["map"] if abs(r["fraction"] - 0.06) < 1e-9] or e["map"][:1]
        r = at[0]
        print(f"{kind:>8}: highlights (brightest {100 * (1 - args.quantile):.0f} %) hold "
              f"{e['highlight_share_of_linear_y_energy']:.2%} of linear Y energy, "
              f"{e['highlight_share_of_log_y_deviation']:.2%} of the log Y deviation; MAP at {r['fraction']:.0%}: "
              f"log Y {r['log_y']:.4f}, linear Y {r['linear_y']:.4f} (floor {e['floor']['log_y']:.4f} / "
              f"{e['floor']['linear_y']:.4f})", file=sys.stderr, flush=True)
    res["seconds"] = time.perf_counter() - t0
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(res, indent=1))
    print(f"wrote {args.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
