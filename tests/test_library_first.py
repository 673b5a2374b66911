"""The library-first reorganisation: the verbs' logic reachable from Python, one spelling per keyword,
the import layers (see also tests/test_contract.py), and the deprecated names that keep working."""

from __future__ import annotations

import inspect
import warnings

import numpy as np
import pytest

import linbtf


def _quiet(fn, *args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return fn(*args, **kwargs)


# -- vocabulary: rng, k, resume ----------------------------------------------------------------------


def test_resume_defaults_agree_across_experiments():
    from linbtf.experiments import bases, open_questions

    defaults = {m.__name__: inspect.signature(m.run).parameters["resume"].default for m in (bases, open_questions)}
    assert set(defaults.values()) == {False}, defaults


@pytest.mark.parametrize("module", ["bases", "open_questions", "patches", "sparse", "multiplex"])
def test_experiments_say_rng_not_seed(module):
    import importlib

    run = importlib.import_module(f"linbtf.experiments.{module}").run
    params = inspect.signature(run).parameters
    assert "rng" in params and "seed" not in params


def test_demo_says_rng_and_takes_data():
    from linbtf.demo import run_demo

    params = inspect.signature(run_demo).parameters
    assert "rng" in params and "data" in params and "seed" not in params


def test_fit_database_seed_is_deprecated_and_means_rng(small_sampling):
    from linbtf.experiments.bases import fit_database

    db = list(linbtf.synth.iter_database(kinds=("wood",), per_kind=2, size=6, sampling=small_sampling, rng=3))
    new = _quiet(fit_database, db, rank=4, rng=5, progress=False)
    with pytest.warns(DeprecationWarning, match=r"seed=.*use rng="):
        old = fit_database(db, rank=4, seed=5, progress=False)
    for name in new.names:
        np.testing.assert_array_equal(new.models[name].U, old.models[name].U)
    with pytest.raises(TypeError, match="both"):
        fit_database(db, rank=4, rng=5, seed=5, progress=False)


def test_integer_seed_keeps_integers_and_draws_from_generators():
    from linbtf.errors import ArgumentError
    from linbtf.rng import integer_seed, seed_of

    assert integer_seed(7) == 7 and integer_seed(np.int64(3)) == 3
    assert integer_seed(np.random.default_rng(1)) == seed_of(np.random.default_rng(1))
    with pytest.raises(ArgumentError):
        integer_seed(-1)


def test_reconstruct_k_and_its_former_name_basis_size(rng):
    from linbtf.acquisition import sparse as sp

    n, k, m = 40, 6, 9
    U = np.linalg.qr(rng.normal(size=(n, k)))[0]
    B = U @ rng.normal(size=(k, m))
    rows = np.arange(0, n, 3)
    new = _quiet(sp.reconstruct, U, rows, B[rows], method="pinv", k=4)
    with pytest.warns(DeprecationWarning, match=r"basis_size=.*use k="):
        old = sp.reconstruct(U, rows, B[rows], method="pinv", basis_size=4)
    np.testing.assert_array_equal(new, old)
    # the size is used: all 6 vectors reconstruct B exactly, 4 do not (the control)
    full = sp.reconstruct(U, rows, B[rows], method="pinv", k=6)
    assert np.linalg.norm(full - B) / np.linalg.norm(B) < 1e-5 < np.linalg.norm(new - B) / np.linalg.norm(B)


# -- one home for each rule ------------------------------------------------------------------------------


def test_relative_difference_against_numpy_and_its_shape_check(rng):
    from linbtf.errors import ShapeError
    from linbtf.linalg.metrics import relative_difference

    R = rng.normal(size=(3, 17, 11)).astype(np.float32)
    A = R + 0.01 * rng.normal(size=R.shape).astype(np.float32)
    want = np.linalg.norm((A.astype(np.float64) - R).ravel()) / np.linalg.norm(R.astype(np.float64).ravel())
    assert relative_difference(R, A) == pytest.approx(want, rel=1e-12)
    assert relative_difference(R, R) == 0.0
    assert np.isnan(relative_difference(np.zeros(4), np.ones(4)))
    with pytest.raises(ShapeError):
        relative_difference(R, A[:1])


def test_first_negative_moved_to_color_with_a_deprecated_alias():
    from linbtf.color import first_negative
    from linbtf.workflows import comparison

    data = np.ones((2, 3, 4))
    data[1, 2, 1] = -0.5
    assert first_negative(data, ("a", "b")) == ("b", 2, 1, -0.5)
    assert first_negative(np.abs(data), ("a", "b")) is None
    with pytest.warns(DeprecationWarning, match="linbtf.color.first_negative"):
        assert comparison.first_negative(data, ("a", "b")) == ("b", 2, 1, -0.5)


def test_data_sets_come_by_argument_or_environment_only(tmp_path, monkeypatch):
    from linbtf.io import psm

    (tmp_path / "psm" / "psmImages").mkdir(parents=True)
    (tmp_path / "psm" / "psmImages" / "lights.txt").write_text("0\n")
    monkeypatch.delenv("LINBTF_DATA", raising=False)
    monkeypatch.chdir(tmp_path)
    # Negative control: a data folder right here (where the old search looked first) is not found without being named.
    (tmp_path / "shared" / "data").mkdir(parents=True)
    (tmp_path / "shared" / "data" / "psm").symlink_to(tmp_path / "psm")
    assert psm.default_folder() is None
    assert psm.default_folder(root=tmp_path) == tmp_path / "psm"
    monkeypatch.setenv("LINBTF_DATA", str(tmp_path))
    assert psm.default_folder() == tmp_path / "psm"
    assert psm.find_shared_data("rti-lion", "dirs.lp") is None  # named folder, set absent


# -- the verbs' logic from Python ----------------------------------------------------------------------


def test_project_model_is_the_refactorised_projection(wood_small):
    from linbtf.basis import Basis

    m = linbtf.fit(wood_small, 12, channel="logY", method="exact")["logY"]
    basis = Basis(m.U, m.S, wood_small.sampling, channel="logY", meta={"name": "own"})
    model = basis.project_model(wood_small, rank=5)
    B = wood_small.to_color_model("ubo2014").matrix("logY").astype(np.float64)
    P = basis.U.astype(np.float64) @ (basis.U.astype(np.float64).T @ B)
    # Eckart-Young on the projection: the rank-5 model is the best rank-5 approximation of P
    s = np.linalg.svd(P, compute_uv=False)
    cm = model["logY"]
    R = (cm.U * cm.S) @ cm.V.T
    assert np.linalg.norm(P - R) == pytest.approx(np.sqrt(np.sum(s[5:] ** 2)), rel=1e-3)
    assert model.meta == {"projected_on": "own", "basis_size": 12}
    assert cm.norm2 == pytest.approx(np.sum(B**2), rel=1e-6)


# -- the capture files ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def grid_btf():
    from linbtf.sampling import Sampling, ring_directions

    lights, views = ring_directions([20, 50], [3, 4]), ring_directions([0, 40], [1, 1])
    return linbtf.synth.material("wood", 4, sampling=Sampling.tensor(lights, views, name="g7x2"), rng=0)


def test_capture_file_round_trip_and_version(tmp_path, grid_btf):
    import json
    import zipfile

    from linbtf.errors import FormatError
    from linbtf.workflows.multiplex import demultiplex_captures, simulate_captures

    c = simulate_captures(grid_btf, scale=0.5, rng=0)
    path = linbtf.io.write_captures(tmp_path / "c.npz", c)
    back = linbtf.io.read_captures(path)
    for field in ("patterns", "captured", "saturated", "variance", "exposure", "truth"):
        np.testing.assert_array_equal(getattr(back, field), getattr(c, field))
    assert back.sampling == grid_btf.sampling and back.shape == (4, 4) and back.channel == "Y"
    with zipfile.ZipFile(path) as z:
        header = json.loads(np.load(z.open("__linbtf__.npy")).tobytes())
    assert (header["format"], header["version"], header["kind"]) == ("linbtf-npz", 1, "captures")
    # the truth is the BTF's linear Y, view by view
    Y = grid_btf.to_color_model("yuv").matrix("Y")
    np.testing.assert_allclose(back.truth.transpose(1, 0, 2).reshape(Y.shape), Y, rtol=1e-6)
    # demultiplexed: the library's result equals what the file keeps; a wrong kind is refused
    res = demultiplex_captures(back)
    d = linbtf.io.write_captures(tmp_path / "d.npz", res.images)
    np.testing.assert_array_equal(linbtf.io.read_captures(d, kind="demultiplexed").images, res.demultiplexed)
    with pytest.raises(FormatError, match="not a capture file"):
        linbtf.io.read_captures(d, kind="captures")
    # Negative control: another version of the header is refused, naming it
    raw = dict(np.load(path))
    header["version"] = 2
    raw["__linbtf__"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    np.savez(tmp_path / "v2.npz", **raw)
    with pytest.raises(FormatError, match="unsupported format version 2"):
        linbtf.io.read_captures(tmp_path / "v2.npz")


def test_masked_photographs_stay_in_their_image_through_capture_and_demux(tmp_path, grid_btf):
    """simulate and demux keep where the columns lie in the image (meta pixels, image_shape)."""
    from linbtf.workflows.layout import image_layout
    from linbtf.workflows.multiplex import demultiplex_captures, simulate_captures

    pixels = [3, 4, 5, 9, 10, 11, 15, 16, 17, 21, 22, 23, 27, 28, 29, 33]  # 16 pixels of a 6 x 7 image
    masked = linbtf.Btf(
        grid_btf.data, grid_btf.sampling, (1, 16), meta={"pixels": pixels, "image_shape": [7, 6], "masked": True}
    )
    c = linbtf.io.read_captures(linbtf.io.write_captures(tmp_path / "c.npz", simulate_captures(masked, rng=0)))
    d = linbtf.io.write_captures(tmp_path / "d.npz", demultiplex_captures(c).images)
    images = linbtf.io.read(d)
    shape, got = image_layout(images)
    assert shape == (7, 6) and got.tolist() == pixels
    # Control: the images of an unmasked BTF are their own image.
    plain = demultiplex_captures(simulate_captures(grid_btf, rng=0)).images
    assert "pixels" not in plain.meta


def test_headerless_capture_file_still_demultiplexes(tmp_path, grid_btf):
    """A capture file as 'multiplex simulate' wrote it before the format (arrays only) still reads."""
    from linbtf.workflows.multiplex import simulate_captures

    c = simulate_captures(grid_btf, scale=0.5, rng=0)
    np.savez_compressed(
        tmp_path / "old.npz",
        patterns=c.patterns,
        captured=c.captured,
        saturated=c.saturated,
        variance=c.variance,
        exposure=c.exposure,
        truth=c.truth,
        shape=np.array(c.shape),
        channel=np.array("Y"),
    )
    old = linbtf.io.read_captures(tmp_path / "old.npz")
    assert old.sampling is None and old.shape == c.shape
    np.testing.assert_array_equal(old.captured, c.captured)
    from linbtf.errors import FormatError

    with pytest.raises(FormatError, match="multiplex demux"):
        linbtf.io.read(tmp_path / "old.npz")


def test_sparse_reconstruction_from_python_equals_the_verb(tmp_path, wood_small, channel_basis_files):
    import json

    from linbtf.acquisition import sparse as sp
    from linbtf.cli import main
    from linbtf.workflows.sparse import bases_by_channel, errors_against_reference, reconstruct_from_plan

    model = linbtf.fit(wood_small, 8, method="exact")
    files = channel_basis_files(model)
    bases = bases_by_channel([linbtf.io.read(f) for f in files])
    plan = sp.plan_acquisition(bases["logY"], 24, rng=0, progress=False)
    plan.save(tmp_path / "plan.json", embed_sampling=False)
    linbtf.io.write(tmp_path / "w.npz", wood_small)
    res = reconstruct_from_plan(plan, bases, wood_small, method="map")
    assert res.reference is wood_small and res.btf.n == wood_small.n
    errs, comparison = errors_against_reference(res.reference, res.btf)
    import contextlib
    import io as _io

    out = _io.StringIO()
    with contextlib.redirect_stdout(out):
        assert (
            main(
                [
                    "sparse",
                    "reconstruct",
                    "--plan",
                    str(tmp_path / "plan.json"),
                    "--measured",
                    str(tmp_path / "w.npz"),
                    "--basis",
                    *map(str, files),
                    "-o",
                    str(tmp_path / "r.npz"),
                    "--json",
                ]
            )
            == 0
        )
    cli = json.loads(out.getvalue())
    assert cli["relative_error"] == pytest.approx(errs, rel=1e-6)
    assert cli["comparison"]["relative_error"] == pytest.approx(comparison.relative_error, rel=1e-6)
    from linbtf.errors import ArgumentError

    with pytest.raises(ArgumentError, match="two bases for channel"):
        bases_by_channel([bases["logY"], bases["logY"]])


def test_planning_estimate_k_and_its_former_name():
    from linbtf.scale.planning import estimate

    kw = dict(machines=2, disk_rate=1e9, gemm_rate=1e12, worker_memory=2**32, n=500, m=4000, materials=3)
    new = _quiet(estimate, **kw, k=64)
    with pytest.warns(DeprecationWarning, match=r"basis_size=.*use k="):
        old = estimate(**kw, basis_size=64)
    assert new == old
    with pytest.raises(TypeError, match="unexpected"):
        estimate(**kw, size=64)


# -- names that say where things are ---------------------------------------------------------------------

MOVES = {
    **{
        f"linbtf.acquisition.{m}": f"linbtf.acquisition.sparse.{m}"
        for m in ("selection", "conditioning", "plans", "solvers", "baselines", "patches")
    },
    **{
        f"linbtf.acquisition.{m}": f"linbtf.acquisition.multiplex.{m}"
        for m in ("smatrix", "demux", "camera", "denoise")
    },
    "linbtf.compare": "linbtf.similarity",
    "linbtf.report.render": "linbtf.report.sphere",
    "linbtf.linalg.backends.passes": "linbtf.linalg.backends.providers",
}


@pytest.mark.parametrize("old", sorted(MOVES))
def test_moved_module_imports_as_the_new_one_with_a_warning(old):
    import importlib
    import sys

    new = importlib.import_module(MOVES[old])
    sys.modules.pop(old, None)
    with pytest.warns(DeprecationWarning, match=f"module {old} is deprecated: use {MOVES[old]}"):
        got = importlib.import_module(old)
    assert got is new and got.__spec__.name == MOVES[old]  # one module, its own spec kept


def test_moved_modules_leave_no_file_at_the_old_path():
    from pathlib import Path

    root = Path(linbtf.__file__).parent
    for old in MOVES:
        rel = Path(*old.split(".")[1:])
        assert not (root / rel.with_suffix(".py")).exists(), old


def test_synth_render_stays_the_function_beside_the_old_module_path():
    import importlib

    from linbtf.synth import shading

    old = importlib.import_module("linbtf.synth.render")  # a registered proxy: its names warn
    with pytest.warns(DeprecationWarning, match="module linbtf.synth.render is deprecated: use linbtf.synth.shading"):
        assert old.shadow_maps is shading.shadow_maps
    assert linbtf.synth.render is shading.render  # the package's function, not clobbered by the import
    with pytest.raises(AttributeError):
        old.not_there_at_all  # noqa: B018 - the control: only the new module's names


def test_capture_exposure_counts_every_averaged_frame(tmp_path, grid_btf):
    from linbtf.acquisition import multiplex as mx
    from linbtf.workflows.multiplex import simulate_captures

    c = simulate_captures(grid_btf, scale=3, rng=0)  # three averaged frames per capture
    B = grid_btf.to_color_model("yuv").matrix("Y").reshape(2, 7, grid_btf.m)
    *_, total = mx.capture_views(mx.Camera(), B, M=mx.pattern_matrix(7), scale=3, demux=False, rng=0)
    back = linbtf.io.read_captures(linbtf.io.write_captures(tmp_path / "c.npz", c))
    assert back.exposure_seconds == pytest.approx(total) == pytest.approx(3 * c.exposure.sum())
    assert back.summary()["exposure_seconds"] == pytest.approx(total)
