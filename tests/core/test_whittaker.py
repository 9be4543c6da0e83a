"""The Whittaker smoother in the sine basis (hns_core.kinematics.whittaker), against independent solutions:
exact rational arithmetic, LAPACK's banded Cholesky solve of I + λDᵀD, and the dense hat
matrix; and the structural facts the method rests on."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest
from scipy import fft, linalg

from hns_core.kinematics import whittaker as wh
from hns_core.kinematics.whittaker import Whittaker, difference_stencil

ORDERS = (2, 3, 4)


def penalty(n: int, m: int) -> np.ndarray:
    """DᵀD, dense, from numpy's own differences."""
    D = np.diff(np.eye(n), n=m, axis=0)
    return D.T @ D


def banded_solve(y: np.ndarray, lam: float, m: int) -> np.ndarray:
    """(I + λDᵀD) z = y by LAPACK's banded Cholesky (the method this module replaces)."""
    n = y.shape[0]
    A = np.eye(n) + lam * penalty(n, m)
    ab = np.zeros((m + 1, n))
    for off in range(m + 1):
        ab[m - off, off:] = np.diagonal(A, off)
    return linalg.solveh_banded(ab, y, check_finite=False)


def exact_solve(y: np.ndarray, lam: float, m: int) -> list[Fraction]:
    """(I + λDᵀD) z = y in exact rational arithmetic (banded Gaussian elimination), y and λ
    taken as the exact binary fractions they are."""
    n = y.shape[0]
    P = np.rint(penalty(n, m)).astype(int)
    L = Fraction(lam)
    A = [{j: L * int(P[i, j]) + (1 if i == j else 0) for j in range(max(0, i - m), min(n, i + m + 1))}
         for i in range(n)]
    b = [Fraction(float(v)) for v in y]
    for k in range(n):
        for i in range(k + 1, min(n, k + m + 1)):
            f = A[i].get(k, 0) / A[k][k]
            if f:
                for j in range(k, min(n, k + 2 * m + 1)):
                    A[i][j] = A[i].get(j, 0) - f * A[k].get(j, 0)
                b[i] -= f * b[k]
    z = [Fraction(0)] * n
    for i in range(n - 1, -1, -1):
        z[i] = (b[i] - sum(A[i].get(j, 0) * z[j] for j in range(i + 1, min(n, i + 2 * m + 1)))) / A[i][i]
    return z


