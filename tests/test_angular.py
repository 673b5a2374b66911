"""The smooth angular model (linbtf.render.angular) and its use by evaluate/texture.

References are independent of the code under test: the saddle system of the
RBF + affine smoother built and solved here from its definition (a Gaussian
of the chord distance computed as ``|a - b|^2``, not ``2 - 2 a.b``), a
brute-force leave-one-out (d refits), affine and Lambertian functions that
the affine tail must reproduce, cosine lobes in closed form, the barycentric
:class:`HemisphereInterpolator` as the negative control, and the model's own
dense reconstruction.

Tolerances: a backward-stable solve of the saddle matrix ``M`` loses about
``cond(M) * eps`` relative; where a tolerance is ``k * cond(M) * eps`` it is
that bound with a small safety factor ``k`` (measured: the error is below
``0.4 cond(M) eps`` on the 151 lights of Dome I for every grid candidate).
"""

from __future__ import annotations

import numpy as np
import pytest

import linbtf
from linbtf.color import decode_rgb
from linbtf.errors import SamplingError, ShapeError
from linbtf.render import (
    HemisphereInterpolator,
    PairInterpolator,
    SmoothHemisphere,
    SmoothPairInterpolator,
    evaluate,
    smooth_interpolator,
    texture,
)
from linbtf.render.angular import LAMBDAS, MIN_LIGHTS, SIGMAS, TAILS, loo_error, min_lights, tail_basis
from linbtf.sampling import DOME1_RINGS, Sampling, ring_directions, spherical_to_cartesian

F64 = np.finfo(np.float64).eps
F32 = np.finfo(np.float32).eps


@pytest.fixture(autouse=True, scope="module")
def _one_blas_thread():
    """Small (~150 x 150) solves: BLAS threads only contend on a shared machine (10x slower measured)."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover
        yield
        return
    with threadpool_limits(1):
        yield


# --- independent references -------------------------------------------------------------------


def _ref_kernel(a, b, sigma):
    """Gaussian of the chord distance, from the difference vectors."""
    d2 = ((a[:, None, :] - b[None, :, :]) ** 2).sum(-1)
    return np.exp(-d2 / (2.0 * sigma * sigma))


def _ref_tail(x, tail="affine"):
    """The tails written out: [1, x, y, z] and PTM's quadratic terms in (x, y) after them."""
    one, lx, ly, lz = np.ones(len(x)), x[:, 0], x[:, 1], x[:, 2]
    if tail == "affine":
        return np.column_stack([one, lx, ly, lz])
    assert tail == "quadratic"
    return np.column_stack([one, lx, ly, lz, lx * lx, lx * ly, ly * ly])


def _saddle(x, sigma, lam, tail="affine"):
    d = len(x)
    P = _ref_tail(x, tail)
    t = P.shape[1]
    return np.block([[_ref_kernel(x, x, sigma) + lam * np.eye(d), P], [P.T, np.zeros((t, t))]])


def _ref_fit(x, F, sigma, lam, tail="affine"):
    """alpha (d, r), beta (t, r) of the ridge RBF + polynomial-tail fit, solved from the saddle system."""
    d = len(x)
    t = _ref_tail(x[:1], tail).shape[1]
    sol = np.linalg.solve(_saddle(x, sigma, lam, tail), np.vstack([F, np.zeros((t, F.shape[1]))]))
    return sol[:d], sol[d:]


def _ref_predict(x, alpha, beta, q, sigma, tail="affine"):
    return _ref_kernel(q, x, sigma) @ alpha + _ref_tail(q, tail) @ beta


def _ref_hat(x, sigma, lam, tail="affine"):
    d = len(x)
    alpha, beta = _ref_fit(x, np.eye(d), sigma, lam, tail)
    return _ref_predict(x, alpha, beta, x, sigma, tail)


def _brute_loo(x, blocks, sigma, lam, tail="affine"):
    """Sum over rows i and blocks of ||F_i - f_{-i}(x_i)||^2, refitting without row i."""
    F = np.hstack(blocks)
    total = 0.0
    for i in range(len(x)):
        keep = np.arange(len(x)) != i
        alpha, beta = _ref_fit(x[keep], F[keep], sigma, lam, tail)
        total += float(((F[i] - _ref_predict(x[keep], alpha, beta, x[i : i + 1], sigma, tail)[0]) ** 2).sum())
    return total


def _bary_dense(hemi, q):
    idx, w = hemi.weights(q)
    out = np.zeros((len(q), len(hemi)))
    for a in range(3):
        np.add.at(out, (np.arange(len(q)), idx[:, a]), w[:, a])
    return out


def _sph(theta, phi):
    # spherical_to_cartesian does not broadcast a scalar theta against an array phi (np.stack of
    # unequal shapes), so broadcast here.
    return spherical_to_cartesian(*np.broadcast_arrays(np.asarray(theta, float), np.asarray(phi, float)))


def _random_directions(rng, q, max_theta=np.radians(80), min_theta=0.0):
    theta = np.arccos(rng.uniform(np.cos(max_theta), np.cos(min_theta), q))
    return spherical_to_cartesian(theta, rng.uniform(-np.pi, np.pi, q))


def _lobe(v, r, p):
    return np.maximum(0.0, v @ r.T) ** p


@pytest.fixture(scope="module")
def dome():
    """The 151 lights of Dome I (rings to 75 degrees)."""
    return ring_directions(**DOME1_RINGS)


