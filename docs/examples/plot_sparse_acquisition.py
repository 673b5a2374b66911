"""
Sparse acquisition: measure a few images, fill in the rest
==========================================================

Eq. (1) of the paper: with a basis U of the material's kind, measure only the
rows ``M`` of the BTF and reconstruct ``B ~ U (M U)^+ B_measured``. The rows
are chosen greedily to keep the condition number of ``M U`` low. This example
compares the plain solve, the MAP estimate with a prior from the training
materials, and filling each missing image from the nearest measured pair.
"""

import matplotlib.pyplot as plt
import numpy as np

import linbtf
from linbtf.acquisition import sparse
from linbtf.basis import train

s = linbtf.sampling.ubo2003()
leathers = linbtf.synth.database(kinds=("leather",), per_kind=4, size=10, sampling=s, rng=2)
training, test = leathers[:3], leathers[3]
models = [linbtf.fit(b, 64, channel="logY", method="exact") for b in training]
basis = train(models, 64)
prior = sparse.coefficient_prior(basis, [basis.matrix(b) for b in training])

B = basis.matrix(test)                                       # the held-out material in log Y, (n, m)
budgets = [66, 197, 394]                                      # 1 %, 3 % and 6 % of the 6,561 images
curves = {"plain (eq. 1)": [], "MAP": [], "nearest image": []}
for budget in budgets:
    rows = sparse.select(basis, budget, candidates=64, rng=0)
    fills = {
        "plain (eq. 1)": sparse.reconstruct(basis, rows, B[rows], method="pinv"),
        "MAP": sparse.reconstruct(basis, rows, B[rows], method="map", prior_mean=prior[0], prior_var=prior[1]),
        "nearest image": sparse.nearest_fill(s, rows, B[rows]),
    }
    for name, full in fills.items():
        curves[name].append(np.linalg.norm(full - B) / np.linalg.norm(B))

fig, ax = plt.subplots(figsize=(6, 4))
for name, errors in curves.items():
    ax.semilogy(100 * np.array(budgets) / s.n, errors, "o-", label=name)
ax.set_xlabel("images measured (% of 6,561)")
ax.set_ylabel("relative error of log Y")
ax.set_title("A held-out leather from a few images")
ax.legend()
fig.tight_layout()
