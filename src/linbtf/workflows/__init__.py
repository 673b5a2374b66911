"""The everyday workflows on one's own data: photographs in, images and comparisons out.

- :func:`linbtf.io.import_photographs` (in :mod:`linbtf.io.photographs`):
  RTI ``.lp`` folders, photometric-stereo folders, psm lists and multi-view
  captures as a :class:`~linbtf.btf.Btf`;
- :func:`export` (:mod:`.export`): the texture of any (light, view) pair of a
  BTF or a model as PNG (sRGB, stated exposure) or EXR (linear float);
- :func:`compare` (:mod:`.comparison`): two BTFs or models against each other,
  per channel, per texture, per texel, with error maps;
- :func:`evaluate` (:mod:`.evaluate`): fit on some directions, predict the
  held-out ones, PSNR/SSIM/relative error against the RTI and BTF baselines;
- :func:`train_basis_files` (:mod:`.training`): a common basis from files;
- :mod:`.sparse` (:func:`~.sparse.reconstruct_from_plan`) and :mod:`.multiplex`
  (:func:`~.multiplex.simulate_captures`, :func:`~.multiplex.demultiplex_captures`):
  the acquisition verbs' work on files.

Each is what one ``linbtf`` verb calls (``import``, ``export``, ``compare``,
``evaluate``, ``basis train``, ``sparse reconstruct``, ``multiplex simulate|demux``).
"""

from .comparison import Comparison, compare, load_rgb
from .evaluate import Evaluation, evaluate
from .export import Exported, export
from .layout import image_layout, to_image
from .training import train_basis_files

__all__ = [
    "export",
    "Exported",
    "compare",
    "Comparison",
    "load_rgb",
    "image_layout",
    "to_image",
    "train_basis_files",
    "evaluate",
    "Evaluation",
]