def signals(n: int, seed: int = 0) -> np.ndarray:
    """Three columns like angles from video: a trend plus slow movement plus noise, and a
    nearly constant one."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 100.0
    return np.column_stack([0.2 * np.sin(2 * np.pi * 0.4 * t) + 0.1 * t, 0.6 * np.sin(2 * np.pi * 1.3 * t),
                            0.3 + 0 * t]) + rng.normal(0, 0.005, (n, 3))


@pytest.mark.parametrize("m", ORDERS)
def test_g_minus_s_power_is_the_two_corner_blocks_for_every_length(m):
    q = m - 1
    top = wh._basis(50, m).E
    for p in range(m + 2, 60):
        expected = np.zeros((p, p))
        expected[:q, :q] = top
        expected[p - q:, p - q:] = top[::-1, ::-1]
        np.testing.assert_array_equal(wh._g_minus_s_m(p, m), expected)


@pytest.mark.parametrize("m", ORDERS)
def test_rss_and_smoothed_signal_match_exact_rational_arithmetic(m):
    n = 40
    y = signals(n, seed=m)
    for lam in (1e-2, 1.0, 1e4, 4e10):
        rss, _ = Whittaker(y, m).gcv(np.array([lam]))
        z = Whittaker(y, m).smooth(lam)
        for j in range(3):
            exact = exact_solve(y[:, j], lam, m)
            exact_rss = float(sum((Fraction(float(y[i, j])) - exact[i]) ** 2 for i in range(n)))
            assert rss[0, j] == pytest.approx(exact_rss, rel=1e-8)
            # LAPACK's banded Cholesky solve is off by 5e-5 at λ = 4e10 here (condition ~λ·4ᵐ)
            np.testing.assert_allclose(z[:, j], [float(v) for v in exact], rtol=0, atol=1e-9)


@pytest.mark.parametrize("m", ORDERS)
@pytest.mark.parametrize("n", [2 * 4 + 2, 11, 57, 1000, 1001])
def test_smoothed_signal_matches_the_banded_cholesky_solve(m, n):
    if n < 2 * m + 2:
        pytest.skip("shorter than the order allows")
    y = signals(n)
    w = Whittaker(y, m)
    for lam in (1e-3, 1.0, 1e3, 1e6):
        np.testing.assert_allclose(w.smooth(lam), banded_solve(y, lam, m), rtol=0, atol=1e-10 * lam ** 0.5 + 1e-12)


@pytest.mark.parametrize("m", ORDERS)
def test_own_lambda_per_column_equals_each_column_alone(m):
    y = signals(300)
    lam = np.array([3.0, 3e4, 3.0])
    z = Whittaker(y, m).smooth(lam)
    for j in range(3):
        np.testing.assert_allclose(z[:, j], Whittaker(y[:, j:j + 1], m).smooth(lam[j])[:, 0], rtol=0, atol=1e-12)


@pytest.mark.parametrize("m", ORDERS)
@pytest.mark.parametrize("n", [2 * 4 + 2, 23, 120, 121])
def test_gcv_curve_matches_the_dense_hat_matrix(m, n):
    if n < 2 * m + 2:
        pytest.skip("shorter than the order allows")
    y = signals(n, seed=1)
    lam = np.logspace(-3, 5, 17)  # beyond 1e5 the dense inverse itself is off by more than 1e-8
    rss, tr = Whittaker(y, m).gcv(lam)
    for i, v in enumerate(lam):
        H = np.linalg.inv(np.eye(n) + v * penalty(n, m))
        np.testing.assert_allclose(rss[i], ((y - H @ y) ** 2).sum(axis=0), rtol=1e-8)
        assert tr[i] == pytest.approx(np.trace(H), abs=1e-8 * n)


@pytest.mark.parametrize("m", ORDERS)
def test_polynomials_below_the_order_pass_unchanged(m):
    t = np.linspace(-1, 2, 77)
    y = np.column_stack([t ** d for d in range(m)] + [np.ones_like(t)])[:, :3]
    w = Whittaker(y, m)
    np.testing.assert_allclose(w.smooth(1e8), y, atol=1e-9)
    lam = np.logspace(-2, 12, 15)
    rss, tr = w.gcv(lam)
    assert np.all(rss < 1e-18)
    assert np.all(np.diff(tr) < 0) and tr[0] < t.size and tr[-1] > m  # from n toward m, the polynomials' dimension


@pytest.mark.parametrize("p", [1, 2, 6, 996, 999, 4996, 70_000])
def test_sine_transform_matches_pocketfft_for_any_length(p):
    """Lengths whose p + 1 has a large prime factor (997, 4997, 70001 = 7·10001) go through
    Bluestein's algorithm; the others through pocketfft itself."""
    x = np.random.default_rng(p).normal(size=(p, 3))
    dst = wh._sine_transform(p)
    np.testing.assert_allclose(dst(x), fft.dst(x, type=1, norm="ortho", axis=0), rtol=0, atol=1e-12)
    np.testing.assert_allclose(dst(dst(x)), x, rtol=0, atol=1e-12)


def test_the_stencil_is_numpy_diff():
    for m in ORDERS:
        x = np.random.default_rng(m).normal(size=20)
        np.testing.assert_allclose(np.convolve(x, difference_stencil(m)[::-1], mode="valid"), np.diff(x, n=m))


def test_too_short_a_signal_is_refused():
    with pytest.raises(ValueError, match="at least 10 samples"):
        Whittaker(np.zeros((9, 3)), 4)
