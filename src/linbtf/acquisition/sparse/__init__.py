"""Sparse acquisition: measure a few images, reconstruct the whole BTF from a basis.

den Brok et al. 2015, section 4.1, equation (1); docs/architecture.md section 2.5. With
an orthonormal ABRDF basis U (n x k) and a binary selection M of s rows (the
measured angle pairs), a BTF B (n x m) is filled in from its measured rows
``B~ = M B`` (s x m) as::

    B ~ U (M U)^+ B~                                    (plain, eq. 1)
    B ~ U V diag(sigma / (sigma^2 + lambda)) W^T B~     (Tikhonov, M U = W Sigma V^T)
    B ~ U T A'^T (A' A'^T + alpha I)^-1 B~              (MAP, A' = M U T, T = diag(tau))

The MAP estimate is the posterior mean under a Gaussian prior on the
coefficients, ``x ~ N(0, c diag(tau^2))`` with tau the basis' singular values
(the spread of the training data along each basis vector), and white
measurement noise of variance ``c alpha``; c and alpha are set by maximising
the marginal likelihood of the measured data (type-II maximum likelihood)
unless given.

Choosing M (:func:`select`): the greedy algorithm of Matusik et al. 2003 adds,
one at a time, the angle pair that keeps the condition number kappa(M U)
lowest; the variant of Nielsen, Jensen and Ramamoorthi 2015 scores only a
random set of candidates per step and then refines the selection by local
swaps. A real device measures whole images (every row here is one), and a
dome shoots every light for one camera position: ``groups="view"`` selects
whole camera positions, ``groups="light"`` whole lights.

Apparent BTFs (den Brok, Steinhausen, Hullin, Klein, WSCG 2014): affine
models fitted to clusters of 3 x 3 texel patches (the 9 ABRDFs stacked), the
cluster of each patch chosen from its sparse measurements (smallest residual),
overlapping patches averaged (:func:`train_patches`, :func:`reconstruct_patches`).
The patches are coded over a per-texel ABRDF basis (9 coefficient vectors of
length k instead of 9 ABRDFs of length n), which keeps the models small; the
reconstruction is then exact up to that basis' projection error.

Baselines without a basis: every missing image copied from the nearest
measured angle pair (:func:`nearest_fill`); for one-view data the fits that
RTI users compare against, PTM (Malzbender et al. 2001) and hemispherical
harmonics (Gautron et al. 2004) (:func:`ptm_fill`, :func:`hsh_fill`).

This module gathers the public names of the modules along their seams:
:mod:`~linbtf.acquisition.sparse.selection`, :mod:`~linbtf.acquisition.sparse.conditioning`,
:mod:`~linbtf.acquisition.sparse.plans`, :mod:`~linbtf.acquisition.sparse.solvers`,
:mod:`~linbtf.acquisition.sparse.baselines` and :mod:`~linbtf.acquisition.sparse.patches`.

References
----------
.. [1] W. Matusik, H. Pfister, M. Brand, L. McMillan, "Efficient isotropic
   BRDF measurement", EGSR 2003.
.. [2] J. B. Nielsen, H. W. Jensen, R. Ramamoorthi, "On optimal, minimal BRDF
   sampling for reflectance acquisition", ACM TOG 34(6), 2015.
.. [3] D. den Brok, H. C. Steinhausen, M. B. Hullin, R. Klein, "Patch-based
   sparse reconstruction of material BTFs", Journal of WSCG 22(2), 2014.
.. [4] G. H. Golub, M. Heath, G. Wahba, "Generalized cross-validation as a
   method for choosing a good ridge parameter", Technometrics 21, 1979.
.. [5] P. C. Hansen, "Analysis of discrete ill-posed problems by means of the
   L-curve", SIAM Review 34, 1992.
"""

from __future__ import annotations

from .baselines import BASELINES, fill_btf, hsh_basis, hsh_fill, nearest_fill, ptm_basis, ptm_fill
from .conditioning import condition_number, noise_gain
from .patches import PATCH, PatchModel, reconstruct_patches, train_patches
from .plans import Plan, plan_acquisition
from .selection import SELECT_METHODS, row_groups, select
from .solvers import RECONSTRUCT_METHODS, coefficient_prior, reconstruct, reconstruct_btf

__all__ = [
    "select",
    "reconstruct",
    "reconstruct_btf",
    "coefficient_prior",
    "condition_number",
    "noise_gain",
    "row_groups",
    "Plan",
    "plan_acquisition",
    "nearest_fill",
    "ptm_fill",
    "hsh_fill",
    "ptm_basis",
    "hsh_basis",
    "fill_btf",
    "BASELINES",
    "PatchModel",
    "train_patches",
    "reconstruct_patches",
    "PATCH",
    "SELECT_METHODS",
    "RECONSTRUCT_METHODS",
]
