"""The exact Gram path at the UBO2014 side: top_eigh on a 22,801 x 22,801 Gram matrix (issue 12).

G = X X^T of a random X (22,801 x 1,024, float64) through ``add_gram``; its
128 leading eigenvalues from ``top_eigh`` are checked against an independent
reference, the eigenvalues of the small X^T X (1,024 x 1,024), which are the
same non-zero spectrum; the eigenvectors against X^T W = sqrt(w) (unit
right singular vectors). Usage: ``.venv/bin/python benchmarks/gram_22801.py [n] [w] [k]``.
"""

import sys
import time

import numpy as np

from linbtf.linalg.kernels import add_gram, top_eigh

n, w, k = (int(a) for a in (sys.argv[1:] + ["22801", "1024", "128"][len(sys.argv) - 1:]))
rng = np.random.default_rng(0)
X = rng.standard_normal((n, w)) * np.geomspace(1.0, 1e-3, w)  # a decaying spectrum
t = time.perf_counter()
G = np.zeros((n, n))
add_gram(G, X)
t_gram = time.perf_counter() - t
t = time.perf_counter()
vals, W = top_eigh(G, k, overwrite=True)
t_eigh = time.perf_counter() - t
ref = np.sort(np.linalg.eigvalsh(X.T @ X))[::-1][:k]
rel = float(np.max(np.abs(vals - ref) / ref))
cols = np.linalg.norm(X.T @ W, axis=0) / np.sqrt(vals)  # 1 for an eigenvector of X X^T with eigenvalue w
print(f"n = {n}, X {n} x {w}, k = {k}: add_gram {t_gram:.1f} s, top_eigh {t_eigh:.1f} s; "
      f"max relative eigenvalue error {rel:.2e}; max | ||X^T W_j|| / sqrt(w_j) - 1 | {np.max(np.abs(cols - 1)):.2e}")