@pytest.fixture(scope="module")
def split(dome):
    """Every 5th Dome I light held out: 121 fitted, 30 held out."""
    held = np.arange(len(dome)) % 5 == 2
    return dome[~held], dome[held]


@pytest.fixture(scope="module")
def small():
    """37 lights on rings to 45 degrees (a small light set for brute-force checks)."""
    return ring_directions([0, 15, 30, 45], [1, 6, 12, 18], [0, 0, 15, 0])


# --- 1. leave-one-out in closed form -------------------------------------------------------------


class TestLooClosedForm:
    @pytest.mark.parametrize("sigma,lam", [(0.18, 1e-3), (0.35, 1e-1), (1.0, 1.0), (0.5, 1e-2)])
    def test_equals_brute_force(self, small, sigma, lam):
        from linbtf.render.angular import _cardinal

        rng = np.random.default_rng(10)
        F = np.column_stack(
            [
                _lobe(small, spherical_to_cartesian(0.3, 1.0)[None], 8)[:, 0],
                rng.normal(size=len(small)),
                small @ [0.2, -0.4, 1.0],
            ]
        )
        G2 = rng.normal(size=(len(small), 2))
        H = _cardinal(small, sigma, lam)[1]
        # The hat matrix is the one of the saddle system (built independently here).
        np.testing.assert_allclose(
            H, _ref_hat(small, sigma, lam), atol=10 * np.linalg.cond(_saddle(small, sigma, lam)) * F64
        )
        ref = _brute_loo(small, [F, G2], sigma, lam)
        got = loo_error(H, [F, G2])
        np.testing.assert_allclose(got, ref, rtol=1e-10)
        # Negative control: the in-sample residual is not the leave-one-out error.
        insample = sum(float(((B - H @ B) ** 2).sum()) for B in (F, G2))
        assert insample < 0.9 * ref

    def test_chosen_smoother_loo_is_brute_force(self, small):
        F = _lobe(small, spherical_to_cartesian(np.radians([10, 25]), [0.0, 2.0]), 16)
        h = SmoothHemisphere(small, [F[:, :1], F[:, 1:]])
        assert h.smooth
        np.testing.assert_allclose(h.loo, _brute_loo(small, [F], h.sigma, h.lam, h.tail), rtol=1e-10)
        np.testing.assert_allclose(h.scores[(h.tail, h.sigma, h.lam)], h.loo, rtol=0)

    def test_interpolating_smoother_is_inf(self):
        assert loo_error(np.eye(7), [np.ones((7, 2))]) == float("inf")


# --- 2. affine reproduction, Lambertian basis ------------------------------------------------------


class TestAffineReproduction:
    @pytest.mark.parametrize("sigma", SIGMAS)
    @pytest.mark.parametrize("lam", LAMBDAS)
    def test_affine_any_sigma_lam(self, dome, sigma, lam):
        rng = np.random.default_rng(20)
        a, B = rng.normal(size=4), rng.normal(size=(4, 3))
        F = a + dome @ B.T
        # Queries inside the hull (< 75 deg) and outside it (75..90 deg, and below the horizon).
        q = np.vstack(
            [
                _random_directions(rng, 200, np.radians(74)),
                _random_directions(rng, 100, np.radians(90), np.radians(76)),
                _random_directions(rng, 20, np.radians(120), np.radians(95)),
            ]
        )
        h = SmoothHemisphere(dome, sigma=sigma, lam=lam)
        tol = 4 * np.linalg.cond(_saddle(dome, sigma, lam)) * F64 * np.abs(F).max()
        np.testing.assert_allclose(h.weights(q) @ F, a + q @ B.T, atol=tol)

    def test_lambertian_basis_at_held_out_lights(self, split):
        train, held = split
        rng = np.random.default_rng(21)
        # Normals within 10 degrees of z: n . l >= cos(85 deg) > 0 for every light to 75 degrees (lit side).
        n = spherical_to_cartesian(np.radians(rng.uniform(0, 10, 9)), rng.uniform(-np.pi, np.pi, 9))
        rho = rng.uniform(0.1, 0.9, 9)
        assert (np.vstack([train, held]) @ n.T).min() > 0
        F = rho * (train @ n.T)
        h = SmoothHemisphere(train, [F])
        np.testing.assert_allclose(h.weights(held) @ F, rho * (held @ n.T), atol=1e-9)
        # Negative control: n . l is not affine in the azimuthal-equidistant plane, so the
        # barycentric blend misses it (measured 1.6e-2 at worst).
        bary = _bary_dense(HemisphereInterpolator(train), held) @ F
        assert np.abs(bary - rho * (held @ n.T)).max() > 1e-3

    def test_lobe8_smooth_beats_barycentric(self, split):
        # Negative control where the barycentric blend is the reference: a curved lobe.
        train, held = split
        r = spherical_to_cartesian(np.radians([0, 20, 35]), [0.0, 1.0, -2.0])
        F, ref = _lobe(train, r, 8), _lobe(held, r, 8)
        h = SmoothHemisphere(train, [F])
        e_smooth = np.abs(h.weights(held) @ F - ref).max()
        e_bary = np.abs(_bary_dense(HemisphereInterpolator(train), held) @ F - ref).max()
        assert e_smooth < 0.1 * e_bary


# --- 3. cosine lobes ---------------------------------------------------------------------------


