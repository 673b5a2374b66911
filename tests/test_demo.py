import json
import re

import pytest

from linbtf.demo import run_demo


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    summary = run_demo(out, per_kind=2, size=8, sampling="ubo2003", rank=32, progress=False)
    return out, summary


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
    if "psm" in files:
        errs = files["psm"]["relative_error_rank_1_to_6"]["G"]
        assert all(a > b for a, b in zip(errs, errs[1:]))


def test_viewer_written_and_linked(demo):
    out, summary = demo
    html = (out / "report.html").read_text()
    assert '<a href="viewer/index.html">' in html
    assert summary["viewer"]["index"] == "viewer/index.html"
    assert (out / "viewer" / "index.html").is_file() and (out / "viewer" / "data" / "reference.js").is_file()
