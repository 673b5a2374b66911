"""Writing the viewer folder: ``index.html`` and its data scripts, usable from ``file://``.

Browsers refuse ``fetch()`` and module imports from ``file://`` pages, so nothing is
fetched: the model's arrays are base64 text in classic ``<script>`` files
(``data/*.js``, each setting a field of ``window.LINBTF``), and the page's ES modules
(``web/*.js`` in the package, plain and unbundled) are mapped by an import map to
``data:`` URLs of their own text. The same folder works served over HTTP.
"""

from __future__ import annotations

import base64
import json
import os
from importlib import resources
from pathlib import Path

from .._atomic import atomic_write
from ..btf import Btf
from ..errors import ArgumentError, ShapeError
from ..model import LinearModel, check_fit_ranks, fit
from ..render import capture_exposure, record_smooth_choice
from .packing import Packed, pack

__all__ = ["write_viewer", "as_model", "MODULES"]

#: The page's ES modules (``web/``), imported as ``linbtf-viewer/NAME``.
MODULES = ("main.js", "directions.js", "geometry.js", "renderer.js", "state.js", "widgets.js")


def as_model(source, rank) -> LinearModel:
    """A model to show: ``source`` itself (cut to ``rank``: an int, each channel at most that, or one
    per channel, :meth:`LinearModel.channel_ranks`), or a BTF fitted at ``rank`` (per channel: fitted
    at the largest, then cut)."""
    per_channel = isinstance(rank, (list, tuple))
    if isinstance(source, Btf):
        if rank is None:
            raise ShapeError(f"{source.name!r} is a BTF: give the rank to fit it at (--rank)")
        if not per_channel:
            return record_smooth_choice(fit(source, rank), source)
        check_fit_ranks(rank)  # before the fit (fit's colour model, ubo2014)
        return record_smooth_choice(fit(source, max(rank)), source).truncate(rank)
    if not isinstance(source, LinearModel):
        raise ShapeError(f"the viewer shows a LinearModel or a Btf, not a {type(source).__name__}")
    if rank is None:
        return source
    source.channel_ranks(rank)  # refused before any work: below 1, beyond the model, a count that differs
    return source.truncate(rank)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_file(path: Path, content: str | bytes) -> None:
    """Write ``content`` atomically, with the permissions the umask allows (not mkstemp's 0600)."""
    with atomic_write(path, "w" if isinstance(content, str) else "wb") as fh:
        fh.write(content)
    # mkstemp creates 0600 files; a written page is meant to be read like any other file.
    os.chmod(path, 0o666 & ~_umask())


def _data_script(field: str, value) -> str:
    payload = (
        json.dumps(value, separators=(",", ":"))
        if field == "meta"
        else json.dumps(base64.b64encode(value.tobytes()).decode("ascii"))
    )
    return f"(window.LINBTF = window.LINBTF || {{}}).{field} = {payload};\n"


def _index_html(fields) -> str:
    web = resources.files(__package__) / "web"
    imports = {
        f"linbtf-viewer/{name}": "data:text/javascript;base64,"
        + base64.b64encode((web / name).read_bytes()).decode("ascii")
        for name in MODULES
    }
    importmap = f'<script type="importmap">{json.dumps({"imports": imports})}</script>'
    scripts = "\n".join(f'<script src="data/{f}.js"></script>' for f in fields)
    html = (web / "index.html").read_text(encoding="utf-8")
    return html.replace("<!--IMPORTMAP-->", importmap).replace("<!--DATA-->", scripts)


def write_viewer(
    source, out, *, rank: int | None = None, precision: str = "u16", reference: Btf | None = None, presets: int = 24
) -> tuple[Path, Packed]:
    """Write the relighting viewer of a model or BTF into the folder ``out``.

    Parameters
    ----------
    source : LinearModel or Btf
        A BTF is fitted first (in the paper's colour space) at ``rank``.
    out : path-like
        The folder (created; the viewer's own files in it are replaced).
    rank : int, optional
        Components shown (the model is cut to it); required for a BTF.
    precision : {"u16", "u8", "f16"}
        Coefficient encoding (:data:`linbtf.view.packing.PRECISIONS`).
    reference : Btf, optional
        The measured BTF, shown side by side with the model and their difference
        (default: ``source`` itself when it is a BTF).
    presets : int
        Measured pairs offered as presets (and kept from ``reference``).

    Returns
    -------
    index : Path
        ``out/index.html``.
    packed : Packed
        What was written (sizes: :meth:`Packed.bytes_per_texel`).
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ArgumentError(f"{out} exists and is not a folder")
    model = as_model(source, rank)
    if reference is None and isinstance(source, Btf):
        reference = source  # a BTF given as the source is its own measurement
    # The exposure of the source as given (a BTF: its measurements; a model: before truncation): the one
    # `linbtf export` of the same file uses.
    packed = pack(model, precision=precision, reference=reference, presets=presets, exposure=capture_exposure(source))
    fields = {"meta": packed.meta, "basis": packed.basis, "coef": packed.coef}
    if packed.reference is not None:
        fields["reference"] = packed.reference
    if packed.mask is not None:
        fields["mask"] = packed.mask
    for field, value in fields.items():
        write_file(out / "data" / f"{field}.js", _data_script(field, value))
    for field in ("reference", "mask"):
        stale = out / "data" / f"{field}.js"
        if field not in fields and stale.exists():
            stale.unlink()  # an earlier run's file would not match this model
    index = out / "index.html"
    write_file(index, _index_html(fields))
    return index, packed
