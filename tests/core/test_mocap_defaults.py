"""The default smoothing at motion-capture rates (hns_core.kinematics.bandwidth, and its use by process).

The accuracy target uses bench/mocap_signals.py, the generator and scoring of bench/bench_mocap.py:
the default within 1.5× (+ 0.5 percentage point) of the best fixed Butterworth cutoff of 2–12 Hz
picked knowing the truth, on a subset of the issue's matrix that has every noise model and every
rate. The unit tests check the selection's parts against facts that do not come from it: the
block-deletion identity on a dense hat matrix, brute-force block cross-validation, the spectrum of
white noise, the error-optimal smoothing of a sinusoid in white noise.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import linalg

from hns_core.errors import ProcessingError
from hns_core.kinematics import ProcessingSpec, bandwidth, process
from hns_core.kinematics.names import ANGLE_NAMES
from hns_core.kinematics.whittaker import Whittaker, difference_stencil, equivalent_cutoff


def _load(name: str):
    path = Path(__file__).resolve().parents[2] / "bench" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up by name
    spec.loader.exec_module(module)
    return module


ms = _load("mocap_signals")
DEG = np.pi / 180
SEEDS = (0, 1)


# --------------------------------------------------------------------------------------------
# The target, on a CI-sized part of the matrix: each noise model, each rate (100, 200, 500 Hz)
# --------------------------------------------------------------------------------------------

SUBSET = [("brisk", "wobble", 200.0), ("fast", "wobble", 500.0), ("brisk", "marker", 200.0),
          ("fast", "marker", 100.0), ("brisk", "white", 500.0), ("fast", "white", 100.0)]
CORRELATED = [c for c in SUBSET if c[1] != "white"]


@pytest.mark.parametrize("motion, noise, fs", SUBSET)
def test_default_within_target_of_the_best_fixed_butterworth(motion, noise, fs):
    best_c, best, _ = ms.best_fixed(motion, noise, fs, SEEDS)
    default = ms.mean_score(ProcessingSpec(), motion, noise, fs, SEEDS)
    assert ms.within_target(default, best), (default, best_c, best)


@pytest.mark.parametrize("motion, noise, fs", CORRELATED)
def test_gcv_alone_misses_the_target_where_the_noise_is_correlated(motion, noise, fs):
    """The previous default fails these cases by a wide margin, so the target test can fail."""
    _, best, _ = ms.best_fixed(motion, noise, fs, SEEDS[:1])
    gcv = ms.mean_score(ProcessingSpec(whittaker_lambda="gcv"), motion, noise, fs, SEEDS[:1])
    assert gcv > 3 * (1.5 * best + 0.5)


# At 1000 Hz order 4's λ search cannot reach below 6.8 Hz (float64 accuracy): "auto" redoes it at order 3.

@pytest.mark.parametrize("noise", ["white", "marker"])
def test_at_1000_hz_the_default_order_steps_down_and_meets_the_target(noise):
    best_c, best, _ = ms.best_fixed("brisk", noise, 1000.0, SEEDS)
    default = ms.mean_score(ProcessingSpec(), "brisk", noise, 1000.0, SEEDS)
    assert ms.within_target(default, best), (default, best_c, best)
    kept = ms.mean_score(ProcessingSpec(whittaker_order=4), "brisk", noise, 1000.0, SEEDS)
    assert not ms.within_target(kept, best), (kept, best)  # so the step down is what meets it


def test_the_step_down_is_echoed_and_noted_and_a_given_order_is_kept():
    _, k = ms.run(ProcessingSpec(), "brisk", "white", 1000.0, 0)
    f = k.applied["filter"]
    assert f["order"] == [3, 3, 3] and f["order_3_search"]["angles"] == list(ANGLE_NAMES)
    assert "order 4's λ search ended at its floor (6.76 Hz)" in f["order_3_search"]["reason"]
    assert f["gcv"]["at_search_bound"] == ["most smoothing"] * 3  # the order-4 search, as it ended
    assert any("order 3 used there instead" in n and "6.76 Hz" in n for n in k.notes), k.notes
    _, kept = ms.run(ProcessingSpec(whittaker_order=4), "brisk", "white", 1000.0, 0)
    assert kept.applied["filter"]["order"] == [4, 4, 4] and "order_3_search" not in kept.applied["filter"]
    assert any("than the search allows" in n and "whittaker_order = 3 reaches lower" in n for n in kept.notes)
    _, low = ms.run(ProcessingSpec(), "brisk", "white", 200.0, 0)
    assert low.applied["filter"]["order"] == [4, 4, 4]  # the floor (1.35 Hz) is not reached


def test_only_the_angles_at_the_floor_step_down_each_smoothed_at_its_own_order():
    """The fast motion at 1000 Hz: only the trunk wants less than order 4's 6.76 Hz floor."""
    mv, t, th = ms.recording("fast", "white", 1000.0, 0)
    k = process(t, th, ProcessingSpec())
    f = k.applied["filter"]
    assert f["order"] == [3, 4, 4], f["equivalent_cutoff_hz"]
    assert f["order_3_search"]["angles"] == [ANGLE_NAMES[0]]
    assert any("order 3 for θ1 (trunk), 4 for θ2 (neck), 4 for θ3 (head)" in n for n in k.notes), k.notes
    # Each column is that order's smoother at that λ, applied alone (the angles do not mix).
    lam = f["lambda"]
    for j, m in enumerate(f["order"]):
        alone = Whittaker(th[:, [j]], m).smooth(lam[j])[:, 0]
        assert np.allclose(k.theta[:, j], alone, rtol=0, atol=1e-8)  # λ·4ᵐ near 1e13: float64 gives ~1e-9
    # Its equivalent cutoff is read at its own order, and lies inside order 3's range.
    assert f["equivalent_cutoff_hz"][0] == pytest.approx(equivalent_cutoff(lam[0], 1000.0, 3))
    assert 2.0 < f["equivalent_cutoff_hz"][0] < 6.76