class TestCosineLobe:
    # Measured (rng 30, 5 lobe axes within 40 deg of the normal, 121 Dome I lights fitted, 30 held out),
    # max abs held-out error; the lobes peak at 1:
    #   p:        4      8      16     32
    #   smooth: 1.0e-3 3.1e-3 9.4e-3 4.0e-2
    #   bary:   7.8e-2 1.8e-1 2.5e-1 1.6e-1
    # The stated tolerance is 2.5x the measured smooth error.
    TOL = {4: 2.5e-3, 8: 8e-3, 16: 2.5e-2, 32: 1e-1}

    @pytest.mark.parametrize("p", [4, 8, 16, 32])
    def test_held_out(self, split, p):
        train, held = split
        rng = np.random.default_rng(30)
        r = spherical_to_cartesian(np.radians(rng.uniform(0, 40, 5)), rng.uniform(-np.pi, np.pi, 5))
        F, ref = _lobe(train, r, p), _lobe(held, r, p)
        h = SmoothHemisphere(train, [F])
        assert h.smooth and (h.tail, h.sigma, h.lam) in h.scores
        e_smooth = np.abs(h.weights(held) @ F - ref).max()
        e_bary = np.abs(_bary_dense(HemisphereInterpolator(train), held) @ F - ref).max()
        assert e_smooth < self.TOL[p]
        assert e_smooth < e_bary


# --- 4. partition of unity, ridge residual --------------------------------------------------------


class TestRidge:
    def test_partition_of_unity(self, dome):
        rng = np.random.default_rng(40)
        q = np.vstack([_random_directions(rng, 300, np.radians(180)), dome])
        for sigma, lam in [(0.12, 1e-3), (0.5, 1e-2), (1.0, 1e-3), (0.25, 1.0)]:
            w = SmoothHemisphere(dome, sigma=sigma, lam=lam).weights(q)
            tol = 4 * np.linalg.cond(_saddle(dome, sigma, lam)) * F64
            np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=tol)
            # Negative control: the weights are not a convex combination (the kernel part rings).
            assert w.min() < 0

    def test_residual_shrinks_with_lambda(self, small):
        F = _lobe(small, spherical_to_cartesian(np.radians([5, 30]), [0.0, 1.5]), 16)
        res = []
        for lam in (1.0, 1e-1, 1e-2, 1e-3, 1e-5, 1e-7):
            h = SmoothHemisphere(small, sigma=0.25, lam=lam)
            res.append(np.abs(h.weights(small) @ F - F).max())
        assert all(b < a for a, b in zip(res, res[1:])), res
        assert res[-1] < 1e-5 * np.abs(F).max()
        assert res[0] > 1e-2 * np.abs(F).max()  # control: a large ridge does smooth

    def test_residual_is_lam_alpha_at_chosen(self, small):
        rng = np.random.default_rng(41)
        F = _lobe(small, spherical_to_cartesian(np.radians([5, 30]), [0.0, 1.5]), 16) + 0.05 * rng.normal(
            size=(len(small), 2)
        )
        h = SmoothHemisphere(small, [F])
        assert h.smooth and h.lam in LAMBDAS
        alpha, beta = _ref_fit(small, F, h.sigma, h.lam, h.tail)
        cond = np.linalg.cond(_saddle(small, h.sigma, h.lam, h.tail))
        tol = 4 * cond * F64 * np.abs(F).max()
        np.testing.assert_allclose(F - h.weights(small) @ F, h.lam * alpha, atol=tol)
        np.testing.assert_allclose(_ref_tail(small, h.tail).T @ alpha, 0.0, atol=tol)  # the side condition
        # Control: the residual is not zero (the noise is smoothed).
        assert np.abs(h.lam * alpha).max() > 100 * tol


# --- 5. bounded outside the hull -----------------------------------------------------------------


class TestOutsideHull:
    @staticmethod
    def _grid():
        t, p = np.meshgrid(np.radians(np.linspace(0, 89, 90)), np.radians(np.arange(0, 360, 5)))
        return spherical_to_cartesian(t.ravel(), p.ravel())

    @pytest.mark.parametrize("tail", [None, "affine", "quadratic"])
    @pytest.mark.parametrize("name", ["exp", "lobe8", "lobe_low"])
    def test_bounded_and_monotone(self, small, name, tail):
        f = {
            "exp": lambda v: np.exp(2.0 * v[:, 0]),  # increasing along phi = 0 beyond the hull
            "lobe8": lambda v: _lobe(v, np.array([[0.3, 0.0, np.sqrt(1 - 0.09)]]), 8)[:, 0],
            "lobe_low": lambda v: _lobe(v, spherical_to_cartesian(np.radians(60), 0.0)[None], 4)[:, 0],
        }[name]
        F = f(small)[:, None]
        h = SmoothHemisphere(small, [F], tail=tail)  # lights to 45 degrees; tail None: leave-one-out chooses
        # Measured max|f| / max|F| on the hemisphere grid, affine / quadratic tail: 1.67 / 1.67 (exp),
        # 1.00 / 1.77 (lobe8), 1.20 / 1.19 (lobe_low); leave-one-out chose the quadratic tail for all three.
        C = 3.0
        assert np.abs(h.weights(self._grid()) @ F).max() <= C * np.abs(F).max()
        q80 = _sph(np.radians(80), np.radians(np.arange(0, 360, 30)))
        assert np.abs(h.weights(q80) @ F).max() <= C * np.abs(F).max()
        # No ringing: along every azimuth ray beyond the hull (45..89 deg) the total variation is
        # at most 2x the data's range (measured <= 0.73x affine, <= 1.68x quadratic).
        span = F.max() - F.min()
        for phi in np.radians(np.arange(0, 360, 15)):
            ray = (h.weights(spherical_to_cartesian(np.radians(np.linspace(45, 89, 45)), phi)) @ F)[:, 0]
            assert np.abs(np.diff(ray)).sum() <= 2.0 * span
        # Monotone input along phi = 0 beyond the hull stays monotone.
        ray = (h.weights(spherical_to_cartesian(np.radians(np.linspace(45, 89, 45)), 0.0)) @ F)[:, 0]
        if name == "exp":
            assert (np.diff(ray) > 0).all()
        elif name == "lobe8" and h.tail == "affine":
            assert (np.diff(ray) < 0).all()
        elif name == "lobe8":
            # The price of the quadratic tail: a lobe falling off across the lights is continued by a
            # parabola, which turns up again beyond them (a PTM's known failure), bounded by C above.
            assert (np.diff(ray) > 0).any()


