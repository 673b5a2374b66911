import contextlib
import io
import json
import re
from pathlib import Path

import numpy as np
import pytest

from linbtf.demo import run_demo


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    """The demo, run once for the module, with its progress bars captured (tqdm writes to sys.stderr)."""
    out = tmp_path_factory.mktemp("demo")
    bars = io.StringIO()
    with contextlib.redirect_stderr(bars):
        summary = run_demo(out, per_kind=2, size=8, sampling="ubo2003", rank=32, progress=True)
    return out, summary, bars.getvalue()


@pytest.fixture(scope="module")
def demo(demo_run):
    return demo_run[:2]


def test_report_sections_have_a_bar(demo_run):
    """What runs after the fits (minutes at the defaults) is behind a bar naming each section in turn."""
    from linbtf.demo import REPORT_SECTIONS

    bars = demo_run[2]
    redraws = [r for r in re.split(r"[\r\n]", bars) if r.startswith("report:")]
    assert redraws, bars[-500:]
    assert f"{len(REPORT_SECTIONS)}/{len(REPORT_SECTIONS)}" in redraws[-1]
    shown = [name for name in REPORT_SECTIONS if any(name in r for r in redraws)]
    assert shown == list(REPORT_SECTIONS)
    assert "render + fit:" in bars  # the bar before it, as a control that the capture sees bars at all


def test_report_has_every_figure(demo):
    out, _ = demo
    html = (out / "report.html").read_text()
    srcs = re.findall(r'<img src="([^"]+)"', html)
    expected = {"figures/materials.png", "figures/spectrum_logY.png", "figures/common_basis.png"}
    expected |= {f"figures/eigen_abrdfs_{k}.png" for k in ("wood", "leather", "fabric")}
    expected |= {f"figures/reconstruction_{k}.png" for k in ("wood", "leather", "fabric")}
    assert expected <= set(srcs)
    for s in srcs:
        data = (out / s).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 2000


def test_results_json_consistent(demo):
    out, summary = demo
    on_disk = json.loads((out / "results.json").read_text())
    assert on_disk["n"] == 6561 and len(on_disk["materials"]) == 6
    for mat in on_disk["materials"]:
        for ch, nums in mat["channels"].items():
            fitted = nums["relative_error_fitted_rank"]
            # the error predicted by the spectrum equals the error measured against the data
            assert fitted["from_spectrum"] == pytest.approx(fitted["against_data"], rel=5e-3, abs=1e-6)
            errs = [nums["relative_error_at_rank"][k] for k in ("1", "4", "16")]
            assert errs[0] > errs[1] > errs[2]
        assert mat["rgb_psnr_db_at_rank"] > 20
    assert summary["wall_seconds"] > 0


def test_common_basis_section(demo):
    out, summary = demo
    cb = json.loads((out / "results.json").read_text())["common_basis"]
    assert set(cb["kinds"]) == {"wood", "leather", "fabric"}
    for kind, e in cb["kinds"].items():
        assert e["test_materials"] == [f"{kind}-01"]
        assert e["classified_as"] == kind
        # Eckart-Young: no rank-32 model beats the material's own rank-32 SVD; and the best rank-32 model of
        # the projection P B is at least as good as projecting onto the first 16 basis vectors (Pythagoras:
        # ||B - A||^2 = ||B - PB||^2 + ||PB - A||^2 <= ||B - P_16 B||^2)
        assert e["refactored_rank_error"] >= e["reference_error"] * (1 - 1e-4)
        assert e["refactored_rank_error"] <= e["global"]["error_at_size"]["16"] * (1 + 1e-4)


def test_files_section(demo):
    import numpy as np

    from linbtf import io

    out, summary = demo
    files = json.loads((out / "results.json").read_text())["files"]
    half, single = files["files"]["half"], files["files"]["single"]
    # Half precision keeps 11 significant bits: the decoded crop differs by a few half epsilons at most;
    # single precision by float32 rounding. The half file is about half the size.
    assert half["relative_difference"] < 8 * np.finfo(np.float16).eps
    assert single["relative_difference"] < 64 * np.finfo(np.float32).eps < half["relative_difference"]
    assert 0.45 < half["bytes"] / single["bytes"] < 0.55
    model = io.read(out / "models" / f"{files['material']}-half.btf", kind="model")
    assert model.color_model == "ubo2014" and model.ranks["logY"] == summary["rank"]


#: The psm photographs, where the demo looks for them (shared/ beside the repository).
PSM = Path(__file__).resolve().parents[2] / "shared" / "data" / "psm"


@pytest.mark.skipif(
    not (PSM / "psmImages" / "lights.txt").is_file(),
    reason=f"the psm photographs are not at {PSM} (shared/data/psm beside the repository)",
)
def test_files_section_psm(demo):
    from linbtf import io

    out, _ = demo
    files = json.loads((out / "results.json").read_text())["files"]
    assert "psm" in files  # the data is there, so the demo must have used it
    cat = io.load_psm(PSM, "cat")
    assert files["psm"]["pixels"] == cat.m
    for ch in ("R", "G", "B"):
        # Independent reference: the exact SVD of the channel's (12 lights x pixels) matrix, in float64.
        s = np.linalg.svd(cat.matrix(ch).astype(np.float64), compute_uv=False)
        ref = [np.sqrt(np.sum(s[k:] ** 2) / np.sum(s**2)) for k in range(1, 7)]
        got = files["psm"]["relative_error_rank_1_to_6"][ch]
        np.testing.assert_allclose(got, ref, rtol=1e-4, atol=64 * np.finfo(np.float32).eps)  # a float32 fit
        assert all(a > b for a, b in zip(got, got[1:]))
    # Negative control: the comparison tells the channels apart (R's errors are not G's).
    r, g = (np.asarray(files["psm"]["relative_error_rank_1_to_6"][c]) for c in ("R", "G"))
    assert np.abs(r - g).max() > 1e-3


def test_photographs_section(demo):
    """The import -> fit -> export -> compare chain on the psm cat, where the photographs are beside the checkout."""
    from linbtf import io

    out, summary = demo
    if io.psm.default_folder() is None:
        assert summary["photographs"] is None
        return
    ph = summary["photographs"]
    html = (out / "report.html").read_text()
    assert "figures/photographs.png" in html and (out / "photographs" / "maps" / "relative_error.png").is_file()
    e3 = ph["comparisons"][3]["relative_error"]["RGB"]
    e6 = ph["comparisons"][6]["relative_error"]["RGB"]
    # More components never fit worse (Eckart-Young in log Y; in RGB it holds here by a wide margin).
    assert 0 < e6 < e3 < 1


def test_viewer_written_and_linked(demo):
    out, summary = demo
    html = (out / "report.html").read_text()
    assert '<a href="viewer/index.html">' in html
    assert summary["viewer"]["index"] == "viewer/index.html"
    assert (out / "viewer" / "index.html").is_file() and (out / "viewer" / "data" / "reference.js").is_file()
