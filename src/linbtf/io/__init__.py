"""Reading and writing BTFs, models and bases: every supported file through one API.

:func:`read` opens any supported file by its content (not its extension) and
returns a :class:`~linbtf.btf.Btf`, a :class:`~linbtf.model.LinearModel` or a
:class:`~linbtf.basis.Basis`; :func:`write` writes one, choosing the format by
``format=`` or the extension (``.npz``, ``.zarr``, ``.btf``). Formats:

- linbtf's ``.npz`` container (:mod:`.npz`) and native Zarr v3 store
  (:mod:`.store`);
- the Bonn UBO2014 ``.btf`` files (:mod:`.ubo`): DFMF and FMF read lazily
  (:func:`open_btf`), DFMF written from any model (:func:`write_dfmf`);
- image sets (:mod:`.imagesets`): angle-named UBO2003/ATRIUM folders or zips
  and image stacks with a ``sampling.json``;
- multiplexed captures and the images demultiplexed from them (:mod:`.captures`:
  :func:`read_captures`, :func:`write_captures`);
- the psm photographs of ``shared/data/psm`` (:func:`load_psm`);
- one's own multi-light photographs: RTI ``.lp`` folders, photometric-stereo
  folders, psm lists, several views (:func:`import_photographs`).

Every error raised on bad input derives from :class:`linbtf.errors.LinbtfError`
and names the file and the field; every write is atomic.
"""

from . import captures, files, images, imagesets, npz, photographs, psm, ubo  # noqa: F401 - submodules as attributes (io.ubo, ...)
from .captures import Captures, Demultiplexed
from .captures import read as read_captures
from .captures import write as write_captures
from .files import convert, detect, read, read_sampling, write
from .imagesets import read_image_set
from .photographs import import_photographs
from .psm import load_psm, psm_objects
from .ubo import UboFile, open_btf, write_dfmf

__all__ = [
    "read",
    "write",
    "read_sampling",
    "convert",
    "detect",
    "open_btf",
    "write_dfmf",
    "UboFile",
    "read_image_set",
    "import_photographs",
    "load_psm",
    "psm_objects",
    "Captures",
    "Demultiplexed",
    "read_captures",
    "write_captures",
]
