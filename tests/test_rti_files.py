"""The RTI community's files: .ptm (PTM 1.2 RGB / LRGB), .rti (CHI's HSH) and Relight folders.

Every file linbtf writes is decoded here by readers written from the formats' own texts (PTM: HP's
"Polynomial Texture Map (.ptm) File Format" 1.2; HSH: CHI's hshfitter layout as RTIViewer reads it;
Relight: shared/docs/relight-web-format.md and OpenLIME 1.2.6's AdaptiveRBF), not by linbtf's
readers, and compared with closed forms and with linbtf's own evaluation of the model.
"""

from __future__ import annotations

import contextlib
import io as _io
import json
import struct

import numpy as np
import pytest
from PIL import Image

import linbtf
from linbtf.cli import main
from linbtf.color import srgb_decode, srgb_encode
from linbtf.errors import LinbtfError
from linbtf.render import texture
from linbtf.sampling import Sampling


def rings(spec, offset=0.0):
    out = []
    for theta, count in spec:
        t = np.radians(theta)
        p = 2 * np.pi * np.arange(count) / count + offset
        out.append(np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.full(count, np.cos(t))], axis=1))
    return np.concatenate(out)


LIGHTS = rings(((0, 1), (20, 8), (40, 12), (60, 16), (75, 12)), offset=0.3)
HELD_OUT = rings(((15, 7), (35, 9), (55, 11), (70, 13)), offset=1.1)


@pytest.fixture(scope="module")
def model():
    s = Sampling(LIGHTS, np.tile([0.0, 0.0, 1.0], (len(LIGHTS), 1)), grid=(len(LIGHTS), 1), name="rti-test")
    return linbtf.fit(linbtf.synth.material("leather", (12, 16), sampling=s, rng=1), 8)


def run(*argv):
    out, err = _io.StringIO(), _io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main([str(a) for a in argv])
        except SystemExit as exc:
            code = exc.code
    return code, out.getvalue(), err.getvalue()


def psnr255(a, b):
    return float(10 * np.log10(255.0**2 / np.mean((np.asarray(a) - np.asarray(b)) ** 2)))


# -- independent readers, from the specifications ----------------------------------------------------


def spec_ptm(raw: bytes, *, bottom_up=True):
    """(format, coefficients (h, w, C, 6) top-down, colour or None) of a PTM 1.2 file, from HP's text."""
    pos, lines = 0, []
    while len(lines) < 6:
        end = raw.index(b"\n", pos)
        lines.append(raw[pos:end].decode().strip())
        pos = end + 1
    assert lines[0] == "PTM_1.2"
    fmt, w, h = lines[1], int(lines[2]), int(lines[3])
    scale = [float(t) for t in lines[4].split()]
    bias = [int(t) for t in lines[5].split()]
    data = raw[pos:]
    C = 3 if fmt == "PTM_FORMAT_RGB" else 1
    coef = np.zeros((h, w, C, 6))
    i = 0
    for c in range(C):  # RGB: a block per channel; LRGB: one luminance block
        for r in range(h):
            y = h - 1 - r if bottom_up else r  # the first stored row is the bottom one
            for x in range(w):
                for k in range(6):
                    coef[y, x, c, k] = (data[i] - bias[k]) * scale[k]
                    i += 1
    color = None
    if fmt == "PTM_FORMAT_LRGB":
        color = np.zeros((h, w, 3))
        for r in range(h):
            y = h - 1 - r if bottom_up else r
            for x in range(w):
                color[y, x] = list(data[i : i + 3])
                i += 3
    assert i == len(data)
    return fmt, coef, color


def spec_ptm_value(coef, color, lu, lv):
    """The PTM's channel values (0-255) at (lu, lv): a0 lu^2 + a1 lv^2 + a2 lu lv + a3 lu + a4 lv + a5."""
    a = coef
    L = a[..., 0] * lu * lu + a[..., 1] * lv * lv + a[..., 2] * lu * lv + a[..., 3] * lu + a[..., 4] * lv + a[..., 5]
    return L if color is None else color * L / 255.0  # LRGB: (h, w, 1) luminance times the colour


