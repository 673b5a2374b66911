"""Cheaper acquisition with linear bases (den Brok et al. 2015, section 4): two capabilities, two subpackages.

- :mod:`linbtf.acquisition.sparse`: measure a subset of the angle pairs and
  fill in the rest from a basis (section 4.1), from the modules
  :mod:`~linbtf.acquisition.sparse.selection` (which rows to measure),
  :mod:`~linbtf.acquisition.sparse.conditioning` (kappa and noise gain),
  :mod:`~linbtf.acquisition.sparse.plans` (plans and their files),
  :mod:`~linbtf.acquisition.sparse.solvers` (eq. 1, Tikhonov, MAP around a prior),
  :mod:`~linbtf.acquisition.sparse.baselines` (nearest image, PTM, hemispherical
  harmonics) and :mod:`~linbtf.acquisition.sparse.patches` (apparent BTFs);
- :mod:`linbtf.acquisition.multiplex`: light the sample with S-matrix
  patterns of several lights, demultiplex, and denoise by a basis (section
  4.2), from :mod:`~linbtf.acquisition.multiplex.smatrix`,
  :mod:`~linbtf.acquisition.multiplex.demux`,
  :mod:`~linbtf.acquisition.multiplex.camera` and
  :mod:`~linbtf.acquisition.multiplex.denoise`.

:mod:`~linbtf.acquisition.checks` holds the argument checks both share. The
subpackages are imported on demand (``from linbtf.acquisition import
multiplex``), so that one of them failing to import cannot break the other.

The modules lay flat in this package before 0.2.0; their old paths
(``linbtf.acquisition.selection``, ...) still import, as the same modules, with
a DeprecationWarning (:func:`linbtf.deprecation.moved_modules`).
"""

from ..deprecation import moved_modules

#: The flat modules of 0.1 and the subpackage each now lives in.
MOVED = {
    **{name: "sparse" for name in ("selection", "conditioning", "plans", "solvers", "baselines", "patches")},
    **{name: "multiplex" for name in ("smatrix", "demux", "camera", "denoise")},
}
moved_modules({f"{__name__}.{name}": f"{__name__}.{side}.{name}" for name, side in MOVED.items()})
