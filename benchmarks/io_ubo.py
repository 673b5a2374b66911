"""Speed of the UBO2014 .btf reader and writer at the real UBO2014 size.

A DFMF file of 151 x 151 directions and 400 x 400 texels (22,801 x 160,000
per channel) with K components per channel in half precision, written by
linbtf.io.write_dfmf from random orthonormal factors, then: open (header
only), one texture, one ABRDF, a 64 x 64 crop, the model (no expansion), and
the decoding throughput of whole-BTF column blocks.

Run: .venv/bin/python benchmarks/io_ubo.py [--rank 32] [--blocks 8]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

import linbtf
from linbtf import io
from linbtf.model import ChannelModel


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rank", type=int, default=32)
    ap.add_argument("--blocks", type=int, default=8, help="column blocks of 4096 to decode")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    s = linbtf.sampling.dome1()
    n, m, k = s.n, 400 * 400, args.rank
    chans = {}
    for ch in ("logY", "U/Y", "V/Y"):
        U = np.linalg.qr(rng.normal(size=(n, k)).astype(np.float32))[0]
        V = np.linalg.qr(rng.normal(size=(m, k)).astype(np.float32))[0]
        chans[ch] = ChannelModel(U, np.linspace(100, 1, k), V)
    model = linbtf.LinearModel(chans, s, (400, 400), color_model="ubo2014")
    out = {"rank": k, "n": n, "m": m}
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "ubo.btf"
        t = time.perf_counter()
        io.write_dfmf(p, model, dtype="half")
        out["write_s"] = time.perf_counter() - t
        out["file_MB"] = p.stat().st_size / 1e6
        t = time.perf_counter()
        f = io.open_btf(p)
        out["open_ms"] = 1e3 * (time.perf_counter() - t)
        t = time.perf_counter()
        f.texture(1234)
        out["first_texture_s (reads the factors)"] = time.perf_counter() - t
        t = time.perf_counter()
        f.texture(4321)
        out["texture_ms"] = 1e3 * (time.perf_counter() - t)
        t = time.perf_counter()
        f.abrdf(200, 100)
        out["abrdf_ms"] = 1e3 * (time.perf_counter() - t)
        t = time.perf_counter()
        f.crop(10, 10, 64, 64)
        out["crop64_s"] = time.perf_counter() - t
        t = time.perf_counter()
        f.to_model()
        out["to_model_s"] = time.perf_counter() - t
        t = time.perf_counter()
        done = 0
        for i, (a, b, block) in enumerate(f.blocks(4096)):
            done += block.nbytes
            if i + 1 == args.blocks:
                break
        out["decode_GBps"] = done / 1e9 / (time.perf_counter() - t)
    print(json.dumps({k: round(v, 4) if isinstance(v, float) else v for k, v in out.items()}, indent=1))


if __name__ == "__main__":
    main()