# --- 5b. the quadratic tail ---------------------------------------------------------------------


def _quadratic(rng, x, r):
    """r random functions c0 + c1 x + c2 y + c3 z + c4 x^2 + c5 xy + c6 y^2 of unit directions (d, r)."""
    c = rng.normal(size=(7, r))
    lx, ly, lz = x[:, 0, None], x[:, 1, None], x[:, 2, None]
    return c[0] + c[1] * lx + c[2] * ly + c[3] * lz + c[4] * lx**2 + c[5] * lx * ly + c[6] * ly**2


class TestQuadraticTail:
    def test_tails_extend_the_affine_one(self):
        # The kernel reads the longest tail's powers for every set: each tail is a prefix of it.
        longest = max(TAILS.values(), key=len)
        assert all(tuple(longest[: len(p)]) == tuple(p) for p in TAILS.values())
        rng = np.random.default_rng(50)
        x = _random_directions(rng, 20, np.radians(90))
        for tail in TAILS:
            np.testing.assert_allclose(tail_basis(x, tail), _ref_tail(x, tail), rtol=4 * F64, atol=4 * F64)
        with pytest.raises(SamplingError):
            tail_basis(x, "cubic")

    @pytest.mark.parametrize("lam", LAMBDAS)
    @pytest.mark.parametrize("sigma", [0.18, 0.5, 1.0])
    def test_quadratic_reproduced_any_lam(self, small, sigma, lam):
        rng = np.random.default_rng(51)
        F = _quadratic(rng, small, 3)
        q = np.vstack(
            [_random_directions(rng, 100, np.radians(44)), _random_directions(rng, 100, np.radians(90), np.radians(46))]
        )
        ref = _quadratic(np.random.default_rng(51), q, 3)  # the same coefficients at the queries
        h = SmoothHemisphere(small, sigma=sigma, lam=lam, tail="quadratic")
        assert h.tail == "quadratic" and h.G.shape == (len(small) + 7, len(small))
        tol = 4 * np.linalg.cond(_saddle(small, sigma, lam, "quadratic")) * F64 * np.abs(F).max()
        np.testing.assert_allclose(h.weights(q) @ F, ref, atol=tol)
        # Negative control: the affine tail with the same width and ridge does not reproduce it.
        affine = SmoothHemisphere(small, sigma=sigma, lam=lam, tail="affine")
        assert np.abs(affine.weights(q) @ F - ref).max() > 1e-3 * np.abs(ref).max()

    def test_large_lambda_is_the_least_squares_tail(self):
        # 11 lights (a photometric-stereo set): with lambda >> ||K|| <= d the smoother is the
        # least-squares fit of the tail alone, solved here by lstsq; alpha ~ 1/lambda, so the gap is
        # of the order d / lambda.
        rng = np.random.default_rng(52)
        x = _random_directions(rng, 11, np.radians(60), np.radians(10))
        F = rng.normal(size=(11, 4))
        q = _random_directions(rng, 50, np.radians(85))
        lam = max(LAMBDAS)
        for tail in TAILS:
            P = _ref_tail(x, tail)
            ref = _ref_tail(q, tail) @ np.linalg.lstsq(P, F, rcond=None)[0]
            got = SmoothHemisphere(x, sigma=0.5, lam=lam, tail=tail).weights(q) @ F
            np.testing.assert_allclose(got, ref, atol=10 * len(x) / lam * np.abs(ref).max())
            # Control: a small ridge weight is not the least-squares fit.
            small_lam = SmoothHemisphere(x, sigma=0.5, lam=min(LAMBDAS), tail=tail).weights(q) @ F
            assert np.abs(small_lam - ref).max() > 1e-2 * np.abs(ref).max()

    def test_loo_picks_quadratic_on_noisy_quadratic(self, small):
        rng = np.random.default_rng(53)
        F = _quadratic(rng, small, 8)
        F += 0.02 * np.abs(F).max() * rng.normal(size=F.shape)
        h = SmoothHemisphere(small, [F])
        assert h.smooth and h.tail == "quadratic"
        # The RBF with an affine tail fits a smooth quadratic nearly as well (measured 1.20 against
        # 1.33, the noise dominating both); the quadratic tail needs no kernel part for it.
        best_affine = min(v for k, v in h.scores.items() if k[0] == "affine")
        assert h.loo < 0.95 * best_affine

    def test_loo_picks_affine_on_noisy_affine(self, small):
        # The quadratic tail reproduces affine data too; its three extra terms only fit noise.
        rng = np.random.default_rng(54)
        F = rng.normal(size=(1, 8)) + small @ rng.normal(size=(3, 8))
        F += 0.02 * np.abs(F).max() * rng.normal(size=F.shape)
        h = SmoothHemisphere(small, [F])
        assert h.smooth and h.tail == "affine"
        best_quadratic = min(v for k, v in h.scores.items() if k[0] == "quadratic")
        assert h.loo < best_quadratic

    def test_loo_of_the_quadratic_tail_is_brute_force(self, small):
        rng = np.random.default_rng(55)
        F = _lobe(small, spherical_to_cartesian(np.radians([10, 25]), [0.0, 2.0]), 16) + 0.01 * rng.normal(
            size=(len(small), 2)
        )
        h = SmoothHemisphere(small, [F[:, :1], F[:, 1:]], tail="quadratic")
        assert h.tail == "quadratic" and {k[0] for k in h.scores} == {"quadratic", "barycentric"}
        for sigma, lam in [(h.sigma, h.lam), (0.25, 1e2), (0.7, 1e-3)]:
            np.testing.assert_allclose(
                h.scores[("quadratic", sigma, lam)], _brute_loo(small, [F], sigma, lam, "quadratic"), rtol=1e-9
            )

    def test_wide_blocks_score_as_their_columns(self, small):
        # Blocks wider than the light set are compressed to one d x d factor of their Gram matrix:
        # the scores equal loo_error over the blocks themselves.
        from linbtf.render.angular import _cardinal

        rng = np.random.default_rng(56)
        blocks = [rng.normal(size=(len(small), 30)) + _quadratic(rng, small, 30) for _ in range(3)]
        h = SmoothHemisphere(small, blocks)
        for key in [(h.tail, h.sigma, h.lam), ("affine", 0.35, 1e-2), ("quadratic", 1.0, 1e4)]:
            ref = loo_error(_cardinal(small, key[1], key[2], key[0])[1], blocks)
            np.testing.assert_allclose(h.scores[key], ref, rtol=1e-10)

    def test_min_lights_per_tail(self):
        rng = np.random.default_rng(57)
        x = _random_directions(rng, min_lights("quadratic"), np.radians(60))
        F = rng.normal(size=(len(x), 2))
        assert min_lights("affine") == MIN_LIGHTS == 6 and min_lights("quadratic") == 9
        assert {k[0] for k in SmoothHemisphere(x, [F]).scores} == {"affine", "quadratic", "barycentric"}
        one_less = SmoothHemisphere(x[:-1], [F[:-1]])
        assert {k[0] for k in one_less.scores} == {"affine", "barycentric"}
        # A fixed quadratic smoother on too few lights keeps the barycentric blend, as the affine one does.
        assert not SmoothHemisphere(x[:-1], sigma=0.3, lam=0.1, tail="quadratic").smooth
        with pytest.raises(SamplingError):
            SmoothHemisphere(x, sigma=0.3, lam=0.1, tail="cubic")

    def test_to_dict_records_the_tail(self, small):
        h = SmoothHemisphere(small, sigma=0.3, lam=0.1, tail="quadratic")
        d = h.to_dict()
        assert (
            d["kind"] == "rbf" and d["tail"] == "quadratic" and np.asarray(d["G"]).shape == (len(small) + 7, len(small))
        )
        assert SmoothHemisphere(small, sigma=0.3, lam=0.1).to_dict()["tail"] == "affine"


