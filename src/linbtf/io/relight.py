"""Reading Relight's web format (``info.json`` + ``plane_j.jpg``) back, evaluated as OpenLIME does.

The format is stated in ``shared/docs/relight-web-format.md``; linbtf writes it
with :func:`linbtf.view.write_relight`. The types read here are the ones linbtf
writes: ``type: "rbf"``, ``colorspace: "mrgb"`` (PCA planes whose basis is
sampled at the ``lights``). A light between the samples is what OpenLIME 1.2.6
(``ShaderRTI.js``, ``AdaptiveRBF``) computes on the CPU before its shader runs:
with ``d_i`` the chord distance from the light to sample ``i``,

.. math::

   \\bar d = \\frac{\\sum_i d_i e^{-\\beta d_i}}{\\sum_i e^{-\\beta d_i}}, \\quad
   w_i = \\frac{e^{-(\\alpha / \\bar d) d_i^2}}{\\sum_j e^{-(\\alpha / \\bar d) d_j^2}},
   \\qquad \\alpha = 8, \\ \\beta = 2,

over all samples (``sigma`` in ``info.json`` is not used by OpenLIME), the
basis at the light is ``sum_i w_i b_i`` and a pixel's display value

    rgb_c = b_{0,c} / 255 + sum_p (q_p / 255 - bias_p) * scale_p * (b_{p,c} - 127) / range_p

(sRGB-encoded, 0-1). :func:`openlime_weights` is that rule, shared with the
writer (which fits its basis to it).
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import numpy as np

from ..errors import FormatError

__all__ = [
    "openlime_weights",
    "RelightFolder",
    "is_relight",
    "read_relight",
    "read_relight_btf",
    "OPENLIME_ALPHA",
    "OPENLIME_BETA",
]

#: OpenLIME's RBF width factor (``new AdaptiveRBF(samples, 8, ...)``).
OPENLIME_ALPHA = 8.0
#: OpenLIME's soft-minimum weight of the mean distance (``this.beta = 2``).
OPENLIME_BETA = 2.0


def openlime_weights(light, samples) -> np.ndarray:
    """OpenLIME 1.2.6's normalised Gaussian weights of the basis samples at query lights.

    Parameters
    ----------
    light : array_like, shape (q, 3) or (3,)
        Unit query directions.
    samples : array_like, shape (d, 3)
        The ``lights`` of ``info.json``.

    Returns
    -------
    ndarray, shape (q, d) or (d,)
        Non-negative, each row summing to 1.
    """
    q = np.asarray(light, dtype=np.float64)
    S = np.asarray(samples, dtype=np.float64).reshape(-1, 3)
    Q = q.reshape(-1, 3)
    d = np.sqrt(((Q[:, None, :] - S[None]) ** 2).sum(-1))  # (q, d) chord distances
    e = np.exp(-OPENLIME_BETA * d)
    mean = (d * e).sum(1) / e.sum(1)
    eps = OPENLIME_ALPHA / np.maximum(mean, 1e-300)
    w = np.exp(-eps[:, None] * d * d)
    w /= w.sum(1, keepdims=True)
    return w[0] if q.ndim == 1 else w


@dataclasses.dataclass
class RelightFolder:
    """A decoded Relight ``rbf``/``mrgb`` folder.

    Attributes
    ----------
    info : dict
        ``info.json`` as read.
    lights : ndarray, shape (d, 3)
    basis : ndarray, shape (P + 1, d, 3)
        Dequantised: row 0 the mean in 0-1, rows 1.. the eigenvectors ``(b - 127) / range``.
    coefficients : ndarray, shape (h, w, P)
        ``(q / 255 - bias) * scale`` (so that their products with the basis are in 0-1).
    """

    info: dict
    lights: np.ndarray
    basis: np.ndarray
    coefficients: np.ndarray
    path: str

    def evaluate(self, light) -> np.ndarray:
        """Display values (sRGB-encoded, 0-1, unclipped) at ``light`` (3,) or (q, 3), as OpenLIME shows them.

        Returns
        -------
        ndarray, shape (h, w, 3) or (q, h, w, 3)
        """
        L = np.asarray(light, dtype=np.float64)
        W = openlime_weights(L.reshape(-1, 3), self.lights)  # (q, d)
        base = np.einsum("qd,pdc->qpc", W, self.basis)  # (q, P + 1, 3)
        with np.errstate(over="ignore", invalid="ignore"):
            v = base[:, None, None, 0, :] + np.einsum("hwp,qpc->qhwc", self.coefficients, base[:, 1:, :])
        if not np.isfinite(v).all():
            raise FormatError(f"{self.path}: its basis, scale and bias decode to values that are not finite")
        return v[0] if L.ndim == 1 else v

    def header(self) -> dict:
        i = self.info
        return {
            "type": i["type"],
            "colorspace": i["colorspace"],
            "width": i["width"],
            "height": i["height"],
            "nplanes": i["nplanes"],
            "lights": len(self.lights),
            "quality": i.get("quality"),
        }


def _info_path(path) -> Path:
    path = Path(path)
    return path / "info.json" if path.is_dir() else path


def is_relight(path) -> bool:
    """A folder with (or a path to) an ``info.json`` that names Relight's fields."""
    p = _info_path(path)
    if p.name != "info.json" or not p.is_file():
        return False
    try:
        info = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError, UnicodeDecodeError):
        return False
    return isinstance(info, dict) and {"type", "colorspace", "nplanes", "materials"} <= set(info)


