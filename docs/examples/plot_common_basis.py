"""
A common basis for several materials
====================================

Section 3 of the paper: fit each training material, then take the leading
left singular vectors of ``[U_1 S_1, U_2 S_2, ...]`` as a basis that codes
new materials of the kind. A held-out material is coded as ``X = U^T B``; its
error against the basis size is compared with its own truncated SVD, the
best any basis of that size can do.
"""

import matplotlib.pyplot as plt

import linbtf
from linbtf.basis import train

s = linbtf.sampling.ubo2003()
woods = linbtf.synth.database(kinds=("wood",), per_kind=4, size=10, sampling=s, rng=0)
training, test = woods[:3], woods[3]

models = [linbtf.fit(b, 64, channel="logY", method="exact") for b in training]
basis = train(models, 160)                                   # 160 eigen-ABRDFs shared by the three
sizes = [4, 8, 16, 32, 64, 96]
coded = basis.projection_error(test, sizes)                  # every size from one product
own = linbtf.fit(test, 96, channel="logY", method="exact")["logY"].error_curve()

fig, ax = plt.subplots(figsize=(6, 4))
ax.semilogy(sizes, coded, "o-", label="common basis of 3 other woods")
ax.semilogy(sizes, [own[k] for k in sizes], "s--", label="the test material's own SVD")
ax.set_xlabel("basis size / rank")
ax.set_ylabel("relative error of log Y")
ax.set_title("A held-out wood coded by a common basis")
ax.legend()
fig.tight_layout()
print(dict(zip(sizes, [round(float(e), 4) for e in coded])))