def spec_hsh(raw: bytes):
    """(coefficients (h, w, 3, T) top-down, 0-1 units) of an HSH .rti file, from the hshfitter layout."""
    pos, lines = 0, []
    while len(lines) < 3:
        end = raw.index(b"\n", pos)
        line = raw[pos:end].decode().strip()
        pos = end + 1
        if not line.startswith("#"):
            lines.append(line)
    assert lines[0] == "3"
    w, h, bands = map(int, lines[1].split())
    T, basis_type, elem = map(int, lines[2].split())
    assert (bands, basis_type, elem) == (3, 2, 1)
    scale = struct.unpack(f"<{T}f", raw[pos : pos + 4 * T])
    bias = struct.unpack(f"<{T}f", raw[pos + 4 * T : pos + 8 * T])
    data = raw[pos + 8 * T :]
    coef = np.zeros((h, w, 3, T))
    i = 0
    for y in range(h):  # top row first
        for x in range(w):
            for c in range(3):
                for t in range(T):
                    coef[y, x, c, t] = data[i] / 255.0 * scale[t] + bias[t]
                    i += 1
    assert i == len(data)
    return coef


def spec_hsh_weights(l, T):
    """RTIViewer's HSH weights at the unit light l."""
    theta, phi = np.arccos(l[2]), np.arctan2(l[1], l[0])
    ct = np.cos(theta)
    s = np.sqrt(ct - ct * ct)
    w = [
        1 / np.sqrt(2 * np.pi),
        np.sqrt(6 / np.pi) * np.cos(phi) * s,
        np.sqrt(3 / (2 * np.pi)) * (-1 + 2 * ct),
        np.sqrt(6 / np.pi) * s * np.sin(phi),
    ]
    if T == 9:
        w += [
            np.sqrt(30 / np.pi) * np.cos(2 * phi) * (-ct + ct * ct),
            np.sqrt(30 / np.pi) * np.cos(phi) * (-1 + 2 * ct) * s,
            np.sqrt(5 / (2 * np.pi)) * (1 - 6 * ct + 6 * ct * ct),
            np.sqrt(30 / np.pi) * (-1 + 2 * ct) * s * np.sin(phi),
            np.sqrt(30 / np.pi) * (-ct + ct * ct) * np.sin(2 * phi),
        ]
    return np.array(w)