# --- the barycentric blend as a leave-one-out candidate ---------------------------------------


def _brute_bary_loo(x, blocks):
    """Each light predicted by the barycentric blend of a triangulation of the others."""
    total = 0.0
    for i in range(len(x)):
        others = np.delete(np.arange(len(x)), i)
        w = _bary_dense(HemisphereInterpolator(x[others]), x[i : i + 1])[0]
        total += sum(float(((B[i] - w @ B[others]) ** 2).sum()) for B in blocks)
    return total


class TestBarycentricCandidate:
    @staticmethod
    def _sparse_lobe():
        # 12 random lights (10..60 deg) and a sharp lobe (p = 64) on one of them: too few lights for
        # the RBF to predict a left-out light better than the blend (measured LOO 0.792 vs 0.806).
        rng = np.random.default_rng(0)
        x = spherical_to_cartesian(np.radians(rng.uniform(10, 60, 12)), rng.uniform(-np.pi, np.pi, 12))
        return x, np.maximum(0.0, x @ x[0])[:, None] ** 64

    def test_barycentric_wins_on_a_sparse_sharp_lobe(self):
        x, F = self._sparse_lobe()
        h = SmoothHemisphere(x, [F])
        bary = h.scores[("barycentric", None, None)]
        np.testing.assert_allclose(bary, _brute_bary_loo(x, [F]), rtol=1e-12)
        grid = min(v for k, v in h.scores.items() if k != ("barycentric", None, None))
        assert bary <= grid
        assert not h.smooth and h.tail is None and h.sigma is None and h.lam is None and h.loo == bary
        q = _random_directions(np.random.default_rng(1), 40)
        np.testing.assert_array_equal(h.weights(q), _bary_dense(HemisphereInterpolator(x), q))

    def test_rbf_wins_on_a_dense_lobe(self, split):
        # Control: on 121 dome lights the RBF beats the blend by far.
        train, _ = split
        F = _lobe(train, spherical_to_cartesian(np.radians([10, 30]), [0.0, 2.0]), 8)
        h = SmoothHemisphere(train, [F])
        assert h.smooth and h.loo < 0.1 * h.scores[("barycentric", None, None)]
        np.testing.assert_allclose(h.scores[("barycentric", None, None)], _brute_bary_loo(train, [F]), rtol=1e-12)

    def test_ties_go_to_the_smoother_candidate(self, small, monkeypatch):
        import linbtf.render.angular as angular

        monkeypatch.setattr(angular, "loo_error", lambda H, blocks: 1.0)  # every grid candidate ties
        monkeypatch.setattr(angular.SmoothHemisphere, "_barycentric_loo", lambda self, blocks: 2.0)
        h = SmoothHemisphere(small, [np.ones((len(small), 1))])
        assert (h.tail, h.sigma, h.lam) == ("affine", max(SIGMAS), max(LAMBDAS))


