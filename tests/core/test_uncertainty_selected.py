"""A whole recording's Whittaker end block under white noise, from the banded factor (selected inversion,
compiled) instead of the dense rows of a banded solve: against those rows and against solves refined with
extended-precision residuals, and the estimate's sds with the kernel on and off.

Both computations carry the rounding of A = I + λDᵀD's factor, which for λ of 10⁹ (order 4: condition
number about 10¹²) is about 10⁻⁵ relative: two orders of the same banded solve differ by that much. So the
selected inversion is held to the refined answer at most a few times the dense path's own distance from
it, and to 1e-9 wherever the dense path is that close."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import linalg

from hns_core import kernels, uncertainty
from hns_core.kinematics import ProcessingSpec, process
from hns_core.subject import Subject
from hns_core.uncertainty import operators

pytestmark = pytest.mark.skipif(not kernels.ENABLED, reason="the compiled kernels are switched off")
_SOLVE = linalg.solveh_banded  # LAPACK's, whatever a test patches


def _refined_solve(ab: np.ndarray, E: np.ndarray, check_finite: bool = False) -> np.ndarray:
    """solveh_banded(ab, E) with three steps of iterative refinement, the residual in long double."""
    m = ab.shape[0] - 1
    X = _SOLVE(ab, E, check_finite=False)
    abl = ab.astype(np.longdouble)
    for _ in range(3):
        Xl = X.astype(np.longdouble)
        AX = abl[m][:, None] * Xl
        for k in range(1, m + 1):
            AX[:-k] += abl[m - k, k:][:, None] * Xl[k:]
            AX[k:] += abl[m - k, k:][:, None] * Xl[:-k]
        X = X + _SOLVE(ab, np.asfortranarray((E - AX).astype(float)), check_finite=False)
    return X


def _dense_gram(m: int, lam: float, n: int, K: int, dt: float, fourth: bool, solve=_SOLVE):
    """The Gram matrices and diagonal as the dense path makes them: rows of a banded solve, stencils, inner
    products."""
    c = min(n, K + (2 if fourth else 1) + 1)
    E = np.zeros((n, c), order="F")
    E[np.arange(c), np.arange(c)] = 1.0
    B = solve(operators._whittaker_band(n, m, lam), E, check_finite=False).T
    d1, d2 = operators.central_rows(B, dt, 4 if fourth else 2)
    R = (B[:K], d1[:K], d2[:K])
    G = np.array([[np.einsum("kn,kn->k", R[a], R[b]) for b in range(3)] for a in range(3)]).transpose(2, 0, 1)
    return G, B[np.arange(K), np.arange(K)]


def _distance(G: np.ndarray, ref: np.ndarray) -> float:
    """max |G − ref| over √(ref_aa ref_bb) per frame, each diagonal floored at 1 % of its median: an order-2
    smoother's natural ends make θ̈'s variance at the first frames 0.2 % of the interior's, and the one-sided
    stencil's cancellation there costs the band's entries about three digits more than the rows (5e-6 of
    that small value, 1e-8 of the interior's: nothing an sd shows, which the next test checks)."""
    d = np.einsum("kaa->ka", ref)
    d = np.sqrt(np.maximum(d, 1e-2 * np.median(d, axis=0)))
    return float((np.abs(G - ref) / (d[:, :, None] * d[:, None, :])).max())


@pytest.mark.parametrize("m, lam", [(1, 300.0), (3, 1e6), (3, 3e8), (4, 1.9e5), (4, 4.6e6), (4, 4.0e9)])
@pytest.mark.parametrize("n, fourth", [(1000, True), (301, False), (64, True)])
def test_gram_from_the_banded_factor_is_the_rows_gram(m, lam, n, fourth) -> None:
    K, dt = (n + 1) // 2, 0.01
    G, diag = operators._selected_gram(m, lam, n, K, dt, fourth)
    dense, dense_diag = _dense_gram(m, lam, n, K, dt, fourth)
    ref, ref_diag = _dense_gram(m, lam, n, K, dt, fourth, solve=_refined_solve)
    assert G.shape == (K, 3, 3) and np.array_equal(G, G.transpose(0, 2, 1))
    e_sel, e_dense = _distance(G, ref), _distance(dense, ref)
    assert e_sel <= max(2e-8, 4.0 * e_dense), (e_sel, e_dense)
    assert np.abs(diag / ref_diag - 1).max() <= max(1e-12, 4.0 * np.abs(dense_diag / ref_diag - 1).max())
    if lam <= 1e6:
        assert e_sel <= 1e-8


@pytest.mark.parametrize("order", [2, 3])
def test_order_two_keeps_the_rows(order) -> None:
    """Order 2's band loses digits the rows keep (1e-6 against 1e-9 relative): its whole blocks are the rows'."""
    t, th = _noisy(300)
    k = process(t, th, ProcessingSpec(whittaker_order=order, whittaker_lambda=1e9))
    blk = operators.end_block(operators.theta_operator(0, "θ1", k.applied, 100.0), 300)
    assert blk.N == 300  # the whole recording
    assert (blk.given_rows is not None) == (order == 2)
    G, diag = operators._selected_gram(2, 1e5, 1000, 500, 0.01, True)
    ref, _ = _dense_gram(2, 1e5, 1000, 500, 0.01, True, solve=_refined_solve)
    assert _distance(G, ref) > 1e-7  # why: if this ever holds to 1e-9, order 2 can use the band too


def _noisy(n: int = 1000, fs: float = 100.0):
    """bench_analysis.py's trajectory: slow sinusoids and 0.2° of tracking noise, whose heavy smoothing makes
    θ1's end block the whole recording (λ ≈ 4e9, order 4)."""
    t = np.arange(n) / fs
    A, w = np.array([8.0, 25.0, 35.0]), 2 * np.pi * np.array([0.4, 0.9, 1.3])
    return t, np.radians(A * np.sin(w * t[:, None]) + np.random.default_rng(1).normal(0, 0.2, (n, 3)))


@pytest.mark.parametrize("n", [1000, 400])
def test_estimate_with_the_banded_factor_keeps_the_sds(monkeypatch, n) -> None:
    t, th = _noisy(n)
    subject = Subject.default()
    with_kernel = uncertainty.estimate(process(t, th), subject)
    k = process(t, th)
    assert any(operators.end_block(operators.theta_operator(j, "θ", k.applied, 100.0), n).given_rows is None
               for j in range(3)) or n < 1000
    with monkeypatch.context() as mp:
        mp.setattr(operators, "_selected_kernel", None)
        dense = uncertainty.estimate(process(t, th), subject)
        mp.setattr(operators.linalg, "solveh_banded", _refined_solve)
        ref = uncertainty.estimate(process(t, th), subject)
    for key in ("F", "joint_moments"):
        a, b, r = (u.parts["noise"][key] for u in (with_kernel, dense, ref))
        e_sel, e_dense = np.abs(a / r - 1).max(), np.abs(b / r - 1).max()
        assert e_sel <= max(1e-9, 4.0 * e_dense), (key, e_sel, e_dense)
        assert e_sel <= 1e-4
        np.testing.assert_array_equal(with_kernel.parts["smoothing"][key], dense.parts["smoothing"][key])
        np.testing.assert_array_equal(with_kernel.parts["subject"][key], dense.parts["subject"][key])
    # the echo's estimated numbers move with the residual profile's last digits; its choices do not
    for ea, eb in zip(with_kernel.applied["noise"]["angles"], dense.applied["noise"]["angles"]):
        assert ea.keys() == eb.keys()
        words = [{k: v for k, v in e.items() if isinstance(v, str)} for e in (ea, eb)]
        assert words[0] == words[1]


# --- every white-noise end block (not only whole recordings) from the banded factor ---------------------

def _refined_half_line(m: int, lam: float, c: int, N: int) -> np.ndarray:
    """half_line_rows' (c, N) block from refined solves of a problem four times as long (its far end as
    far below the rows as the half-line's)."""
    L = 4 * N
    E = np.zeros((L, c), order="F")
    E[np.arange(c), np.arange(c)] = 1.0
    return np.ascontiguousarray(_refined_solve(operators._whittaker_band(L, m, lam), E).T[:, :N])


def _bench_recording(motion: str, noise: str, fs: float):
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
    import mocap_signals as ms
    _, t, y = ms.recording(motion, noise, fs, 0)
    return t, y


@pytest.mark.parametrize("motion, noise, fs", [("brisk", "wobble", 500.0), ("fast", "marker", 500.0),
                                               ("brisk", "white", 200.0), ("fast", "white", 100.0)])
def test_end_blocks_from_the_banded_factor_are_as_close_to_refined_solves_as_the_rows(monkeypatch, motion, noise,
                                                                                       fs) -> None:
    """Since unc4 every white-noise Whittaker end block of order 1, 3 or 4 takes its Gram matrices and diagonal
    from the factor of a problem twice its length, not from the half-line's rows. Against solves refined in
    long double, its Gram matrices and the estimate's noise sds are as close as the rows' were (at λ ≈ 5·10⁹
    both are about 1e-4 off in the Gram matrices, the factor's rounding; within 2e-7 the two differ only in
    digits no sd shows)."""
    t, th = _bench_recording(motion, noise, fs)
    subject = Subject.default()
    k = process(t, th)
    n = t.size
    ops = [operators.theta_operator(j, "θ", k.applied, fs) for j in range(3)]
    blocks = [operators.end_block(op, n) for op in ops]
    assert any(b.given_rows is None and 2 * b.N < n for b in blocks)  # the path under test is taken
    for op, blk in zip(ops, blocks):
        if blk.given_rows is not None or 2 * blk.N >= n:
            continue
        m, lam = op.describe["order"], op.describe["lambda"]
        with monkeypatch.context() as mp:
            mp.setattr(operators, "_selected_kernel", None)
            old = operators._end_block(op, n)
        assert old.given_rows is not None
        ref, ref_diag = _dense_gram(m, lam, min(n, 4 * blk.N), blk.K, 1.0 / fs, op.stencil >= 2,
                                    solve=_refined_solve)
        e_sel, e_old = _distance(blk.gram(), ref), _distance(old.gram(), ref)
        assert e_sel <= max(1e-6, 1.5 * e_old), (lam, e_sel, e_old)
        d_sel, d_old = (np.abs(b.diagonal() / ref_diag - 1).max() for b in (blk, old))
        # the diagonal within the rows' own rounding at this λ, on either measure: which of the two paths lands
        # nearer the reference in the last digits varies from block to block and with the machine's LAPACK
        # (brisk/wobble at 500 Hz on an AMD EPYC with scipy 1.17: 1.25e-5 against the rows' 3.7e-6 at
        # λ = 5.35e9, whose Gram matrices are 1.3e-5 off; fast/marker at λ = 1.9e10: 4e-5 against 7.7e-5)
        assert d_sel <= max(1e-6, 1.5 * d_old, 1.5 * e_old), (lam, d_sel, d_old, e_old)
    new = uncertainty.estimate(k, subject)
    with monkeypatch.context() as mp:
        mp.setattr(operators, "_selected_kernel", None)
        rows = uncertainty.estimate(process(t, th), subject)
        mp.setattr(operators, "half_line_rows", _refined_half_line)
        mp.setattr(operators.linalg, "solveh_banded", _refined_solve)
        ref = uncertainty.estimate(process(t, th), subject)
    for key in ("F", "joint_moments"):
        a, b, r = (u.parts["noise"][key] for u in (new, rows, ref))
        e_sel, e_old = np.abs(a / r - 1).max(), np.abs(b / r - 1).max()
        assert e_sel <= max(2e-7, 1.25 * e_old), (key, e_sel, e_old)
        assert e_sel <= 1e-4
        np.testing.assert_array_equal(new.parts["subject"][key], rows.parts["subject"][key])


@pytest.mark.skipif(not kernels.ENABLED, reason="HNS_NUMBA=0: the compiled kernels are switched off")
@pytest.mark.parametrize("m, lam, c, N", [(4, 5.6e5, 79, 206), (4, 4.7e4, 59, 152), (3, 2e5, 60, 500),
                                          (4, 1e8, 60, 500), (4, 4e9, 300, 1000), (4, 3e10, 60, 500),
                                          (2, 1e6, 60, 300), (2, 50.0, 30, 200), (1, 1e4, 60, 400)])
def test_half_line_rows_compiled_are_as_close_to_refined_solves_as_the_numpy_code(monkeypatch, m, lam, c, N) -> None:
    """half_line_rows compiled (the roots in closed form, the stationary kernel by residues, where the numpy
    code takes np.roots and a periodised inverse FFT): against solves refined in long double, within twice the
    numpy code's distance or 1e-7 of the rows' scale (both carry the closed form's rounding, which grows with
    λ: about 1e-10 at λ ≈ 10⁶, 1e-5 at 3·10¹⁰, either way in turn), and the two within 2e-5 of each other."""
    assert operators._half_line_kernel is not None
    compiled = operators.half_line_rows(m, lam, c, N)
    with monkeypatch.context() as mp:
        mp.setattr(operators, "_half_line_kernel", None)
        numpy_code = operators.half_line_rows(m, lam, c, N)
    ref = _refined_half_line(m, lam, c, N)
    scale = np.abs(ref).max()
    e_compiled, e_numpy = (np.abs(x - ref).max() / scale for x in (compiled, numpy_code))
    assert e_compiled <= max(1e-7, 2.0 * e_numpy), (e_compiled, e_numpy)
    assert np.abs(compiled - numpy_code).max() <= 2e-5 * scale
