"""Read rate of a BTF store's reader, shard by shard, from the page cache.

    .venv/bin/python benchmarks/store_read.py STORE.zarr [STORE.zarr ...]

For each store (e.g. the page-cached store of ``benchmarks/scale.py --only-page-cached``
in layout 2, and the same matrix in layout 1), reads every file of channel 0 once into
the page cache, then twice reads every shard through :meth:`linbtf.io.store.BtfStore.columns`
and sums its squares (so that every value is touched: a mapped shard is not read until it
is used). Prints MiB/s of values and the load average beside each figure.
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np


def main():
    from linbtf.io.store import BtfStore

    for path in sys.argv[1:]:
        st = BtfStore(path)
        for f in sorted((st.path / "data").rglob("*")):
            if f.is_file():
                with open(f, "rb") as fh:
                    while fh.read(16 << 20):
                        pass
        w = st.block_columns
        for _ in range(2):
            t0, load = time.perf_counter(), os.getloadavg()[0]
            for a in range(0, st.m, w):
                x = st.columns(0, a, min(st.m, a + w))
                float(np.einsum("ij,ij->", x, x))
            rate = 4 * st.n * st.m / (time.perf_counter() - t0) / 2**20
            print(f"{path}: layout {st.layout}, {st.n} x {st.m}, shards of {w} columns: read + sum of squares "
                  f"{rate:.0f} MiB/s (load {load:.1f})")


if __name__ == "__main__":
    main()