def test_a_trajectory_without_curvature_keeps_order_4_and_says_order_3_was_tried():
    t = np.arange(600) / 100.0
    rng = np.random.default_rng(0)
    # A base walking at constant speed, with marker noise: no curvature, so every search wants the
    # most smoothing it has; order 3's lands next to its floor by chance, which is not an optimum.
    x = np.column_stack([0.8 * t, 0.3 * t + 0.01]) + rng.normal(0, 1e-3, (600, 2))
    k = process(t, np.column_stack([x, np.sin(t)]), ProcessingSpec())
    assert k.applied["filter"]["order"] == [4, 4, 4] and "order_3_search" not in k.applied["filter"]
    assert any("order 3, tried, ended at or next to its floor too" in n and "θ1 (trunk), θ2 (neck)" in n
               for n in k.notes), k.notes


def test_the_matrix_is_the_issues():
    assert len(ms.MATRIX) == 16
    assert {(n, fs) for _, n, fs in ms.MATRIX} == {("white", 100.0), ("white", 200.0), ("white", 500.0),
                                                   ("wobble", 100.0), ("wobble", 200.0), ("wobble", 500.0),
                                                   ("marker", 100.0), ("marker", 200.0)}
    assert ms.FIXED_CUTOFFS_HZ[0] == 2.0 and ms.FIXED_CUTOFFS_HZ[-1] == 12.0


def test_generated_noise_has_the_described_statistics():
    t = np.arange(200_001) / 200.0
    white = ms.noise("white", t, 0) / DEG
    assert np.std(white) == pytest.approx(0.3, rel=0.01)
    marker = ms.noise("marker", t, 0) / DEG
    assert np.std(marker) == pytest.approx(np.hypot(0.4, 0.1), rel=0.03)
    ar = ms.ar1_deg(t, np.random.default_rng(0), 0.4, 0.025)
    lag = 5  # 25 ms at 200 Hz: correlation e⁻¹
    assert np.corrcoef(ar[lag:, 0], ar[:-lag, 0])[0, 1] == pytest.approx(np.exp(-1), abs=0.02)
    wob = ms.wobble_deg(t[:2001], np.random.default_rng(0))
    onset = np.flatnonzero(np.abs(wob[:, 0]) > 0)[0]
    assert t[onset] == pytest.approx(0.2, abs=0.006) and np.abs(wob).max() <= 1.2


