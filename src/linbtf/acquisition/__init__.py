"""Cheaper acquisition with linear bases (den Brok et al. 2015, section 4).

Two entry points gather the public names:

- :mod:`linbtf.acquisition.sparse`: measure a subset of the angle pairs and
  fill in the rest from a basis (section 4.1), from the modules
  :mod:`~linbtf.acquisition.selection` (which rows to measure),
  :mod:`~linbtf.acquisition.conditioning` (kappa and noise gain),
  :mod:`~linbtf.acquisition.plans` (plans and their files),
  :mod:`~linbtf.acquisition.solvers` (eq. 1, Tikhonov, MAP around a prior),
  :mod:`~linbtf.acquisition.baselines` (nearest image, PTM, hemispherical
  harmonics) and :mod:`~linbtf.acquisition.patches` (apparent BTFs);
- :mod:`linbtf.acquisition.multiplex`: light the sample with S-matrix
  patterns of several lights, demultiplex, and denoise by a basis (section
  4.2), from :mod:`~linbtf.acquisition.smatrix`,
  :mod:`~linbtf.acquisition.demux`, :mod:`~linbtf.acquisition.camera` and
  :mod:`~linbtf.acquisition.denoise`.

The submodules are imported on demand (``from linbtf.acquisition import
multiplex``), so that one of them failing to import cannot break the other.
"""