# --- 6. SmoothPairInterpolator ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def ubo_pairs():
    return SmoothPairInterpolator(linbtf.sampling.ubo2003(), sigma=0.35, lam=1e-2)


class TestSmoothPairInterpolator:
    def test_apply_equals_weights_and_shapes(self, ubo_pairs):
        s = ubo_pairs.sampling
        rng = np.random.default_rng(60)
        lq, vq = _random_directions(rng, 64), _random_directions(rng, 64)
        F = rng.normal(size=(s.n, 5))
        rows, w = ubo_pairs.weights(lq, vq)
        assert rows.shape == w.shape == (64, ubo_pairs.width) and ubo_pairs.width == 3 * 81
        assert rows.dtype == np.int64 and w.dtype == np.float64
        np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-10)
        ref = np.einsum("qa,qar->qr", w, F[rows])
        np.testing.assert_allclose(ubo_pairs.apply(F, lq, vq), ref, atol=1e3 * F64 * np.abs(ref).max())
        # Broadcast shapes.
        r2, w2 = ubo_pairs.weights(lq[:10].reshape(2, 5, 3), vq[0])
        assert r2.shape == w2.shape == (2, 5, 243)
        np.testing.assert_allclose(w2.reshape(10, -1), ubo_pairs.weights(lq[:10], vq[0])[1], rtol=0, atol=0)

    def test_measured_view_is_one_hot_and_light_smooth(self, ubo_pairs):
        s = ubo_pairs.sampling
        pi = PairInterpolator(s)
        rng = np.random.default_rng(61)
        lq = _random_directions(rng, 20)
        ref_hemi = SmoothHemisphere(pi.lights[0].directions, sigma=0.35, lam=1e-2)
        for j in (0, 7, 40, 80):
            view = s.view[pi.view_rows[j][0]]
            rows, w = ubo_pairs.weights(lq, view)
            nz = w != 0
            # Every weighted row is measured from view j: the view weight is one-hot.
            assert np.isin(rows[nz], pi.view_rows[j]).all()
            np.testing.assert_allclose(s.view[rows[nz]], np.broadcast_to(view, (nz.sum(), 3)), atol=1e-12)
            dense = np.zeros((20, s.n))
            np.add.at(dense, (np.repeat(np.arange(20), rows.shape[1]), rows.ravel()), w.ravel())
            np.testing.assert_allclose(dense[:, pi.view_rows[j]], ref_hemi.weights(lq), atol=1e-12)
        # Control: between views, more than one view takes part.
        rows, w = ubo_pairs.weights(lq[:1], [0.21, 0.13, 0.97])
        assert len(np.unique(s.view[rows[w != 0]], axis=0)) > 1

    def test_per_view_light_sets(self):
        # Dome II with two turns: two light sets (turned LEDs); each view uses its own.
        s = linbtf.sampling.dome2(turns=2)
        sp = SmoothPairInterpolator(s, sigma=0.25, lam=1e-2)
        # Two turns give two LED sets; the zenith camera is the same view on both turns (its rows
        # hold both turns' LEDs): a third set.
        assert len(sp.lights) == len(np.unique(sp.pairs.view_light_set)) >= 2
        rng = np.random.default_rng(62)
        lq = _random_directions(rng, 16)
        F = rng.normal(size=(s.n, 3))
        for j in [np.flatnonzero(sp.pairs.view_light_set == k)[0] for k in range(len(sp.lights))]:
            rows_j = sp.pairs.view_rows[j]
            view = s.view[rows_j[0]]
            ref = SmoothHemisphere(s.light[rows_j], sigma=0.25, lam=1e-2).weights(lq) @ F[rows_j]
            np.testing.assert_allclose(sp.apply(F, lq, view), ref, atol=1e-10 * np.abs(F).max())
            rows, w = sp.weights(lq, view)
            np.testing.assert_allclose(np.einsum("qa,qar->qr", w, F[rows]), ref, atol=1e-10 * np.abs(F).max())

    def test_single_view(self):
        rng = np.random.default_rng(63)
        lights = _random_directions(rng, 30, np.radians(60))
        s = Sampling.tensor(lights, [[0, 0, 1.0]])
        sp = SmoothPairInterpolator(s, sigma=0.35, lam=1e-3)
        assert sp.width == 30
        rows, w = sp.weights(lights[:4], [0.3, 0.0, 0.95])  # any view: there is only one
        assert rows.shape == (4, 30)
        assert (rows == np.arange(30)).all()
        np.testing.assert_allclose(w, SmoothHemisphere(lights, sigma=0.35, lam=1e-3).weights(lights[:4]), atol=1e-12)

    def test_values_choose_the_smoother(self):
        rng = np.random.default_rng(64)
        lights = _random_directions(rng, 40, np.radians(60))
        s = Sampling.tensor(lights, [[0, 0, 1.0]])
        F = _lobe(lights, spherical_to_cartesian(np.radians([10, 30]), [0.0, 2.0]), 8)
        sp = SmoothPairInterpolator(s, lambda rows: [F[rows]])
        ref = SmoothHemisphere(lights, [F])
        assert (sp.lights[0].tail, sp.lights[0].sigma, sp.lights[0].lam) == (ref.tail, ref.sigma, ref.lam)
        assert sp.lights[0].scores == ref.scores

    def test_refuses_non_sampling(self):
        with pytest.raises(SamplingError):
            SmoothPairInterpolator(np.zeros((4, 3)), sigma=0.3, lam=0.1)


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def test_apply_of_a_list_equals_apply_of_each(ubo_pairs):
    # The list form (a model's channels sharing one computation of the weights) against one call per matrix.
    rng = np.random.default_rng(11)
    Fs = [rng.normal(size=(ubo_pairs.sampling.n, r)) for r in (5, 2, 1)]
    lq = _unit(rng.normal(size=(20, 3)) * [1, 1, 0.3] + [0, 0, 1])
    vq = _unit(rng.normal(size=(20, 3)) * [1, 1, 0.3] + [0, 0, 1])
    together = ubo_pairs.apply(Fs, lq, vq)
    assert isinstance(together, list) and len(together) == 3
    for F, got in zip(Fs, together):
        np.testing.assert_array_equal(got, ubo_pairs.apply(F, lq, vq))