# --------------------------------------------------------------------------------------------
# The block-deletion identity and the spectral criterion, against dense and brute-force sums
# --------------------------------------------------------------------------------------------

def _hat(n: int, m: int, lam: float) -> np.ndarray:
    c = difference_stencil(m)
    D = np.zeros((n - m, n))
    for i in range(m + 1):
        D[np.arange(n - m), np.arange(n - m) + i] = c[i]
    return np.linalg.inv(np.eye(n) + lam * D.T @ D), D


def test_deleted_residuals_of_a_block_are_the_block_deletion_identity():
    """Refitting without a block B and predicting it gives y_B − ẑ_B = (I − H_BB)⁻¹ r_B exactly."""
    n, m, lam, h = 90, 4, 300.0, 4
    rng = np.random.default_rng(0)
    y = np.sin(np.linspace(0, 6, n)) + rng.normal(0, 0.1, n)
    H, D = _hat(n, m, lam)
    r = y - H @ y
    B = np.arange(40 - h, 40 + h + 1)
    W = np.ones(n)
    W[B] = 0.0
    z = np.linalg.solve(np.diag(W) + lam * D.T @ D, W * y)
    np.testing.assert_allclose(y[B] - z[B], np.linalg.solve(np.eye(B.size) - H[np.ix_(B, B)], r[B]), atol=1e-9)