def spec_openlime(folder, light):
    """sRGB 0-1 image of a Relight rbf/mrgb folder at ``light``, as OpenLIME 1.2.6 computes it."""
    info = json.loads((folder / "info.json").read_text())
    P = info["nplanes"]
    S = np.asarray(info["lights"], dtype=np.float64).reshape(-1, 3)
    raw = np.asarray(info["basis"], dtype=np.float64).reshape(P + 1, len(S), 3)
    mat = info["materials"][0]
    basis = np.concatenate([raw[:1] / 255.0, (raw[1:] - 127.0) / np.asarray(mat["range"])[:, None, None]])
    d = np.linalg.norm(S - light, axis=1)
    mean_dist = np.sum(d * np.exp(-2 * d)) / np.sum(np.exp(-2 * d))  # AdaptiveRBF.smoothMinDist, beta 2
    wts = np.exp(-(8.0 / mean_dist) * d * d)  # alpha 8
    wts /= wts.sum()
    base = np.einsum("l,plc->pc", wts, basis)
    planes = np.concatenate(
        [np.asarray(Image.open(folder / f"plane_{j}.jpg").convert("RGB"), dtype=np.float64) for j in range(-(-P // 3))],
        axis=2,
    )[..., :P]
    r = (planes / 255.0 - np.asarray(mat["bias"])) * np.asarray(mat["scale"])
    return base[0] + np.einsum("hwp,pc->hwc", r, base[1:])


# -- PTM ------------------------------------------------------------------------------------------


def test_ptm_bytes_decode_to_the_coefficients_by_the_spec():
    from linbtf.io.rti import encode_ptm

    rng = np.random.default_rng(0)
    a = rng.normal(size=(5, 7, 3, 6)) * [30, 20, 10, 40, 40, 100]
    raw = encode_ptm(a)
    fmt, coef, color = spec_ptm(raw)
    assert fmt == "PTM_FORMAT_RGB" and color is None
    step = (a.reshape(-1, 6).max(0) - np.minimum(a.reshape(-1, 6).min(0), 0)) / 254.0
    assert np.all(np.abs(coef - a) <= step / 2 + 1e-9)  # quantisation: half a step per coefficient
    # Negative control: the rows read top-down (the wrong order) miss by far more than a step.
    _, wrong, _ = spec_ptm(raw, bottom_up=False)
    assert np.abs(wrong - a).max() > 10 * step.max()


def test_ptm_of_an_exact_biquadratic_is_recovered(tmp_path):
    """Display values that are a biquadratic in (lu, lv) per pixel: the fitted file reproduces them."""
    from linbtf.io.rti import write_ptm
    from linbtf.workflows.rtifiles import fit_rti_coefficients

    rng = np.random.default_rng(1)
    a = rng.uniform(-20, 20, (4, 6, 3, 6))
    a[..., 5] += 120
    F = np.stack(
        [
            LIGHTS[:, 0] ** 2,
            LIGHTS[:, 1] ** 2,
            LIGHTS[:, 0] * LIGHTS[:, 1],
            LIGHTS[:, 0],
            LIGHTS[:, 1],
            np.ones(len(LIGHTS)),
        ],
        1,
    )
    display = np.einsum("lt,hwct->lhwc", F, a)
    coef, color = fit_rti_coefficients(display, LIGHTS, "ptm")
    assert color is None and np.allclose(coef, a, atol=1e-9)
    write_ptm(tmp_path / "x.ptm", coef)
    _, dec, _ = spec_ptm((tmp_path / "x.ptm").read_bytes())
    for l in HELD_OUT:
        got = spec_ptm_value(dec, None, l[0], l[1])
        want = np.einsum("t,hwct->hwc", np.array([l[0] ** 2, l[1] ** 2, l[0] * l[1], l[0], l[1], 1]), a)
        assert np.abs(got - want).max() < 0.5  # 6 coefficients within half a step each, |F| <= 1


@pytest.mark.parametrize("fmt", ["ptm", "ptm-lrgb", "rti"])
def test_export_of_a_model_decodes_by_the_spec_to_its_images(model, tmp_path, fmt):
    path = tmp_path / ("m.rti" if fmt == "rti" else "m.ptm")
    code, out, err = run("export", write_model(model, tmp_path), "-o", path, "--format", fmt, "--json")
    assert code == 0, err
    res = json.loads(out)
    raw = path.read_bytes()
    # at the capture's one exposure (linbtf.render.capture_exposure), which the export reports
    want = np.stack([255.0 * srgb_encode(res["exposure"] * texture(model, l, [0, 0, 1.0])) for l in LIGHTS])
    if fmt == "rti":
        coef = spec_hsh(raw)
        got = np.stack([255.0 * np.einsum("t,hwct->hwc", spec_hsh_weights(l, 9), coef) for l in LIGHTS])
    else:
        kind, coef, color = spec_ptm(raw)
        assert kind == ("PTM_FORMAT_RGB" if fmt == "ptm" else "PTM_FORMAT_LRGB")
        got = np.stack([spec_ptm_value(coef, color, l[0], l[1]) for l in LIGHTS])
    p = psnr255(np.clip(got, 0, 255), want)
    # the decoded file is the fit the writer reports, up to 8-bit quantisation (at most ~1 dB here)
    assert p >= res["fit_psnr_db"] - 1.5, (p, res)
    # what the formats' functions reach on this model at its exposure (its 99.5th percentile to white: the
    # highlights a biquadratic cannot follow), measured 26.2 / 22.8 / 31.0 dB: a broken coder falls far below
    assert p >= {"ptm": 24, "ptm-lrgb": 20, "rti": 28}[fmt]
    # Negative control: the images of the lights in another order are far off.
    assert psnr255(np.clip(got, 0, 255)[::-1], want) < p - 5


def write_model(model, d):
    p = d / "model.npz"
    if not p.exists():
        linbtf.io.write(p, model)
    return p


def test_the_exporter_and_the_evaluator_fit_the_same_function(model):
    """evaluate's hsh3 baseline (linbtf's HSH basis) and the .rti writer (RTIViewer's) predict the same."""
    from linbtf.acquisition.sparse.baselines import hsh_basis, light_fit_operator
    from linbtf.io.rti import hsh_rti_basis
    from linbtf.workflows.rtifiles import fit_rti_coefficients

    display = np.stack([255.0 * srgb_encode(texture(model, l, [0, 0, 1.0])) for l in LIGHTS])
    coef, _ = fit_rti_coefficients(display, LIGHTS, "rti")
    ours = 255.0 * np.einsum("qt,hwct->qhwc", hsh_rti_basis(HELD_OUT, 9), coef)
    P = light_fit_operator(hsh_basis(LIGHTS, 3), "hsh3")
    theirs = np.einsum("qt,tl,lhwc->qhwc", hsh_basis(HELD_OUT, 3), P, display)
    assert np.allclose(ours, theirs, atol=1e-8 * 255)
    # Negative control: order 2 spans less.
    P2 = light_fit_operator(hsh_basis(LIGHTS, 2), "hsh2")
    assert np.abs(np.einsum("qt,tl,lhwc->qhwc", hsh_basis(HELD_OUT, 2), P2, display) - ours).max() > 0.1


# -- HSH ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("T", [4, 9])
def test_hsh_weights_and_layout_match_the_spec(T, tmp_path):
    from linbtf.io.rti import hsh_rti_basis, write_hsh

    for l in HELD_OUT:
        assert np.allclose(hsh_rti_basis(l[None], T)[0], spec_hsh_weights(l, T), atol=1e-12)
    rng = np.random.default_rng(T)
    a = rng.normal(size=(3, 5, 3, T)) * 0.3
    a[:2] += np.linspace(0, 1, T)  # top rows differ from the bottom ones
    write_hsh(tmp_path / "x.rti", a)
    got = spec_hsh((tmp_path / "x.rti").read_bytes())
    step = (a.reshape(-1, T).max(0) - a.reshape(-1, T).min(0)) / 255.0
    assert np.all(np.abs(got - a) <= step / 2 + 1e-6)
    assert np.abs(got[::-1] - a).max() > 10 * step.max()  # negative control: flipped rows


# -- reading back through linbtf ------------------------------------------------------------------


@pytest.mark.parametrize("fmt", ["ptm", "ptm-lrgb", "rti"])
def test_linbtf_reads_its_files_as_the_spec_decodes_them(model, tmp_path, fmt):
    from linbtf.io.rti import dome_lights

    path = tmp_path / ("m.rti" if fmt == "rti" else "m.ptm")
    assert run("export", write_model(model, tmp_path), "-o", path, "--format", fmt, "-q")[0] == 0
    btf = linbtf.io.read(path)
    L = dome_lights()
    assert np.allclose(btf.sampling.light, L) and btf.color_model == "rgb" and btf.shape == (12, 16)
    raw = path.read_bytes()
    if fmt == "rti":
        coef = spec_hsh(raw)
        disp = np.stack([np.einsum("t,hwct->hwc", spec_hsh_weights(l, 9), coef) for l in L])
    else:
        _, coef, color = spec_ptm(raw)
        disp = np.stack([spec_ptm_value(coef, color, l[0], l[1]) for l in L]) / 255.0
    want = srgb_decode(np.maximum(disp, 0)).reshape(len(L), -1, 3).transpose(2, 0, 1)
    assert np.allclose(btf.data, want, rtol=1e-5, atol=1e-6)
    assert btf.meta["negative_count"] == int((disp < 0).sum())


def test_info_and_bad_files_are_one_line_errors(model, tmp_path):
    path = tmp_path / "m.ptm"
    assert run("export", write_model(model, tmp_path), "-o", path, "--format", "ptm", "-q")[0] == 0
    code, out, err = run("info", path, "--json")
    assert code == 0, err
    info = json.loads(out)
    assert info["container"] == ".ptm" and info["ptm"]["format"] == "PTM_FORMAT_RGB"
    assert (info["ptm"]["width"], info["ptm"]["height"]) == (16, 12)
    raw = path.read_bytes()
    for name, bad, msg in (
        ("cut.ptm", raw[:-5], "data bytes"),
        ("fmt.ptm", raw.replace(b"PTM_FORMAT_RGB", b"PTM_FORMAT_LUM"), "not supported"),
        ("size.ptm", raw.replace(b"\n16\n", b"\n1x\n", 1), "width"),
    ):
        (tmp_path / name).write_bytes(bad)
        code, out, err = run("info", tmp_path / name)
        assert code == 2 and msg in err and len(err.strip().splitlines()) == 1, err
    code, _, err = run("export", write_model(model, tmp_path), "-o", tmp_path / "y.png", "--format", "rti")
    assert code == 2 and ".rti file" in err


# -- Relight --------------------------------------------------------------------------------------


def test_relight_folder_reads_back_as_openlime_shows_it(model, tmp_path):
    from linbtf.view import write_relight

    write_relight(model, tmp_path / "r", planes=9)
    btf = linbtf.io.read(tmp_path / "r")
    assert np.allclose(btf.sampling.light, LIGHTS) and btf.shape == (12, 16)
    for i in (0, 7, 30):
        want = srgb_decode(np.maximum(spec_openlime(tmp_path / "r", LIGHTS[i]), 0)).reshape(-1, 3).T
        assert np.allclose(btf.data[:, i], want, rtol=1e-5, atol=1e-6)
    # info.json names the folder as well as the folder itself
    assert np.array_equal(linbtf.io.read(tmp_path / "r" / "info.json").data, btf.data)
    info = json.loads((tmp_path / "r" / "info.json").read_text())
    info["type"] = "bilinear"
    (tmp_path / "r" / "info.json").write_text(json.dumps(info))
    with pytest.raises(LinbtfError, match="type 'bilinear'"):
        linbtf.io.read(tmp_path / "r")


def test_rbf_fit_makes_openlime_relight_as_linbtf_does(model, tmp_path):
    """method='smooth': OpenLIME's blend of the samples follows linbtf's smooth model beyond the lights."""
    from linbtf.view import write_relight

    # exposure 1 (the model's values as they are): the fit's accuracy, apart from the capture's exposure rule
    write_relight(model, tmp_path / "plain", planes=12, quality=100, exposure=1.0)
    write_relight(model, tmp_path / "fit", planes=12, quality=100, method="smooth", exposure=1.0)
    scores = {}
    for name in ("plain", "fit"):
        e = json.loads((tmp_path / name / "info.json").read_text())["linbtf"]["exposure"]
        for which, Ls in (("measured", LIGHTS[::3]), ("unmeasured", HELD_OUT)):
            got = np.stack([255.0 * np.clip(spec_openlime(tmp_path / name, l), 0, 1) for l in Ls])
            want = np.stack([255.0 * srgb_encode(e * texture(model, l, [0, 0, 1.0], method="smooth")) for l in Ls])
            scores[name, which] = psnr255(got, want)
    assert scores["fit", "unmeasured"] >= 38.0, scores
    assert scores["fit", "unmeasured"] >= scores["plain", "unmeasured"] + 3.0, scores
    assert scores["fit", "measured"] >= scores["plain", "measured"] + 3.0, scores


@pytest.mark.parametrize("fmt", ["ptm-lrgb", "rti", "relight"])
def test_export_at_a_light_evaluates_the_file_itself(model, tmp_path, fmt):
    """export FILE --light X,Y,Z: the file's own function at that light (not the sampled dome)."""
    src = write_model(model, tmp_path)
    if fmt == "relight":
        path = tmp_path / "r"
        assert run("view", src, "--format", "relight", "--out", path, "-q")[0] == 0
    else:
        path = tmp_path / ("m.rti" if fmt == "rti" else "m.ptm")
        assert run("export", src, "-o", path, "--format", fmt, "-q")[0] == 0
    light = HELD_OUT[5]
    code, _, err = run("export", path, "-o", tmp_path / "x.png", "--light", ",".join(map(str, light)))
    assert code == 0, err
    got = np.asarray(Image.open(tmp_path / "x.png"), dtype=np.float64)
    if fmt == "relight":
        disp = spec_openlime(path, light)
    elif fmt == "rti":
        disp = np.einsum("t,hwct->hwc", spec_hsh_weights(light, 9), spec_hsh(path.read_bytes()))
    else:
        _, coef, color = spec_ptm(path.read_bytes())
        disp = spec_ptm_value(coef, color, light[0], light[1]) / 255.0
    want = np.rint(255.0 * np.clip(disp, 0, 1))
    assert np.abs(got - want).max() <= 1  # one 8-bit code: the sRGB round trip
    # Negative control: the image at another light differs.
    assert run("export", path, "-o", tmp_path / "y.png", "--light", "0,0,1")[0] == 0
    assert np.abs(np.asarray(Image.open(tmp_path / "y.png"), dtype=np.float64) - want).max() > 5


def masked_capture(tmp_path, *, seed: int, low: float, high: float, curve: float = 0.0):
    """Photographs of 12 lights through a mask (a 6 x 9 image, 24 pixels inside), imported: (btf, mask, albedo).

    The codes are ``albedo (0.6 + 0.25 lu + 0.15 lv + curve lu^2)``.
    """
    rng = np.random.default_rng(seed)
    folder = tmp_path / "photos"
    folder.mkdir()
    L = LIGHTS[:12]
    np.savetxt(folder / "light_directions.txt", L)
    albedo = rng.uniform(low, high, (6, 9, 3))
    for i, l in enumerate(L):
        codes = np.rint(albedo * (0.6 + 0.25 * l[0] + 0.15 * l[1] + curve * l[0] ** 2)).astype(np.uint8)
        Image.fromarray(codes).save(folder / f"{i:02d}.png")
    mask = np.zeros((6, 9), np.uint8)
    mask[1:5, 2:8] = 255
    Image.fromarray(mask).save(folder / "mask.png")
    return linbtf.io.import_photographs(folder), mask, albedo


def test_masked_photographs_go_back_into_their_image(tmp_path):
    """A masked capture (columns = the pixels inside the mask) is written as the whole image, black outside."""
    from linbtf.workflows.rtifiles import write_rti_file

    # codes affine in (lu, lv): an exact PTM, up to the PNG's rounding
    btf, mask, albedo = masked_capture(tmp_path, seed=3, low=120, high=250)
    assert btf.shape == (1, 24)
    write_rti_file(btf, tmp_path / "m.ptm", fmt="ptm", exposure=1.0)  # the photographs' own codes
    _, coef, _ = spec_ptm((tmp_path / "m.ptm").read_bytes())
    assert coef.shape[:2] == (6, 9)
    disp = spec_ptm_value(coef, None, 0.0, 0.0)
    step = 255.0 / 254 * 6  # a few quantisation steps of the largest coefficient
    assert np.abs(disp[mask == 0]).max() <= step  # black outside the mask
    # inside: the pixels in their place (0.6 x albedo at lu = lv = 0), within rounding and quantisation
    assert np.abs(disp[mask > 0] - 0.6 * albedo[mask > 0]).max() < 2.0
    assert np.abs(disp[mask > 0] - 0.6 * albedo[::-1][mask > 0]).max() > 10  # negative control: rows flipped


def test_a_scale_beyond_float32_is_an_error_not_infinity(model, tmp_path):
    path = tmp_path / "m.ptm"
    assert run("export", write_model(model, tmp_path), "-o", path, "--format", "ptm", "-q")[0] == 0
    raw = path.read_bytes().split(b"\n")
    raw[4] = b" ".join([b"1e39"] * 6)
    (tmp_path / "big.ptm").write_bytes(b"\n".join(raw))
    with pytest.raises(LinbtfError, match="not finite"):
        linbtf.io.read(tmp_path / "big.ptm")
    code, _, err = run("export", tmp_path / "big.ptm", "-o", tmp_path / "b.png", "--light", "0,0,1")
    assert code == 2 and "not finite" in err


# -- scored as written: the HSH fit's ridge, compare against the capture ---------------------------


def _display(model, lights, exposure):
    return np.stack([255.0 * srgb_encode(exposure * texture(model, l, [0, 0, 1.0])) for l in lights])


def test_an_ill_conditioned_hsh_fit_is_ridged_to_survive_8_bits(model, tmp_path):
    """HSH of order 3 on 12 lights in a cone: least squares does not survive 8-bit coefficients."""
    from linbtf.io.rti import encode_hsh
    from linbtf.workflows.rtifiles import fit_rti_coefficients, write_rti_file

    cone = rings(((0, 1), (10, 4), (25, 7)), offset=0.3)  # HSH condition number in the thousands
    s = Sampling(cone, np.tile([0.0, 0.0, 1.0], (len(cone), 1)), grid=(len(cone), 1), name="cone-12")
    btf = linbtf.synth.material("leather", (12, 16), sampling=s, rng=4)
    d = btf.data.copy()
    d[:, 5, :3] = d.max()  # what photographs hold: a highlight under one light, a shadow under another
    d[:, 7, 40:42] = 0.0
    m = linbtf.Btf(d, s, btf.shape, color_model=btf.color_model)
    res = write_rti_file(m, tmp_path / "c.rti", fmt="rti")
    want = _display(m, cone, res["exposure"])
    weights = np.stack([spec_hsh_weights(l, 9) for l in cone])

    def spec_psnr(raw):  # the file decoded by the spec, at the lights it was fitted to
        got = 255.0 * np.einsum("lt,hwct->lhwc", weights, spec_hsh(raw))
        return psnr255(np.clip(got, 0, 255), want)

    written = spec_psnr((tmp_path / "c.rti").read_bytes())
    assert res["ridge"] > 0 and written == pytest.approx(res["file_psnr_db"], abs=0.01), res
    # Negative control: the least-squares file (ridge 0), decoded by the same spec, is far worse.
    ls, _ = fit_rti_coefficients(want, cone, "rti")
    assert spec_psnr(encode_hsh(ls)) < written - 3, (spec_psnr(encode_hsh(ls)), written)
    # A well-conditioned dome keeps least squares, and its file is within 8 bits of the fit.
    res = write_rti_file(model, tmp_path / "d.rti", fmt="rti")
    assert res["ridge"] == 0 and res["file_psnr_db"] >= res["fit_psnr_db"] - 1.0, res


def test_compare_evaluates_a_function_file_at_the_capture(tmp_path):
    """compare CAPTURE FILE.ptm: the file's function at the capture's lights and masked pixels."""
    from linbtf.workflows import compare

    btf, mask, _ = masked_capture(tmp_path, seed=5, low=60, high=200, curve=0.1)
    path = tmp_path / "m.ptm"
    code, out, err = run("export", linbtf.io.write(tmp_path / "c.npz", btf), "-o", path, "--format", "ptm", "--json")
    assert code == 0, err
    e = json.loads(out)["exposure"]
    # Independently: the spec's decoding at each light, in the capture's pixels, back to linear RGB.
    _, coef, _ = spec_ptm(path.read_bytes())
    disp = np.stack([spec_ptm_value(coef, None, l[0], l[1]) for l in btf.sampling.light]) / 255.0  # (L, 6, 9, 3)
    lin = srgb_decode(np.maximum(disp, 0)) / e  # as the readers decode: negatives 0, no clip at white
    want = lin[:, mask > 0].transpose(2, 0, 1)  # (3, L, 24): the columns are the mask's pixels, row-major
    ref = btf.data.astype(np.float64)
    expect = np.sqrt(((want - ref) ** 2).sum() / (ref**2).sum())
    c = compare(btf, path)
    assert c.relative_error["RGB"] == pytest.approx(expect, rel=1e-4), (c.relative_error, expect)
    assert c.relative_error["RGB"] < 0.05
    # Negative controls: another exposure is refused as a match; a flipped image is far off.
    assert compare(btf, path, exposure=2 * e).relative_error["RGB"] > 0.3
    assert np.sqrt(((lin[:, ::-1][:, mask > 0].transpose(2, 0, 1) - ref) ** 2).sum() / (ref**2).sum()) > 0.1
    with pytest.raises(LinbtfError, match="exposure applies"):
        compare(btf, btf, exposure=1.0)
    # The Relight folder of the masked capture is its image too, and compares the same way.
    from linbtf.view import write_relight

    write_relight(linbtf.fit(btf, 6), tmp_path / "r", planes=9, quality=100)
    info = json.loads((tmp_path / "r" / "info.json").read_text())
    assert (info["width"], info["height"]) == (9, 6)
    assert compare(btf, tmp_path / "r").relative_error["RGB"] < 0.05
    # A function of one image against a capture of another size: one line naming both.
    other = linbtf.Btf(btf.data[:, :, :12], btf.sampling, (3, 4), color_model="rgb")
    code, _, err = run("compare", linbtf.io.write(tmp_path / "o.npz", other), path)
    assert code == 2 and "a 9 x 6 image" in err and "a 4 x 3 image" in err, err


def test_the_rbf_fit_adds_samples_where_the_lights_are_sparse(model, tmp_path):
    """12 lights: OpenLIME's blend of 12 far-apart samples cannot follow linbtf between them; added ones can."""
    from linbtf.view import write_relight

    sparse = rings(((0, 1), (25, 5), (45, 6)), offset=0.3)
    s = Sampling(sparse, np.tile([0.0, 0.0, 1.0], (len(sparse), 1)), grid=(len(sparse), 1), name="sparse-12")
    m = linbtf.fit(linbtf.synth.material("specular", (12, 16), sampling=s, rng=2), 8)  # sharp in the light
    write_relight(m, tmp_path / "plain", planes=12, quality=100, exposure=1.0)
    write_relight(m, tmp_path / "fit", planes=12, quality=100, method="smooth", exposure=1.0)
    info = json.loads((tmp_path / "fit" / "info.json").read_text())
    S = np.asarray(info["lights"]).reshape(-1, 3)
    assert len(S) > 12 and np.allclose(S[:12], sparse)  # the measured lights first, then the added ones
    unmeasured = rings(((15, 5), (35, 7), (60, 8)), offset=1.3)  # between the lights and beyond them
    want = np.stack([255.0 * srgb_encode(texture(m, l, [0, 0, 1.0], method="smooth")) for l in unmeasured])
    got = {
        name: np.stack([255.0 * np.clip(spec_openlime(tmp_path / name, l), 0, 1) for l in unmeasured])
        for name in ("plain", "fit")
    }
    # measured 34.9 against 20.6 dB
    assert psnr255(got["fit"], want) >= psnr255(got["plain"], want) + 8, {k: psnr255(v, want) for k, v in got.items()}
    # Control: a dense dome (the module's 49 lights) gets no added sample.
    write_relight(model, tmp_path / "dense", planes=12, quality=100, method="smooth", exposure=1.0)
    assert len(json.loads((tmp_path / "dense" / "info.json").read_text())["lights"]) == 3 * len(LIGHTS)