def _field(info: dict, key: str, path, kind, what: str):
    if key not in info:
        raise FormatError(f"{path}: no field {key!r} ({what})")
    v = info[key]
    if kind is int and (isinstance(v, bool) or not isinstance(v, int)):
        raise FormatError(f"{path}: field {key!r} must be an integer, got {v!r}")
    if kind is list and not isinstance(v, list):
        raise FormatError(f"{path}: field {key!r} must be a list, got {type(v).__name__}")
    return v


def _numbers(v, n: int, path, key: str) -> np.ndarray:
    try:
        a = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError):
        raise FormatError(f"{path}: field {key!r} must hold numbers") from None
    if a.shape != (n,) or not np.isfinite(a).all():
        raise FormatError(f"{path}: field {key!r} must hold {n} finite numbers, has shape {a.shape}")
    return a


def read_relight(path: str | os.PathLike, *, header_only: bool = False):
    """Read a Relight folder (or its ``info.json``) of ``type: "rbf"``, ``colorspace: "mrgb"``.

    With ``header_only``: :meth:`RelightFolder.header`'s dict, the fields checked and the planes'
    sizes read from their headers, nothing decoded.

    Raises
    ------
    FormatError
        A missing or malformed field (named), another type or colour space, or a plane
        image that is missing or of another size.
    """
    from PIL import Image, UnidentifiedImageError

    p = _info_path(path)
    try:
        info = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise FormatError(f"{p}: cannot read ({exc})") from None
    except ValueError as exc:
        raise FormatError(f"{p}: not JSON ({exc})") from None
    if not isinstance(info, dict):
        raise FormatError(f"{p}: not a JSON object")
    kind, space = info.get("type"), info.get("colorspace")
    if (kind, space) != ("rbf", "mrgb"):
        raise FormatError(
            f"{p}: type {kind!r} with colorspace {space!r}; linbtf reads type 'rbf' with "
            "colorspace 'mrgb' (what it writes)"
        )
    w, h = _field(info, "width", p, int, "image width"), _field(info, "height", p, int, "image height")
    P = _field(info, "nplanes", p, int, "number of coefficient planes")
    if not (1 <= w <= 1 << 16 and 1 <= h <= 1 << 16) or not 1 <= P <= 1024:
        raise FormatError(f"{p}: size {w} x {h} or nplanes {P} out of range")
    fmt = info.get("format", "jpg")
    if not isinstance(fmt, str) or fmt not in ("jpg", "png"):
        raise FormatError(f"{p}: field 'format' {fmt!r}; linbtf reads 'jpg' (or 'png') planes")
    raw_lights = _field(info, "lights", p, list, "the basis sample lights of type rbf")
    if not raw_lights or len(raw_lights) % 3:
        raise FormatError(f"{p}: field 'lights' must hold x, y, z triples, has {len(raw_lights)} numbers")
    nd = len(raw_lights) // 3
    lights = _numbers(raw_lights, 3 * nd, p, "lights").reshape(nd, 3)
    if np.abs(np.linalg.norm(lights, axis=1) - 1).max() > 1e-3:
        raise FormatError(f"{p}: field 'lights' holds directions that are not unit vectors")
    basis = _numbers(_field(info, "basis", p, list, "the PCA basis"), (P + 1) * nd * 3, p, "basis")
    if basis.min() < 0 or basis.max() > 255:
        raise FormatError(f"{p}: field 'basis' holds values outside 0 .. 255")
    mats = _field(info, "materials", p, list, "scale, bias and range")
    if len(mats) != 1 or not isinstance(mats[0], dict):
        raise FormatError(f"{p}: field 'materials' must be a list of one object")
    rng, scale, bias = (_numbers(mats[0].get(k), P, p, f"materials[0].{k}") for k in ("range", "scale", "bias"))
    if (rng <= 0).any():
        raise FormatError(f"{p}: materials[0].range must be positive")
    b = basis.reshape(P + 1, nd, 3)
    b = np.concatenate([b[:1] / 255.0, (b[1:] - 127.0) / rng[:, None, None]])
    planes = []
    for j in range(-(-P // 3)):
        f = p.parent / f"plane_{j}.{fmt}"
        try:
            with Image.open(f) as im:
                if im.size != (w, h):
                    raise FormatError(f"{f}: {im.size[0]} x {im.size[1]}, info.json says {w} x {h}")
                if header_only:
                    continue
                im.load()
                planes.append(np.asarray(im.convert("RGB"), dtype=np.float64))
        except FileNotFoundError:
            raise FormatError(f"{f}: missing (nplanes {P} needs {-(-P // 3)} planes)") from None
        except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as exc:
            raise FormatError(f"{f}: not a readable image ({exc})") from None
    if header_only:
        return {
            "type": kind,
            "colorspace": space,
            "width": w,
            "height": h,
            "nplanes": P,
            "lights": nd,
            "quality": info.get("quality"),
        }
    q = np.concatenate(planes, axis=2)[..., :P]
    coef = (q / 255.0 - bias) * scale
    return RelightFolder(info, lights, b, coef, str(p.parent))


def read_relight_btf(path: str | os.PathLike, *, lights=None, max_bytes: int | None = None):
    """A Relight folder as a one-view BTF in linear RGB, evaluated as OpenLIME does at ``lights``.

    Parameters
    ----------
    path : path-like
        The folder or its ``info.json``.
    lights : array_like, shape (d, 3), optional
        Default: the folder's own basis sample lights.
    max_bytes : int, optional
        Refuse a BTF larger than this.

    Returns
    -------
    Btf
        ``color_model="rgb"``: OpenLIME's display values decoded from sRGB, negatives set to 0
        and counted in ``meta["negative_count"]``; the header in ``meta["relight"]``; the view
        linbtf wrote (``info["linbtf"]["view"]``) or the normal; the exposure linbtf wrote the
        values at in ``meta["written_exposure"]`` (None for another writer's folder).
    """
    from ..btf import Btf
    from ..sampling import Sampling
    from .rti import sample_linear

    f = read_relight(path)
    L = f.lights if lights is None else np.asarray(lights, dtype=np.float64).reshape(-1, 3)
    h, w = f.coefficients.shape[:2]
    nbytes = 3 * len(L) * w * h * 4
    if max_bytes is not None and nbytes > max_bytes:
        raise FormatError(
            f"{path}: {w} x {h} pixels at {len(L)} lights is {nbytes / 2**30:.1f} GiB as a BTF, "
            f"over the {max_bytes / 2**30:.1f} GiB limit; use linbtf.io.relight.read_relight"
        )
    data, neg = sample_linear(f.evaluate, L, h * w, path)
    ours = f.info.get("linbtf") if isinstance(f.info.get("linbtf"), dict) else {}
    view = np.asarray(ours.get("view", [0.0, 0.0, 1.0]), dtype=np.float64)
    written_at = ours.get("exposure")  # what linbtf's export scaled linear RGB by (None: another writer's)
    if not (isinstance(written_at, (int, float)) and np.isfinite(written_at) and written_at > 0):
        written_at = None
    if view.shape != (3,) or not np.isfinite(view).all():
        view = np.array([0.0, 0.0, 1.0])
    sampling = Sampling(L, np.tile(view, (len(L), 1)), grid=(len(L), 1), name=f"relight-{len(L)}")
    meta = {
        "layout": "photometric-stereo",
        "source": str(f.path),
        "relight": f.header(),
        "written_exposure": None if written_at is None else float(written_at),
        "negative_count": neg,
        "encoding": "srgb",
        "image_shape": [h, w],
        "frame": "sample (z = normal)",
    }
    return Btf(data, sampling, (h, w), color_model="rgb", name=Path(f.path).name, meta=meta)
