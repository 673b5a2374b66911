"""Minimal reproducer of the Gram-path crash above n = 12,288 (issue 12), and linbtf's replacement.

    .venv/bin/python benchmarks/gram_crash.py dsyrk 16384 1024     # SIGSEGV with 2 OpenBLAS threads
    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/gram_crash.py dsyrk 16384 1024   # fine
    .venv/bin/python benchmarks/gram_crash.py npsyrk 16384 1024    # numpy's X @ X.T: the same crash
    .venv/bin/python benchmarks/gram_crash.py addgram 16384 1024   # linbtf.linalg.kernels.add_gram: fine

``dsyrk`` is scipy's ``blas.dsyrk`` (scipy's bundled LP64 OpenBLAS 0.3.30), ``npsyrk``
numpy's ``X @ X.T`` (numpy's ILP64 OpenBLAS 0.3.31, which dispatches that product to
syrk), both on a float64 n x w operand: w = 2^24 / n is the block width the old
``_gram_matrix`` used. Each run is a separate process, so a crash is an exit code.
"""
import faulthandler
import sys
import time

import numpy as np

faulthandler.enable()
op, n, w = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
blk = np.asfortranarray(np.random.default_rng(0).standard_normal((n, w)))
t = time.time()
if op == "dsyrk":
    import scipy.linalg.blas as blas

    G = blas.dsyrk(1.0, blk)
elif op == "npsyrk":
    blk = np.ascontiguousarray(blk)   # C-ordered, as the old _gram_matrix's blocks
    G = blk @ blk.T
elif op == "addgram":                 # linbtf's replacement: GEMM on row panels of 4,096
    from linbtf.linalg.kernels import add_gram

    G = np.zeros((n, n))
    add_gram(G, blk)
    assert np.allclose(G[:64], blk[:64] @ blk.T), "wrong"
else:
    raise SystemExit(f"unknown op {op!r}: dsyrk, npsyrk or addgram")
print(op, n, w, "ok", round(time.time() - t, 1), "s", flush=True)