@pytest.mark.parametrize("h", [1, 3, 20])
def test_middle_column_matches_a_dense_solve(h):
    """Folded (small h) and Levinson (large h) solutions of T c = e_h for symmetric Toeplitz T."""
    rng = np.random.default_rng(h)
    L = 4
    t = np.zeros((L, 2 * h + 1))
    t[:, 0] = 1.0
    t[:, 1:] = -0.4 * rng.uniform(0.2, 1.0, (L, 1)) ** np.arange(1, 2 * h + 1)  # diagonally dominant
    u = bandwidth._middle_column(t, h)
    for q in range(L):
        c = linalg.solve(linalg.toeplitz(t[q]), np.eye(2 * h + 1)[h])
        np.testing.assert_allclose(u[q], c[h:], rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(c[:h + 1][::-1], c[h:], rtol=1e-10, atol=1e-12)  # symmetric about h


def test_impulse_response_is_the_interior_row_of_the_hat_matrix():
    """The spectral grid's inverse DFT of the gain equals the middle row of the dense hat matrix."""
    n, m, lam = 600, 4, 2e3
    H, _ = _hat(n, m, lam)
    omega, _ = bandwidth.difference_spectrum(np.zeros((n + m, 1)), m, [slice(0, n + m)])
    sp = bandwidth._Spectrum(omega, np.zeros((omega.size, 1)), m, 6)
    g = 1.0 / (1.0 + lam * sp.s)
    impulse = g @ sp.table_a
    np.testing.assert_allclose(impulse, H[n // 2, n // 2:n // 2 + 13], atol=1e-9)


def test_spectral_block_cv_agrees_with_brute_force():
    """V_h(λ) from the spectrum against the deleted-block residuals of the dense hat matrix, averaged
    over the frames the taper keeps: the same minimising λ, and curves of the same shape."""
    n, m, fs, h = 500, 4, 100.0, 5
    rng = np.random.default_rng(3)
    t = np.arange(n) / fs
    y = (np.sin(2 * np.pi * 1.3 * t) + 0.5 * np.sin(2 * np.pi * 0.4 * t)
         + ms.ar1_deg(t, rng, 0.05, 0.04)[:, 0] + rng.normal(0, 0.01, n))
    grid = np.logspace(2, 9, 15)
    omega, P = bandwidth.difference_spectrum(y[:, None], m, [slice(0, n)])
    spectral = bandwidth.block_cv_curve(omega, P, grid, m, h)[:, 0]
    brute = []
    inner = np.arange(100, n - 100)
    for lam in grid:
        H, _ = _hat(n, m, lam)
        r = y - H @ y
        e = [np.linalg.solve(np.eye(2 * h + 1) - H[i - h:i + h + 1, i - h:i + h + 1], r[i - h:i + h + 1])[h]
             for i in inner]
        brute.append(np.mean(np.square(e)))
    brute = np.array(brute)
    assert abs(int(np.argmin(spectral)) - int(np.argmin(brute))) <= 1
    shape = np.log(spectral / spectral.min()) - np.log(brute / brute.min())
    assert np.max(np.abs(shape)) < 0.5  # within a factor 1.65 over 7 decades of λ where they span 10⁴


def test_difference_spectrum_of_white_noise_is_flat_at_its_variance():
    """A known spectrum: for white noise of variance σ², P_k / (s_k Σ taper²) averages σ²."""
    n, m, sigma = 4000, 4, 0.3
    x = np.random.default_rng(1).normal(0, sigma, (n, 3))
    omega, P = bandwidth.difference_spectrum(x, m, [slice(0, n)])
    s = (2 * np.sin(omega / 2)) ** (2 * m)
    taper = bandwidth._taper(n - m)
    band = (omega > 0.3) & (omega < 2.8)
    ratio = P[band] / (s[band, None] * np.sum(taper ** 2))
    assert np.mean(ratio) == pytest.approx(sigma ** 2, rel=0.03)


def test_a_pure_sinusoid_peaks_in_its_bin():
    n, fs, f0 = 2000, 200.0, 3.0
    t = np.arange(n) / fs
    omega, P = bandwidth.difference_spectrum(np.sin(2 * np.pi * f0 * t)[:, None], 4, [slice(0, n)])
    assert omega[np.argmax(P[:, 0])] * fs / (2 * np.pi) == pytest.approx(f0, abs=fs / n)


# --------------------------------------------------------------------------------------------
# The choice itself
# --------------------------------------------------------------------------------------------

def _sines(t, f, amp_deg=10.0):
    return np.stack([amp_deg * np.sin(2 * np.pi * f * t + p) for p in (0.0, 1.0, 2.0)], 1) * DEG


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sinusoid_in_white_noise_gets_the_error_optimal_smoothing(seed):
    """Independent fact: the λ that minimises the true error of θ (the signal is known). The chosen
    cutoff is within 15 % of that optimum, and no correlated-noise note is given."""
    fs = 200.0
    t = np.arange(2001) / fs
    clean = _sines(t, 2.0)
    rng = np.random.default_rng(seed)
    k = process(t, clean + rng.normal(0, 0.3 * DEG, clean.shape))
    lams = np.logspace(4, 10, 121)
    w = Whittaker(np.asarray(k.theta_raw), 4)
    err = np.array([((w.smooth(v) - clean)[200:-200] ** 2).mean(0) for v in lams])
    best = [equivalent_cutoff(float(v), fs, 4) for v in lams[err.argmin(0)]]
    chosen = k.applied["filter"]["equivalent_cutoff_hz"]
    np.testing.assert_allclose(chosen, best, rtol=0.15)
    assert not any("correlated" in n for n in k.notes)


def test_sinusoid_in_correlated_noise_is_not_fooled():
    """1 Hz motion plus AR(1) noise of 25 ms correlation: GCV keeps the noise (cutoff above 10 Hz),
    block CV cuts just above the motion, says why, and the result follows block CV."""
    fs = 200.0
    t = np.arange(2001) / fs
    rng = np.random.default_rng(5)
    k = process(t, _sines(t, 1.0) + (ms.ar1_deg(t, rng, 0.4, 0.025) + rng.normal(0, 0.1, (t.size, 3))) * DEG)
    b = k.applied["filter"]["block_cv"]
    assert all(f > 10 for f in b["gcv_equivalent_cutoff_hz"])
    assert all(1.2 < f < 3.0 for f in k.applied["filter"]["equivalent_cutoff_hz"])
    assert b["decided_by"] == ["block_cv"] * 3 and b["correlated_residuals"] == [True] * 3
    assert any("correlated over more than one frame" in n and "GCV" in n for n in k.notes)
    assert not any(b["not_separated"])


def test_noise_correlated_longer_than_the_block_is_said_to_be_inseparable():
    """AR(1) noise of 100 ms correlation is predictable across a ±50 ms block: the choice moves when
    the block is doubled, and a note says the data do not tell motion from artifact, with the cutoff."""
    fs = 200.0
    t = np.arange(2001) / fs
    rng = np.random.default_rng(0)
    k = process(t, _sines(t, 1.0) + (ms.ar1_deg(t, rng, 0.5, 0.1) + rng.normal(0, 0.1, (t.size, 3))) * DEG)
    b = k.applied["filter"]["block_cv"]
    assert any(b["not_separated"])
    j = b["not_separated"].index(True)
    ratio = b["doubled_block_equivalent_cutoff_hz"][j] / k.applied["filter"]["equivalent_cutoff_hz"][j]
    assert not 1 / bandwidth.UNSTABLE_RATIO <= ratio <= bandwidth.UNSTABLE_RATIO
    note = next(n for n in k.notes if "do not let the smoothing tell motion from artifact" in n)
    assert f"{k.applied['filter']['equivalent_cutoff_hz'][j]:.3g} Hz" in note.split("(chosen)")[0]


def test_default_is_the_larger_lambda_and_gcv_alone_is_the_previous_default():
    mv, t, th = ms.recording("brisk", "white", 200.0, 0)
    k = process(t, th)
    f, b = k.applied["filter"], k.applied["filter"]["block_cv"]
    assert set(b["decided_by"]) == {"gcv", "block_cv"}  # white noise: the two are close, either may win
    np.testing.assert_allclose(f["lambda"], np.maximum(b["gcv_lambda"], b["block_cv_lambda"]))
    g = process(t, th, ProcessingSpec(whittaker_lambda="gcv"))
    assert g.applied["filter"]["lambda"] == b["gcv_lambda"] and "block_cv" not in g.applied["filter"]
    again = process(t, th, ProcessingSpec(**k.applied["spec"]))  # reproducible from its echo
    np.testing.assert_array_equal(again.theta_ddot, k.theta_ddot)


@pytest.mark.parametrize("block_s, fs, frames", [(0.05, 30.0, 1), (0.05, 29.99998, 1), (0.05, 25.0, 1), (0.05, 60.0, 3),
                                                 (0.05, 200.0, 10), (0.05, 500.0, 25), (0.0, 200.0, 0),
                                                 (0.001, 100.0, 1)])
def test_block_frames_are_the_whole_frames_within_the_block(block_s, fs, frames):
    assert bandwidth.block_frames(block_s, fs, 10_000) == (frames, False)


def test_short_clips_shorten_the_block_and_say_so():
    t = np.arange(120) / 500.0  # 0.24 s: ±25 frames would leave fewer than 8 blocks
    k = process(t, _sines(t, 2.0) + np.random.default_rng(0).normal(0, 0.001, (120, 3)))
    b = k.applied["filter"]["block_cv"]
    assert b["block_shortened"] and b["block_frames_each_side"] == (120 - 1) // 16
    assert any("shortened" in n for n in k.notes)


@pytest.mark.parametrize("m", [2, 3, 4])
def test_the_shortest_clips_of_each_order_keep_both_blocks_within_the_spectrum_period(m):
    """From the shortest clip an order takes (2m + 2 frames) up, both blocks are shorter than the
    period nf of the spectrum's grid: a block of nf frames made I − H_BB singular (a 500 at 7
    frames, order 2) and a longer one wrapped round onto itself. The choice is then finite and the
    block criterion's smoothing is the larger λ, as on long clips."""
    for n in range(2 * m + 2, 2 * m + 10):
        t = np.arange(n) / 100.0
        k = process(t, _sines(t, 2.0) + np.random.default_rng(n).normal(0, 0.2 * DEG, (n, 3)),
                    ProcessingSpec(whittaker_order=m))
        f, b = k.applied["filter"], k.applied["filter"]["block_cv"]
        nf = bandwidth.spectrum_period(b["frames_used"], m)
        assert 2 * b["doubled_block_frames_each_side"] + 1 < nf and 2 * b["block_frames_each_side"] + 1 < nf
        assert np.all(np.isfinite(b["block_cv_lambda"])) and np.all(np.isfinite(k.theta_ddot))
        np.testing.assert_allclose(f["lambda"], np.maximum(b["gcv_lambda"], b["block_cv_lambda"]))


def test_cv_block_s_is_validated_echoed_and_reported_when_unused():
    with pytest.raises(ProcessingError) as err:
        ProcessingSpec(cv_block_s=-0.01)
    assert err.value.fault.path == ("processing", "cv_block_s")
    with pytest.raises(ProcessingError) as err:
        ProcessingSpec(whittaker_lambda="auto")
    assert err.value.fault.path == ("processing", "whittaker_lambda")
    t = np.arange(400) / 100.0
    x = _sines(t, 1.0)
    k = process(t, x, ProcessingSpec(cv_block_s=0.1))
    assert k.applied["filter"]["block_cv"]["block_frames_each_side"] == 10
    assert k.applied["ignored"] == []
    k = process(t, x, ProcessingSpec(whittaker_lambda="gcv", cv_block_s=0.1))
    assert k.applied["ignored"] == ["cv_block_s"]


@pytest.mark.parametrize("fps", [30, 60])
def test_noise_free_video_gives_no_ambiguity_note(fps):
    """Without noise the cutoff may move freely above the motion: θ̈ does not change, so no note."""
    bench = _load("bench_differentiation")
    for seed in range(3):
        mv = bench.reference_movement(seed)
        _, tw, th = bench.kinovea_export(mv, fps, 0.0, seed)
        k = process(tw, th)
        assert not any("do not let the smoothing tell" in n for n in k.notes)
        assert not any("correlated over more than one frame" in n for n in k.notes)


def test_theta_ddot_difference_is_zero_for_the_same_smoothing_and_one_for_all_removed():
    t = np.arange(1000) / 100.0
    x = _sines(t, 2.0) + np.random.default_rng(0).normal(0, 0.01, (1000, 3))
    sp = bandwidth._Spectrum(*bandwidth.difference_spectrum(x, 4, [slice(0, 1000)]), 4, 1)
    lam = np.full(3, 1e4)
    np.testing.assert_allclose(sp.theta_ddot_difference(lam, lam), 0.0, atol=1e-15)
    np.testing.assert_allclose(sp.theta_ddot_difference(lam, np.full(3, 1e30)), 1.0, rtol=1e-6)


def test_auto_order_takes_the_highest_a_short_clip_holds_and_says_so():
    """A clip of 6 to 9 frames (the recording's minimum up; 0.3 s of a 30 fps video) is too short for order 4 (10
    frames): whittaker_order "auto" uses the highest order it holds, (n − 2) // 2, and a note says so, where it
    was refused at /processing/whittaker_order. An order the caller gives is still refused."""
    from hns_core.analysis import AnalysisOptions, analyse

    for n in range(6, 10):
        t = np.arange(n) / 30.0
        x = _sines(t, 2.0) + np.random.default_rng(n).normal(0, 0.2 * DEG, (n, 3))
        a = analyse(t, x, AnalysisOptions.create(angle_unit="rad"))
        m = (n - 2) // 2
        assert a.kinematics.applied["filter"]["order"] == [m] * 3
        assert any(note.startswith(f"the clip has {n} frames") and f"used order {m}" in note for note in a.notes)
        assert np.isfinite(a.dynamics.F).all() and np.isfinite(a.uncertainty.F).all()
        # the same as asking for that order, apart from the note
        b = analyse(t, x, AnalysisOptions.create(angle_unit="rad", processing={"whittaker_order": m}))
        np.testing.assert_array_equal(a.dynamics.F, b.dynamics.F)
        with pytest.raises(ProcessingError) as err:
            process(t, x, ProcessingSpec(whittaker_order=4))
        assert err.value.fault.path == ("processing", "whittaker_order")
