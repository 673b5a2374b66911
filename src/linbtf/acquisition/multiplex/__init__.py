"""Multiplexed illumination: S-matrix patterns, a camera model, demultiplexing, denoising.

den Brok et al. 2015, section 4.2 (docs/architecture.md section 2.6). Instead of one
light at a time, the sample is lit by patterns of several lights, the rows of
a binary matrix M (p x n); the images under single lights follow from

    M I_single = I_multiplexed                                    (4.2)

with I_single (n x texels) and I_multiplexed (p x texels). The optimal
binary patterns for signal-independent noise are the S-matrices of Harwit and
Sloane (1979), built here from Hadamard codes of three families:

- ``n = 2^k - 1``: the Sylvester Hadamard matrix of order n + 1, normalised,
  without its first row and column, with +1 -> 0 and -1 -> 1;
- primes ``n = 3 (mod 4)``: the circulant of {0} and the quadratic
  non-residues mod n (the complement of the Paley difference set);
- twin-prime products ``n = p (p + 2)``: the circulant of the complement of
  the Stanton-Sprott twin-prime difference set.

Every one satisfies S S^T = (n + 1)/4 (I + J) and has the closed-form inverse
S^-1 = 2/(n + 1) (2 S^T - J). With capture noise of a fixed standard deviation
sigma, each demultiplexed image has noise sigma 2 sqrt(n)/(n + 1), an
improvement by (n + 1)/(2 sqrt(n)) over single-light captures of the same
exposure; with photon (shot) noise the patterns' brighter images are noisier
and the gain shrinks, below 1 when photon noise dominates (Ratner and
Schechner 2007; :func:`predicted_gain`).

The camera simulator (:class:`Camera`, :func:`acquire`) turns expected
radiance into noisy measurements: Poisson photon noise, a full-well limit,
Gaussian read noise, a black level and quantisation by an ADC, with an
exposure time per capture chosen so that nothing saturates, a fixed time, or
an HDR bracket. Demultiplexed images keep the noise the basis cannot model;
:func:`denoise` removes it by projecting onto a basis (the paper's
B_denoised = U U^T B_demultiplexed), by our shrinkage of the coefficients
with a per-coefficient signal prior (``"shrink"``, ``"wiener"``), or, by
default (``"auto"``), by shrinkage inside span U and, per block of texels,
keeping as much of the part outside span U as the evidence says is signal
rather than noise: never worse than the demultiplexed input where the basis
cannot code the material.

This module gathers the public names of :mod:`~linbtf.acquisition.multiplex.smatrix`,
:mod:`~linbtf.acquisition.multiplex.demux`, :mod:`~linbtf.acquisition.multiplex.camera` and
:mod:`~linbtf.acquisition.multiplex.denoise`.

References
----------
.. [1] M. Harwit, N. J. A. Sloane, *Hadamard Transform Optics*, Academic
   Press 1979 (S-matrices, their inverse, the noise gain).
.. [2] N. Ratner, Y. Y. Schechner, "Illumination multiplexing within
   fundamental limits", CVPR 2007 (photon noise).
.. [3] Y. Y. Schechner, S. K. Nayar, P. N. Belhumeur, "Multiplexing for
   optimal lighting", IEEE PAMI 29(8), 2007.
.. [4] R. G. Stanton, D. A. Sprott, "A family of difference sets", Canadian
   J. Math. 10, 1958 (twin-prime difference sets).
.. [5] D. den Brok, C. Steinhausen, M. B. Hullin, R. Klein, "Multiplexed
   acquisition of bidirectional texture functions for materials", SPIE 9398,
   2015.
"""

from __future__ import annotations

from .camera import Camera, Capture, acquire, auto_exposure, capture_views, simulate
from .demux import demultiplex, demultiplexed_variance, predicted_gain, unmixing_matrix
from .denoise import DENOISE_METHODS, denoise
from .smatrix import (
    CONSTRUCTIONS,
    MAX_ORDER,
    best_order,
    block_orders,
    constructions,
    is_s_matrix,
    pattern_matrix,
    s_inverse,
    s_matrix,
    s_matrix_orders,
)

__all__ = [
    "CONSTRUCTIONS",
    "MAX_ORDER",
    "constructions",
    "s_matrix",
    "s_matrix_orders",
    "is_s_matrix",
    "best_order",
    "block_orders",
    "pattern_matrix",
    "s_inverse",
    "unmixing_matrix",
    "demultiplex",
    "demultiplexed_variance",
    "predicted_gain",
    "Camera",
    "Capture",
    "auto_exposure",
    "simulate",
    "acquire",
    "capture_views",
    "DENOISE_METHODS",
    "denoise",
]
