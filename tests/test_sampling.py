import json

import numpy as np
import pytest

from linbtf import sampling as smp
from linbtf.errors import SamplingError
from linbtf.sampling import Sampling


class TestSphericalConversions:
    def test_round_trip(self, rng):
        theta = rng.uniform(0, np.pi / 2, 100)
        phi = rng.uniform(-np.pi, np.pi, 100)
        t2, p2 = smp.cartesian_to_spherical(smp.spherical_to_cartesian(theta, phi))
        np.testing.assert_allclose(t2, theta, atol=1e-12)
        np.testing.assert_allclose(np.angle(np.exp(1j * (p2 - phi))), 0, atol=1e-12)

    def test_reference_values(self):
        np.testing.assert_allclose(smp.spherical_to_cartesian(0, 0), [0, 0, 1], atol=1e-15)
        np.testing.assert_allclose(smp.spherical_to_cartesian(np.pi / 2, np.pi / 2), [0, 1, 0], atol=1e-15)

    def test_phi_half_open_range(self):
        _, phi = smp.cartesian_to_spherical([[-1.0, 0.0, 0.0], [-1.0, -0.0, 0.0]])
        assert np.all(phi >= -np.pi) and np.all(phi < np.pi)


class TestPresets:
    def test_former_name_ubo2014_is_deprecated(self):
        from linbtf.color import COLOR_MODELS

        with pytest.warns(DeprecationWarning, match="'ubo2014' is deprecated: use 'dome1'"):
            old = smp.preset("ubo2014")
        with pytest.warns(DeprecationWarning, match=r"sampling.ubo2014\(\) is deprecated"):
            assert smp.ubo2014() == old
        assert old == smp.dome1() and old.name == "dome1"
        # One name, one thing: "ubo2014" is the colour model, no longer a sampling preset.
        assert "ubo2014" in COLOR_MODELS and "ubo2014" not in smp.PRESETS
        with pytest.warns(DeprecationWarning):
            assert smp.load("ubo2014") == old

    def test_dome1_matches_format_note(self):
        s = smp.dome1()
        assert s.n == 22801 and s.grid == (151, 151)
        dirs = s.light[:151]
        theta = np.rad2deg(smp.cartesian_to_spherical(dirs)[0])
        rings, counts = np.unique(np.round(theta, 6), return_counts=True)
        np.testing.assert_allclose(rings, [0, 11, 23.5, 30, 37.5, 45, 52.5, 60, 67.5, 75])
        assert counts.tolist() == [1, 6, 12, 12, 12, 18, 18, 24, 24, 24]
        # ring 52.5 has offset 7.5 deg: its first azimuth
        phi = np.rad2deg(smp.cartesian_to_spherical(dirs)[1])
        first_525 = np.flatnonzero(np.isclose(theta, 52.5))[0]
        assert phi[first_525] == pytest.approx(7.5)
        assert np.all(phi >= -180) and np.all(phi < 180)

    def test_light_fastest_row_order(self):
        s = smp.dome1()
        dirs = s.light[:151]
        r = np.arange(s.n)
        np.testing.assert_array_equal(s.light, dirs[r % 151])
        np.testing.assert_array_equal(s.view, dirs[r // 151])
        assert s.row(5, 7) == 5 + 151 * 7

    def test_ubo2003(self):
        s = smp.ubo2003()
        assert s.n == 6561 and s.grid == (81, 81)

    def test_dome2_structure(self):
        s = smp.dome2()
        assert s.n == 198 * 11 * 12 == 26136 and s.grid == (198, 132)
        assert np.all(s.light[:, 2] >= 0) and np.all(s.view[:, 2] >= 0)
        assert len(np.unique(np.round(s.light[:198], 9), axis=0)) == 198
        cam_theta = np.rad2deg(s.view_theta[::198][:11])
        np.testing.assert_allclose(cam_theta, np.arange(11) * 7.5, atol=1e-9)

    def test_dome2_turn_is_rotation_about_z(self):
        s = smp.dome2()
        nl, ncam = 198, 11
        for t in (1, 5):
            a = 2 * np.pi * t / 12  # undo the turn
            c, sn = np.cos(a), np.sin(a)
            R = np.array([[c, -sn, 0], [sn, c, 0], [0, 0, 1]])
            base = slice(0, nl * ncam)
            turned = slice(t * nl * ncam, (t + 1) * nl * ncam)
            np.testing.assert_allclose(s.light[turned] @ R.T, s.light[base], atol=1e-12)
            np.testing.assert_allclose(s.view[turned] @ R.T, s.view[base], atol=1e-12)

    def test_unknown_preset(self):
        with pytest.raises(SamplingError, match="unknown sampling preset"):
            smp.preset("ubo1999")


class TestSampling:
    def test_json_round_trip_is_exact(self, tmp_path):
        s = smp.dome2(turns=2)
        smp.save(s, tmp_path / "s.json")
        s2 = smp.load(tmp_path / "s.json")
        assert s2 == s and s2.grid == s.grid and s2.name == s.name

    def test_negative_control_equality(self):
        assert smp.ubo2003() != smp.dome1()
        a = smp.ubo2003()
        b = a.subset(np.arange(a.n))
        assert b != a  # same pairs but no grid: not the same sampling

    def test_load_preset_name(self):
        assert smp.load("ubo2003") == smp.ubo2003()

    def test_arbitrary_pairs_and_subset(self):
        s = Sampling.from_angles([0.1, 0.2, 0.3], [0, 1, 2], [0.0, 0.4, 0.5], [0, -1, 3])
        assert s.n == 3 and s.grid is None
        sub = s.subset([2, 0])
        np.testing.assert_array_equal(sub.light, s.light[[2, 0]])
        sub2 = s.subset(np.array([True, False, True]))
        np.testing.assert_array_equal(sub2.view, s.view[[0, 2]])

    def test_nearest(self):
        s = smp.dome1()
        r = s.row(17, 42)
        assert s.nearest(s.light[r] + 1e-4, s.view[r] - 1e-4) == r

    @pytest.mark.parametrize(
        "light, view, grid, msg",
        [
            ([[0, 0, 2.0]], [[0, 0, 1.0]], None, "unit vectors"),
            ([[0, 0, -1.0]], [[0, 0, 1.0]], None, "upper hemisphere"),
            ([[0, 0, 1.0]], [[0, 0, 1.0], [0, 0, 1.0]], None, "differ in length"),
            ([[0, 0, 1.0], [0, 0, 1.0]], [[0, 0, 1.0], [0, 0, 1.0]], (3, 1), "grid"),
            ([[0, 0, np.nan]], [[0, 0, 1.0]], None, "NaN"),
            ([[0, 1.0]], [[0, 1.0]], None, "shape"),
            (np.zeros((0, 3)), np.zeros((0, 3)), None, "at least one"),
        ],
    )
    def test_bad_input(self, light, view, grid, msg):
        with pytest.raises(SamplingError, match=msg):
            Sampling(light, view, grid=grid)

    @pytest.mark.parametrize(
        "rows, msg", [([], "empty"), ([0, 400], "out of range"), ([0.5], "integers"), (np.ones(3, bool), "mask")]
    )
    def test_bad_rows(self, small_sampling, rows, msg):
        with pytest.raises(SamplingError, match=msg):
            small_sampling.subset(rows)

    def test_bad_json(self, tmp_path):
        p = tmp_path / "bad.json"
        p.write_text("{not json")
        with pytest.raises(SamplingError, match="not valid JSON"):
            smp.load(p)
        p.write_text(json.dumps({"format": "other"}))
        with pytest.raises(SamplingError, match="format"):
            smp.load(p)

    def test_row_needs_grid(self):
        s = Sampling.from_angles([0.1], [0], [0.0], [0])
        with pytest.raises(SamplingError, match="tensor-product"):
            s.row(0, 0)


def test_spherical_to_cartesian_broadcasts_theta_against_phi():
    from linbtf.sampling import spherical_to_cartesian

    # A scalar theta against an array of azimuths (the docstring's "broadcastable"), checked by components.
    v = spherical_to_cartesian(0.5, [0.0, 1.0])
    assert v.shape == (2, 3)
    np.testing.assert_allclose(v[:, 2], np.cos(0.5), rtol=0, atol=1e-15)
    np.testing.assert_allclose(
        v[1], [np.sin(0.5) * np.cos(1.0), np.sin(0.5) * np.sin(1.0), np.cos(0.5)], rtol=0, atol=1e-15
    )
