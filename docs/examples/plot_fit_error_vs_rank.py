"""
Fit a BTF and read its error against rank
==========================================

A BTF is a matrix per colour channel, a row per (light, view) pair and a
column per texel. Its truncated SVD is the best linear model of each rank
(Eckart-Young), so the relative error of every rank follows from the singular
values alone. Here three synthetic materials on the 6,561-pair UBO2003-like
sampling are fitted in the paper's channel, log Y, and their error curves
compared with the error measured against the data at a few ranks.
"""

import matplotlib.pyplot as plt
import numpy as np

import linbtf

s = linbtf.sampling.ubo2003()
fig, ax = plt.subplots(figsize=(6, 4))
for kind in ("wood", "leather", "fabric"):
    btf = linbtf.synth.material(kind, 12, sampling=s, rng=0)       # 12 x 12 texels: 6,561 x 144 per channel
    model = linbtf.fit(btf, 144, channel="logY", method="exact")  # the whole spectrum
    curve = model["logY"].error_curve()                            # relative error at ranks 0, 1, ..., 144
    ranks = np.arange(len(curve))
    (line,) = ax.semilogy(ranks[1:], curve[1:], label=kind)
    for k in (8, 32, 96):
        measured = model.truncate(k).relative_error(btf)["logY"]   # against the data itself
        ax.plot(k, measured, "o", color=line.get_color())
    print(f"{kind}: rank for 1 % error {model['logY'].rank_for_error(0.01)}")
ax.set_xlabel("rank k")
ax.set_ylabel("relative Frobenius error of log Y")
ax.set_title("Error against rank (lines: spectrum, dots: measured)")
ax.legend()
fig.tight_layout()