# --- 7. evaluate / texture with method="smooth" -------------------------------------------------


@pytest.fixture(scope="module")
def wood():
    b = linbtf.synth.material("wood", 8, sampling="ubo2003", rng=1)
    return b, linbtf.fit(b, 8)


class TestEvaluateSmooth:
    L, V = np.array([0.31, 0.12, 0.94]), np.array([-0.15, 0.22, 0.96])

    def test_texture_equals_evaluate_model_and_btf(self, wood):
        b, model = wood
        for src in (model, b, model.truncate([6, 2, 1])):
            t = texture(src, self.L, self.V, method="smooth").reshape(-1, 3)
            e = evaluate(src, self.L, self.V, np.arange(b.m), method="smooth")
            np.testing.assert_allclose(e, t, rtol=0, atol=1e3 * F64 * np.abs(t).max())
            # Control: the smooth method is not the barycentric one.
            assert np.abs(texture(src, self.L, self.V).reshape(-1, 3) - t).max() > 1e-6 * np.abs(t).max()

    def test_model_smooth_is_weighted_dense_reconstruction(self, wood):
        _, model = wood
        for src in (model, model.truncate([6, 2, 1])):
            rows, w = smooth_interpolator(model).weights(self.L, self.V)
            dense = src.reconstruct()
            ref = decode_rgb(
                np.einsum("a,cam->mc", w, dense.data[:, rows].astype(np.float64)), dense.color_model, dense.channels
            )
            got = texture(src, self.L, self.V, method="smooth").reshape(-1, 3)
            # float32 reconstruction, summed over 243 weights of magnitude up to a few.
            tol = 1e3 * F32 * np.abs(ref).max()
            np.testing.assert_allclose(got, ref, atol=tol)

    def test_per_channel_ranks(self, wood):
        b, model = wood
        cut = model.truncate([6, 2, 1])
        assert [cut.channels[c].rank for c in cut.channel_names] == [6, 2, 1]
        rng = np.random.default_rng(70)
        lq, vq = _random_directions(rng, 30), _random_directions(rng, 30)
        tx = rng.integers(0, b.m, 30)
        e = evaluate(cut, lq, vq, tx, method="smooth")
        for k in range(0, 30, 7):
            t = texture(cut, lq[k], vq[k], method="smooth").reshape(-1, 3)
            np.testing.assert_allclose(e[k], t[tx[k]], atol=1e3 * F64 * np.abs(t).max())
        # Control: the per-channel cut differs from the full model.
        assert np.abs(e - evaluate(model, lq, vq, tx, method="smooth")).max() > 1e-6

    def test_chosen_candidate_is_argmin(self, wood):
        b, model = wood
        for src in (model, b):
            sp = smooth_interpolator(src)
            assert smooth_interpolator(src) is sp  # cached on the object
            for h in sp.lights:
                grid = {(t, s, lm) for t in TAILS for s in SIGMAS for lm in LAMBDAS}
                # Every grid candidate scored, and the barycentric blend as one more candidate.
                assert set(h.scores) == grid | {("barycentric", None, None)}
                best = min(h.scores.values())
                # The dense ubo2003 light set (81 lights) is smooth enough for the RBF to win.
                assert h.smooth and (h.tail, h.sigma, h.lam) in grid
                assert h.scores[(h.tail, h.sigma, h.lam)] <= best * (1 + 1e-12)
                assert h.loo == h.scores[(h.tail, h.sigma, h.lam)]
                assert h.scores[("barycentric", None, None)] > h.loo

    def test_model_score_is_brute_force_loo_of_US(self, wood):
        # The criterion for a model: U S of every channel over (up to 16, evenly spread) views.
        _, model = wood
        sp = smooth_interpolator(model)
        h = sp.lights[0]
        views = np.flatnonzero(sp.pairs.view_light_set == 0)
        views = views[np.linspace(0, len(views) - 1, 16).round().astype(int)]
        blocks = [
            model.channels[c].U[sp.pairs.view_rows[j]].astype(np.float64) * model.channels[c].S.astype(np.float64)
            for j in views
            for c in model.channel_names
        ]
        x = h.directions
        for tail, sigma, lam in [(h.tail, h.sigma, h.lam), ("affine", 1.0, 1.0), ("quadratic", 0.25, 1e-2)]:
            np.testing.assert_allclose(h.scores[(tail, sigma, lam)], _brute_loo(x, blocks, sigma, lam, tail), rtol=1e-9)


