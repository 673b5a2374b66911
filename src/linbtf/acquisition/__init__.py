"""Cheaper acquisition with linear bases (den Brok et al. 2015, section 4).

- :mod:`linbtf.acquisition.sparse`: measure a subset of the angle pairs and
  fill in the rest from a basis (section 4.1).
- :mod:`linbtf.acquisition.multiplex`: light the sample with S-matrix patterns
  of several lights, demultiplex, and denoise by a basis (section 4.2).

The submodules are imported on demand (``from linbtf.acquisition import
multiplex``), so that one of them failing to import cannot break the other.
"""