# --- 8. fallbacks and errors ------------------------------------------------------------------


class TestErrors:
    def test_few_lights_fall_back_to_barycentric(self):
        lights = spherical_to_cartesian(np.radians([0, 30, 30, 30, 30]), np.radians([0, 0, 90, 180, 270]))
        assert len(lights) < MIN_LIGHTS
        h = SmoothHemisphere(lights, [np.ones((5, 2))])
        assert not h.smooth and h.tail is None and h.sigma is None and h.lam is None and np.isnan(h.loo)
        q = _random_directions(np.random.default_rng(80), 50)
        np.testing.assert_array_equal(h.weights(q), _bary_dense(HemisphereInterpolator(lights), q))
        assert h.to_dict()["kind"] == "barycentric"
        # Control: six lights are enough for the smooth fit.
        six = np.vstack([lights, spherical_to_cartesian(np.radians(50), 0.5)])
        assert SmoothHemisphere(six, sigma=0.3, lam=0.1).smooth

    def test_sigma_without_lam_few_lights(self):
        lights = spherical_to_cartesian(np.radians([0, 30, 30, 30]), np.radians([0, 0, 120, 240]))
        with pytest.raises(SamplingError):
            SmoothHemisphere(lights, sigma=-0.3)

    def test_sigma_without_lam(self, small):
        with pytest.raises(SamplingError):
            SmoothHemisphere(small, sigma=0.3)
        with pytest.raises(SamplingError):
            SmoothHemisphere(small, [np.ones((len(small), 1))], lam=0.1)
        with pytest.raises(SamplingError):
            SmoothPairInterpolator(linbtf.sampling.ubo2003(), sigma=0.3)

    @pytest.mark.parametrize("sigma,lam", [(-0.3, 0.1), (0.3, 0.0), (np.inf, 0.1), (0.3, np.nan)])
    def test_bad_sigma_lam(self, small, sigma, lam):
        with pytest.raises(SamplingError):
            SmoothHemisphere(small, sigma=sigma, lam=lam)

    def test_bad_shapes(self, small):
        d = len(small)
        with pytest.raises(SamplingError):
            SmoothHemisphere(small[:, :2], sigma=0.3, lam=0.1)
        with pytest.raises(SamplingError):
            SmoothHemisphere(small[0], sigma=0.3, lam=0.1)
        with pytest.raises(SamplingError):
            SmoothHemisphere(np.vstack([small, [[0, 0, 0.0]]]), sigma=0.3, lam=0.1)
        with pytest.raises(SamplingError):
            SmoothHemisphere(np.vstack([small, [[np.nan, 0, 1.0]]]), sigma=0.3, lam=0.1)
        with pytest.raises(SamplingError):
            SmoothHemisphere(small, [np.ones((d + 1, 2))])
        with pytest.raises(SamplingError):
            SmoothHemisphere(small, [np.ones(d)])
        with pytest.raises(SamplingError):
            SmoothHemisphere(small)  # nothing to choose sigma and lam from
        h = SmoothHemisphere(small, sigma=0.3, lam=0.1)
        with pytest.raises(SamplingError):
            h.weights(np.ones((4, 2)))
        with pytest.raises(SamplingError):
            h.weights([[0, 0, 0.0]])

    def test_evaluate_bad_method(self, wood):
        _, model = wood
        with pytest.raises(ShapeError):
            texture(model, [0, 0, 1.0], [0, 0, 1.0], method="rbf")


def test_mitsuba_material_smooth_eval(wood):
    # Material.eval (NumPy, no Mitsuba needed) with method="smooth": the colour through the dense weights of
    # direction_weights and the light cosine interpolated with the same weights in log (ubo2014), computed
    # here from the weights, not through SmoothPairInterpolator.apply as the material does.
    from linbtf.render import direction_weights
    from linbtf.render.mitsuba import Material

    _, model = wood
    rng = np.random.default_rng(5)
    lq = _unit(rng.normal(size=(12, 3)) * [1, 1, 0.3] + [0, 0, 1])
    vq = _unit(rng.normal(size=(12, 3)) * [1, 1, 0.3] + [0, 0, 1])
    uv = rng.random((12, 2))
    cos_out = lq[:, 2]
    included = Material(model, method="smooth", sampler="cosine", cosine="included")
    excluded = Material(model, method="smooth", sampler="cosine", cosine="excluded")
    texels = included.texels(uv)
    rgb = np.stack([evaluate(model, lq[i], vq[i], texels[i], method="smooth") for i in range(12)])
    np.testing.assert_allclose(excluded.eval(lq, vq, uv, cos_out), rgb * cos_out[:, None], rtol=1e-12, atol=0)
    rows, w = direction_weights(model, lq, vq, method="smooth")
    c = np.exp(np.einsum("qa,qa->q", w, np.log(np.clip(model.sampling.light[:, 2], 1e-6, None))[rows]))
    np.testing.assert_allclose(included.eval(lq, vq, uv, cos_out), rgb * (cos_out / c)[:, None], rtol=1e-9, atol=0)
    # Control: the barycentric material gives other values at these unmeasured pairs.
    bary = Material(model, method="interpolate", sampler="cosine", cosine="included")
    assert np.abs(bary.eval(lq, vq, uv, cos_out) - included.eval(lq, vq, uv, cos_out)).max() > 1e-6
