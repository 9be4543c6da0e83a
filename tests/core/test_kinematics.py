"""Time base, filtering and differentiation (hns_core.kinematics).

The accuracy targets use the benchmark's own reference movement, Kinovea-style export, interior
definition (first and last 0.5 s excluded) and error measures, imported from
bench/bench_differentiation.py so that tests and benchmark cannot drift apart.
"""

from __future__ import annotations

import importlib.util
import json
import sys
from dataclasses import FrozenInstanceError
from pathlib import Path

import numpy as np
import pytest
from scipy import signal
from scipy.interpolate import make_smoothing_spline

from hns_core.errors import ProcessingError, TrajectoryError
from hns_core.kinematics import (
    Kinematics,
    ProcessingSpec,
    process,
    winter_correction_factor,
)
from hns_core.kinematics.auto import spectral_trace
from hns_core.kinematics.derivatives import reinsch_gain, spline_lambda_for
from hns_core.kinematics.methods import FILTERS
from hns_core.kinematics.timebase import MIN_FRAMES


def _load_bench():
    path = Path(__file__).resolve().parents[2] / "bench" / "bench_differentiation.py"
    spec = importlib.util.spec_from_file_location("bench_differentiation", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up by name
    spec.loader.exec_module(module)
    return module


bench = _load_bench()
DEG = np.pi / 180
SEEDS = (0, 1, 2)


def uniform(n: int, fps: float, t0: float = 0.0) -> np.ndarray:
    return t0 + np.arange(n) / fps


def three(f) -> np.ndarray:
    """An (n, 3) array from one function of time, scaled differently per column."""
    return np.stack([0.5 * f, f, 1.5 * f], axis=1)


# --------------------------------------------------------------------------------------------
# Accuracy targets for the default spec (the acceptance criteria)
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("noise, metric, fps, limit", [(0.0, "f_worst", 30, 0.5), (0.0, "f_worst", 60, 0.2),
                                                       (0.3, "f_rms", 30, 6.0), (0.3, "f_rms", 60, 5.0)])
@pytest.mark.parametrize("seed", SEEDS)
def test_default_kinovea_export_within_target(noise, metric, fps, limit, seed):
    """Noise-free: worst F error within 0.5 % (30 fps) / 0.2 % (60 fps) of peak; 0.3° noise: RMS
    within 6 % / 5 %."""
    mv = bench.reference_movement(seed)
    _, t_written, theta = bench.kinovea_export(mv, fps, noise, seed)
    err = getattr(bench.evaluate(mv, process(t_written, theta)), metric)
    assert np.all(err < limit), err


def test_default_edge_flags_follow_the_rule():
    """One period of the lowest equivalent cutoff (the measured reach is at most 0.9 period)."""
    mv = bench.reference_movement(0)
    _, tw, th = bench.kinovea_export(mv, 30, 0.3, 0)
    k = process(tw, th)
    fc = min(k.applied["filter"]["equivalent_cutoff_hz"])
    flagged = k.applied["edge"]["frames_each_end"]
    assert flagged == int(np.ceil(FILTERS.named("whittaker").edge_periods / fc * k.sample_rate_hz))
    assert k.edge.sum() == 2 * flagged and k.edge[:flagged].all() and k.edge[-flagged:].all()
    assert not k.edge[flagged:-flagged].any()


def test_fixed_6hz_butterworth_fails_the_noisy_target_the_default_meets():
    """The reason the default adapts: a fixed 6 Hz filter lets through far too much noise."""
    mv = bench.reference_movement(1)
    _, tw, th = bench.kinovea_export(mv, 30, 0.3, 1)
    fixed = bench.evaluate(mv, process(tw, th, ProcessingSpec(filter="butterworth", cutoff_hz=6.0)))
    default = bench.evaluate(mv, process(tw, th))
    assert fixed.f_rms.max() > 3 * default.f_rms.max()


# --------------------------------------------------------------------------------------------
# Derivatives of analytic signals
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("accuracy", [2, 4])
def test_central_differences_exact_for_quadratics_everywhere(accuracy):
    t = uniform(40, 25.0, t0=-0.3)
    x = three(0.3 + 0.8 * t - 1.7 * t ** 2)
    k = process(t, x, ProcessingSpec(filter="none", central_accuracy=accuracy))
    np.testing.assert_allclose(k.theta_dot, three(0.8 - 3.4 * t), atol=1e-10)
    np.testing.assert_allclose(k.theta_ddot, three(np.full_like(t, -3.4)), atol=1e-9)


def test_five_point_stencils_exact_for_quartics_in_the_interior():
    t = uniform(50, 30.0)
    x = three(0.1 + t - 0.5 * t ** 2 + 0.3 * t ** 3 - 0.2 * t ** 4)
    k = process(t, x, ProcessingSpec(filter="none", central_accuracy=4))
    inner = slice(2, -2)
    np.testing.assert_allclose(k.theta_dot[inner], three(1 - t + 0.9 * t ** 2 - 0.8 * t ** 3)[inner], atol=1e-9)
    np.testing.assert_allclose(k.theta_ddot[inner], three(-1 + 1.8 * t - 2.4 * t ** 2)[inner], atol=1e-8)
    # the 3-point and one-sided end stencils are exact for cubics: the quartic term alone is off
    assert np.abs(k.theta_ddot[:2] - three(-1 + 1.8 * t - 2.4 * t ** 2)[:2]).max() < 0.05


@pytest.mark.parametrize("m", [2, 3, 4])
def test_whittaker_passes_polynomials_below_its_order_unchanged(m):
    """Natural ends: a polynomial of degree < m is not penalised at all, whatever λ."""
    t = uniform(60, 30.0)
    coef = [0.2, -0.4, 0.9, -0.3][:m]
    q = np.polynomial.polynomial.polyval(t, coef)
    q2 = np.polynomial.polynomial.polyval(t, np.polynomial.polynomial.polyder(coef, 2)) if m > 2 else 0 * t
    for lam in (1e-2, 1e2, 1e6):
        k = process(t, three(q), ProcessingSpec(whittaker_order=m, whittaker_lambda=lam))
        np.testing.assert_allclose(k.theta, three(q), atol=1e-10)
        np.testing.assert_allclose(k.theta_ddot, three(q2), atol=1e-6)


def test_savgol_exact_for_polynomials_up_to_its_order():
    t = uniform(80, 60.0)
    x = three(0.1 + t - 0.5 * t ** 2 + 0.3 * t ** 3 - 0.2 * t ** 4)
    k = process(t, x, ProcessingSpec(filter="none", derivative="savgol", savgol_window_s=0.3, savgol_polyorder=4))
    np.testing.assert_allclose(k.theta, x, atol=1e-10)
    np.testing.assert_allclose(k.theta_dot, three(1 - t + 0.9 * t ** 2 - 0.8 * t ** 3), atol=1e-8)
    np.testing.assert_allclose(k.theta_ddot, three(-1 + 1.8 * t - 2.4 * t ** 2), atol=1e-6)
    assert k.applied["derivative"]["window_frames"] == 19


@pytest.mark.parametrize("order", [3, 4])
def test_savgol_window_shorter_than_its_order_is_widened_to_an_odd_one(order):
    """A window shorter than the polynomial is widened to the shortest odd one that holds it (order + 1 or
    + 2). It was widened to an even one (4 for order 3, 6 for order 4), which scipy centres between two frames:
    every value, rate and acceleration half a frame late or early."""
    t = uniform(80, 60.0)
    coef = [0.1, 1.0, -0.5, 0.3, -0.2][:order + 1]
    x = three(sum(c * t ** i for i, c in enumerate(coef)))
    v = three(sum(i * c * t ** (i - 1) for i, c in enumerate(coef) if i))
    k = process(t, x, ProcessingSpec(filter="none", derivative="savgol", savgol_window_s=0.05,
                                     savgol_polyorder=order))
    assert k.applied["derivative"]["window_frames"] == order + 1 + order % 2
    np.testing.assert_allclose(k.theta, x, atol=1e-9)
    np.testing.assert_allclose(k.theta_dot, v, atol=1e-6)


def test_butterworth_passes_a_straight_line_exactly():
    t = uniform(90, 30.0)
    x = three(0.2 + 0.7 * t)
    k = process(t, x, ProcessingSpec(filter="butterworth", cutoff_hz=3.0))
    np.testing.assert_allclose(k.theta, x, atol=1e-12)
    np.testing.assert_allclose(k.theta_ddot, 0.0, atol=1e-9)


def test_spline_matches_scipy_make_smoothing_spline_for_a_given_lambda():
    rng = np.random.default_rng(3)
    t = uniform(120, 30.0)
    x = three(np.sin(2 * np.pi * 0.8 * t)) + rng.normal(0, 0.01, (120, 3))
    lam = 2e-5
    k = process(t, x, ProcessingSpec(filter="none", derivative="spline", spline_lambda=lam))
    for j in range(3):
        ref = make_smoothing_spline(t, x[:, j], lam=lam)
        np.testing.assert_allclose(k.theta[:, j], ref(t), atol=1e-9)
        np.testing.assert_allclose(k.theta_dot[:, j], ref(t, 1), atol=1e-7)
        np.testing.assert_allclose(k.theta_ddot[:, j], ref(t, 2), atol=1e-5)
    assert np.allclose(k.theta_ddot[[0, -1]], 0.0)  # natural ends


@pytest.mark.parametrize("spec, tol", [
    (ProcessingSpec(), 2e-3),
    (ProcessingSpec(filter="butterworth", cutoff_hz=6.0), 2e-3),
    (ProcessingSpec(filter="none"), 2e-3),
    (ProcessingSpec(filter="none", derivative="spline"), 1e-2),
    (ProcessingSpec(filter="none", derivative="savgol"), 5e-3),
])
def test_sinusoid_second_derivative_within_tolerance(spec, tol):
    """1.5 Hz at 60 fps, noise-free: interior θ̈ within tol of its amplitude."""
    t = uniform(301, 60.0)
    w = 2 * np.pi * 1.5
    k = process(t, three(0.3 * np.sin(w * t)), spec)
    m = bench.interior(k.time)
    err = np.abs(k.theta_ddot - three(-0.3 * w ** 2 * np.sin(w * t)))[m]
    assert err.max() / (1.5 * 0.3 * w ** 2) < tol


# --------------------------------------------------------------------------------------------
# Butterworth: Winter's correction, Nyquist, residual analysis
# --------------------------------------------------------------------------------------------

def test_winter_correction_factor():
    assert winter_correction_factor() == pytest.approx(0.802, abs=5e-4)
    assert winter_correction_factor(1, 2) == 1.0


@pytest.mark.parametrize("fc", [2.0, 6.0, 12.0])
def test_two_passes_are_minus_3_db_at_the_cutoff(fc):
    fs = 30.0
    t = uniform(60, fs)
    k = process(t, three(np.sin(t)), ProcessingSpec(filter="butterworth", cutoff_hz=fc))
    design = k.applied["filter"]["design_cutoff_hz"][0]
    if fc < 5:
        assert design == pytest.approx(fc / 0.802, rel=0.01)
    assert design < fs / 2
    sos = signal.butter(2, design, fs=fs, output="sos")
    _, h = signal.sosfreqz(sos, worN=[fc], fs=fs)
    assert abs(h[0]) ** 2 == pytest.approx(1 / np.sqrt(2), rel=1e-9)


@pytest.mark.parametrize("fc", [15.0, 20.0])
def test_cutoff_at_or_above_nyquist_is_refused(fc):
    t = uniform(60, 30.0)
    with pytest.raises(ProcessingError) as err:
        process(t, three(np.sin(t)), ProcessingSpec(filter="butterworth", cutoff_hz=fc))
    assert err.value.fault.path == ("processing", "cutoff_hz")
    assert "Nyquist" in str(err.value)


def test_residual_analysis_adapts_to_noise():
    mv = bench.reference_movement(2)
    cut = {}
    for noise in (0.1, 1.0):
        _, tw, th = bench.kinovea_export(mv, 60, noise, 2)
        k = process(tw, th, ProcessingSpec(filter="butterworth"))
        f = k.applied["filter"]
        assert f["cutoff_source"].startswith("residual analysis")
        cut[noise] = np.array(f["cutoff_hz"])
        assert np.all((cut[noise] > 0.5) & (cut[noise] < 10))
    assert np.all(cut[1.0] < cut[0.1])


# --------------------------------------------------------------------------------------------
# Time base
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("fps", [30.0, 29.97, 60.0, 240.0])
def test_kinovea_1ms_rounding_is_recognised_as_uniform_and_snapped(fps):
    t = uniform(300, fps, t0=-1.25)
    tw = np.rint(t * 1000) / 1000
    assert len(set(np.round(np.diff(tw), 6))) > 1  # e.g. 0.033 and 0.034 at 30 fps
    x = three(np.sin(2 * t))
    k = process(tw, x)
    a = k.applied["time"]
    assert a["method"] == "snapped"
    assert a["time_resolution_s"] == 0.001 and a["snap_tolerance_s"] == pytest.approx(0.0006)
    span = t[-1] - t[0]
    assert k.sample_rate_hz == pytest.approx(fps, rel=0.5e-3 / span)  # rounding of ±0.5 ms over the span
    np.testing.assert_allclose(k.time, t, atol=1e-4)
    np.testing.assert_allclose(np.diff(k.time), 1 / k.sample_rate_hz, rtol=1e-12)
    assert not k.interpolated.any() and a["interpolated_frames"] == 0
    np.testing.assert_array_equal(k.theta_raw, x)  # values are not moved
    assert any("snapped" in n for n in k.notes)


def test_exactly_uniform_times_are_left_alone():
    t = uniform(100, 50.0)
    k = process(t, three(np.sin(t)))
    assert k.applied["time"]["method"] == "uniform"
    np.testing.assert_allclose(k.time, t, atol=1e-12)


def test_dropped_frames_are_interpolated_and_flagged():
    fps = 30.0
    t = uniform(150, fps)
    x = three(np.sin(2 * np.pi * 0.7 * t))
    drop = [60, 61]
    tw = np.delete(np.rint(t * 1000) / 1000, drop)
    k = process(tw, np.delete(x, drop, axis=0))
    a = k.applied["time"]
    assert k.n_frames == 150 and a["dropped_frames"] == 2 and a["method"] == "snapped"
    assert np.flatnonzero(k.interpolated).tolist() == drop
    assert a["gaps"] == [{"kind": "dropped frames", "array": None, "angle": None,
                          "start_s": pytest.approx(2.0, abs=1e-3), "end_s": pytest.approx(61 / fps, abs=1e-3),
                          "frames": 2}]
    np.testing.assert_allclose(k.theta_raw[drop], x[drop], atol=2e-4)
    assert any("dropped frame" in n for n in k.notes)


def test_missing_values_are_interpolated_per_angle():
    t = uniform(120, 60.0)
    x = three(np.cos(3 * t))
    x[40:44, 1] = np.nan
    k = process(t, x)
    assert np.flatnonzero(k.interpolated).tolist() == [40, 41, 42, 43]
    (gap,) = k.applied["time"]["gaps"]
    assert gap["kind"] == "missing values" and gap["angle"] == 2 and gap["frames"] == 4
    np.testing.assert_allclose(k.theta_raw[40:44, 1], np.cos(3 * t[40:44]), atol=1e-5)


def test_long_gap_of_values_is_refused_with_its_location():
    t = uniform(200, 30.0)
    x = three(np.sin(t))
    x[70:80, 2] = np.nan  # 10 frames = 0.33 s
    with pytest.raises(ProcessingError) as err:
        process(t, x)
    assert err.value.fault.path == ("theta", 70, 2)
    assert "0.333 s" in str(err.value) and "max_gap_s" in str(err.value)
    # configurable
    k = process(t, x, ProcessingSpec(max_gap_s=0.5))
    assert k.interpolated.sum() == 10


def test_long_run_of_dropped_frames_is_refused_with_its_location():
    t = np.rint(uniform(200, 30.0) * 1000) / 1000
    x = three(np.sin(t))
    keep = np.r_[0:100, 108:200]
    with pytest.raises(ProcessingError) as err:
        process(t[keep], x[keep])
    assert err.value.fault.path == ("time", 100)  # the input row after the gap
    assert "dropped" in str(err.value)


def test_exact_duplicate_rows_are_dropped_with_a_note():
    t = uniform(60, 30.0)
    x = three(np.sin(t))
    td, xd = np.insert(t, 21, t[20]), np.insert(x, 21, x[20], axis=0)
    xd[[5, 6], 0] = np.nan
    td, xd = np.insert(td, 6, td[5]), np.insert(xd, 6, xd[5], axis=0)  # a duplicate holding a NaN
    k = process(td, xd)
    assert k.n_frames == 60
    assert k.applied["time"]["duplicates_dropped"] == [6, 22]
    assert any("duplicate" in n for n in k.notes)


def test_same_time_different_values_is_refused_at_the_value():
    t = uniform(60, 30.0)
    x = three(np.sin(t))
    td, xd = np.insert(t, 21, t[20]), np.insert(x, 21, x[20], axis=0)
    xd[21, 1] += 0.01  # θ2 of the repeated row disagrees
    with pytest.raises(TrajectoryError) as err:
        process(td, xd)
    assert err.value.fault.path == ("theta", 21, 1)
    assert "samples 20 and 21" in str(err.value)


def test_rows_at_one_time_that_agree_where_both_have_values_are_merged():
    """Kinovea 0.8's repeated timecodes: each repeat carries some tracks, NaN for the others."""
    t = uniform(60, 30.0)
    x = three(np.sin(t))
    td = np.insert(t, [11, 31, 31], [t[10], t[30], t[30]])  # one pair and one triple
    xd = np.insert(x, [11, 31, 31], [x[10], x[30], x[30]], axis=0)
    xd[10, 0] = np.nan   # the pair: θ1 only in the second row,
    xd[11, 1:] = np.nan  # θ2 and θ3 only in the first
    xd[32, :2] = np.nan  # the triple: θ3 in its first two rows, θ1 and θ2 in its first and last
    xd[33, 2] = np.nan
    xd[31, 2] = np.nan
    k = process(td, xd, ProcessingSpec(filter="none"))
    assert k.n_frames == 60 and not k.interpolated.any()
    np.testing.assert_array_equal(k.theta_raw, x)
    assert k.applied["time"]["duplicates_dropped"] == [11, 32, 33]
    assert any("merged into one sample per time" in n for n in k.notes)


def test_decreasing_time_is_refused_at_the_row():
    t = uniform(60, 30.0)
    t[33] = t[31]
    with pytest.raises(TrajectoryError) as err:
        process(t, three(np.sin(t)))
    assert err.value.fault.path == ("time", 33)


def test_non_uniform_times_are_resampled_or_refused():
    rng = np.random.default_rng(5)
    t = np.sort(uniform(400, 100.0) + rng.uniform(-3e-3, 3e-3, 400))
    x = three(np.sin(2 * np.pi * 0.5 * t))
    k = process(t, x)
    a = k.applied["time"]
    assert a["method"] == "resampled" and a["resampled"] and k.interpolated.mean() > 0.9
    assert k.sample_rate_hz == pytest.approx(100.0, rel=1e-3)
    np.testing.assert_allclose(k.theta_raw, three(np.sin(2 * np.pi * 0.5 * k.time)), atol=1e-4)
    with pytest.raises(ProcessingError) as err:
        process(t, x, ProcessingSpec(resample="never"))
    assert err.value.fault.path[0] == "time"


def test_resample_always_treats_rounded_times_as_exact():
    t = uniform(100, 30.0)
    k = process(np.rint(t * 1000) / 1000, three(np.sin(t)), ProcessingSpec(resample="always"))
    assert k.applied["time"]["method"] == "resampled" and k.interpolated.any()


def test_given_sample_rate_is_used_for_the_grid():
    t = np.rint(uniform(100, 30.0) * 1000) / 1000
    k = process(t, three(np.sin(t)), ProcessingSpec(sample_rate_hz=30.0))
    assert k.sample_rate_hz == 30.0 and k.applied["time"]["sample_rate_source"] == "given"
    assert k.applied["time"]["method"] == "snapped"


@pytest.mark.parametrize("spec", [{}, {"filter": "none"}, {"filter": "butterworth"},
                                  {"filter": "none", "derivative": "spline"}])
def test_a_given_sample_rate_whose_grid_has_too_few_frames_is_refused_there(spec):
    """3 s of 100 Hz samples at a given 1 Hz: a grid of 3 frames, fewer than the MIN_FRAMES any
    stage needs. Refused at sample_rate_hz (the differentiation and Butterworth's residual
    analysis raised IndexError and ValueError, and the spline answered on 3 frames); the rate
    the message asks for gives the frames it needs."""
    t = uniform(300, 100.0)
    with pytest.raises(ProcessingError) as err:
        process(t, three(np.sin(t)), ProcessingSpec(sample_rate_hz=1.0, **spec))
    assert err.value.fault.path == ("processing", "sample_rate_hz")
    assert "3 frame(s)" in str(err.value)
    least = float(err.value.fault.expected.split("at least ")[1].split(" Hz")[0])
    k = process(t, three(np.sin(t)), ProcessingSpec(sample_rate_hz=least * 1.001, **{**spec, "filter": "none"}))
    assert k.n_frames == MIN_FRAMES


@pytest.mark.parametrize("step", [5e-324, 1e-310])
def test_times_that_step_by_subnormal_seconds_are_refused_not_quoted(step):
    """Times 0, 5e-324, 1e-323, ... (increasing, finite): the fitted dt is 0 or its inverse infinite, and
    quoting that rate raised OverflowError (a 500, in /v1/inspect's estimate_rate too). Refused at the
    time; a step of 1e-300 s, whose rate is finite, is refused as out of range as before."""
    from hns_core.kinematics import estimate_rate

    t = step * np.arange(200)
    for call in (lambda: process(t, np.zeros((200, 3))), lambda: estimate_rate(t)):
        with pytest.raises(TrajectoryError) as err:
            call()
        assert err.value.fault.path == ("time",) and "not a recording" in str(err.value)
    with pytest.raises(TrajectoryError, match=r"outside 0\.01"):
        process(1e-300 * np.arange(200), np.zeros((200, 3)))
    assert estimate_rate(1e-300 * np.arange(200)).sample_rate_hz == pytest.approx(1e300)


def test_angles_missing_at_the_ends_are_trimmed():
    t = uniform(100, 30.0)
    x = three(np.sin(t))
    x[:5, 0] = np.nan
    x[-3:, 2] = np.nan
    k = process(t, x)
    assert k.n_frames == 92 and k.time[0] == pytest.approx(t[5])
    assert k.applied["time"]["trimmed"] == {"start_frames": 5, "end_frames": 3}


def test_unusable_arrays_are_refused():
    t = uniform(20, 30.0)
    with pytest.raises(TrajectoryError):
        process(t, np.zeros((20, 2)))
    x = three(np.sin(t))
    x[3, 1] = np.inf
    with pytest.raises(TrajectoryError) as err:
        process(t, x)
    assert err.value.fault.path == ("theta", 3, 1)
    x = three(np.sin(t))
    x[:, 2] = np.nan
    with pytest.raises(TrajectoryError):
        process(t, x)
    with pytest.raises(TrajectoryError):
        process(t[:4], x[:4])


# --------------------------------------------------------------------------------------------
# Derivatives given by the caller
# --------------------------------------------------------------------------------------------

def test_given_derivatives_are_used_as_given():
    t = np.rint(uniform(90, 30.0) * 1000) / 1000
    x = three(np.sin(t))
    v, a = three(np.cos(t)) * 1.01, three(-np.sin(t)) * 0.99  # deliberately not the derivatives
    k = process(t, x, theta_dot=v, theta_ddot=a)
    np.testing.assert_array_equal(k.theta_dot, v)
    np.testing.assert_array_equal(k.theta_ddot, a)
    np.testing.assert_array_equal(k.theta, x)  # θ is not smoothed when it comes with its derivatives
    assert k.applied["filter"]["type"] == "none"
    assert k.applied["derivative"]["method"] == "given"
    assert k.applied["given"] == {"theta_dot": True, "theta_ddot": True}
    assert not k.edge.any()


def test_given_theta_dot_alone_is_differentiated_once():
    t = uniform(180, 60.0)
    w = 2 * np.pi * 0.8
    v = three(w * np.cos(w * t))
    k = process(t, three(np.sin(w * t)), theta_dot=v)
    np.testing.assert_array_equal(k.theta_dot, v)
    m = bench.interior(k.time)
    np.testing.assert_allclose(k.theta_ddot[m], three(-w ** 2 * np.sin(w * t))[m], atol=1e-3 * w ** 2 * 1.5)
    assert "theta_dot given" in k.applied["derivative"]["source"]


def test_given_theta_ddot_without_theta_dot_is_refused():
    t = uniform(30, 30.0)
    with pytest.raises(ProcessingError) as err:
        process(t, three(np.sin(t)), theta_ddot=three(np.sin(t)))
    assert err.value.fault.path == ("theta_dot",)


def test_given_derivatives_follow_the_time_base():
    t = uniform(90, 30.0)
    x, v, a = three(np.sin(t)), three(np.cos(t)), three(-np.sin(t))
    drop = [40]
    k = process(np.delete(t, drop), np.delete(x, drop, 0), theta_dot=np.delete(v, drop, 0),
                theta_ddot=np.delete(a, drop, 0))
    assert k.n_frames == 90
    np.testing.assert_allclose(k.theta_ddot[40], a[40], atol=1e-5)


# --------------------------------------------------------------------------------------------
# The spec and what is echoed
# --------------------------------------------------------------------------------------------

def test_spec_is_frozen_and_round_trips_through_json():
    spec = ProcessingSpec(filter="butterworth", cutoff_hz=5.0, derivative="savgol")
    with pytest.raises(FrozenInstanceError):
        spec.cutoff_hz = 4.0  # type: ignore[misc]
    d = json.loads(json.dumps(spec.as_dict()))
    assert ProcessingSpec(**d) == spec
    assert spec.changed() == ["filter", "cutoff_hz", "derivative"]
    assert ProcessingSpec().changed() == []


def test_spec_field_types_are_simple():
    for name, value in ProcessingSpec().as_dict().items():
        assert isinstance(value, (str, int, float, bool)) or value is None, name


@pytest.mark.parametrize("field, value", [
    ("filter", "kalman"), ("cutoff_hz", -1.0), ("cutoff_hz", "6"), ("filter_order", 0), ("derivative", "fd"),
    ("central_accuracy", 3), ("max_gap_s", -0.1), ("resample", "sometimes"), ("whittaker_order", 7),
    ("winter_correction", 1), ("sample_rate_hz", 0.0), ("edge_s", float("nan")), ("savgol_polyorder", 1),
])
def test_impossible_spec_values_are_refused_with_their_path(field, value):
    with pytest.raises(ProcessingError) as err:
        ProcessingSpec(**{field: value})
    assert err.value.fault.path == ("processing", field)


def test_applied_records_everything_and_is_json():
    mv = bench.reference_movement(0)
    _, tw, th = bench.kinovea_export(mv, 30, 0.3, 0)
    k = process(tw, th)
    a = k.applied
    json.dumps(a, allow_nan=False)
    assert a["spec"] == ProcessingSpec().as_dict() and a["changed"] == []
    t = a["time"]
    assert t["method"] == "snapped" and t["sample_rate_hz"] == pytest.approx(30, rel=1e-5)
    assert t["input_frames"] == tw.shape[0] == t["output_frames"]
    f = a["filter"]
    assert f["type"] == "whittaker" and f["order"] == [4, 4, 4] and f["lambda_source"] == "block_cv"
    assert len(f["lambda"]) == 3 and all(1.0 < c < 6.0 for c in f["equivalent_cutoff_hz"])
    assert f["gcv"]["frames_used"] == k.n_frames
    b = f["block_cv"]  # every choice made from the data, and what each criterion chose
    assert b["frames_used"] == k.n_frames and b["block_s"] == 0.05 and b["block_frames_each_side"] == 1  # floor(1.5)
    assert f["lambda"] == [max(g, c) for g, c in zip(b["gcv_lambda"], b["block_cv_lambda"])]
    assert b["decided_by"] == ["block_cv" if c > g else "gcv" for g, c in zip(b["gcv_lambda"], b["block_cv_lambda"])]
    d = a["derivative"]
    assert d["method"] == "central" and d["accuracy"] == 4 and d["source"] == "computed"
    e = a["edge"]
    assert e["count"] == int(k.edge.sum()) and e["rule"] == "auto" and e["why"]
    assert a["units"]["theta_ddot"] == "rad/s²"
    # reproducible from its own output
    again = process(tw, th, ProcessingSpec(**a["spec"]))
    np.testing.assert_array_equal(again.theta_ddot, k.theta_ddot)


def test_applied_butterworth_echo():
    t = uniform(200, 60.0)
    k = process(t, three(np.sin(3 * t)), ProcessingSpec(filter="butterworth", cutoff_hz=4.0))
    f = k.applied["filter"]
    assert f["cutoff_hz"] == [4.0] * 3 and f["cutoff_source"] == "given"
    assert f["passes"] == 2 and f["order_per_pass"] == 2 and f["overall_order"] == 4
    assert f["winter_correction_factor"] == pytest.approx(0.802, abs=5e-4)
    assert f["design_cutoff_hz"][0] == pytest.approx(4.0 / 0.802, rel=0.01)
    assert f["pad_frames"] == 30  # two periods of the cutoff
    assert k.applied["edge"]["frames_each_end"] == 30  # two periods of 4 Hz at 60 fps


def test_fields_without_effect_are_reported():
    t = uniform(60, 30.0)
    k = process(t, three(np.sin(t)), ProcessingSpec(cutoff_hz=6.0))
    assert k.applied["ignored"] == ["cutoff_hz"]
    assert any("cutoff_hz" in n and "no effect" in n for n in k.notes)


def test_result_arrays_are_read_only_and_shaped():
    t = uniform(60, 30.0)
    k = process(t, three(np.sin(t)))
    assert isinstance(k, Kinematics)
    for name in ("theta", "theta_raw", "theta_dot", "theta_ddot"):
        arr = getattr(k, name)
        assert arr.shape == (60, 3) and not arr.flags.writeable
    assert k.time.shape == k.edge.shape == k.interpolated.shape == (60,)
    assert k.edge.dtype == bool and k.interpolated.dtype == bool


# --------------------------------------------------------------------------------------------
# Numerics behind GCV, and speed
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("fs", [30.0, 240.0])
def test_spline_spectral_trace_is_within_one_of_the_exact_trace(fs):
    """The cubic spline's GCV uses tr H from its gain at the DCT frequencies; the exact trace
    is that of the dense hat matrix (I + λ Q R⁻¹ Qᵀ)⁻¹ (Green & Silverman 1994, §2.3)."""
    n, h = 200, 1.0 / fs
    Q = np.zeros((n, n - 2))
    for i in range(n - 2):
        Q[i:i + 3, i] = np.array([1.0, -2.0, 1.0]) / h
    R = np.diag(np.full(n - 2, 2 * h / 3)) + np.diag(np.full(n - 3, h / 6), 1) + np.diag(np.full(n - 3, h / 6), -1)
    K = Q @ np.linalg.solve(R, Q.T)
    for f in (0.3, 1.0, 3.0, 10.0):
        lam = float(spline_lambda_for(f, fs))
        exact = np.trace(np.linalg.inv(np.eye(n) + lam * K))
        approx = spectral_trace(lambda lam_, om: reinsch_gain(lam_, h, om), np.array([lam]), n)[0]
        assert abs(exact - approx) < 1.0


def test_gcv_smooths_more_when_there_is_more_noise():
    mv = bench.reference_movement(1)
    lam = {}
    for noise in (0.1, 1.0):
        _, tw, th = bench.kinovea_export(mv, 60, noise, 1)
        lam[noise] = np.array(process(tw, th).applied["filter"]["lambda"])
    assert np.all(lam[1.0] > 10 * lam[0.1])


def test_long_recordings_choose_the_smoothing_on_windows():
    n = 50_000
    rng = np.random.default_rng(1)
    t = uniform(n, 100.0)
    x = three(np.sin(2 * np.pi * 0.5 * t)) + rng.normal(0, 0.005, (n, 3))
    k = process(t, x, ProcessingSpec(auto_max_frames=8000))
    g = k.applied["filter"]["gcv"]
    assert g["windows"] == 4 and g["frames_used"] == 8000


def test_a_million_frames_are_snapped_smoothed_and_differentiated():
    """The whole pipeline at full length (its speed is measured by bench/bench_differentiation.py,
    not here): GCV on windows, then the whole recording smoothed and differentiated."""
    n = 1_000_000
    rng = np.random.default_rng(2)
    t = np.rint(uniform(n, 240.0) * 1000) / 1000
    x = three(np.sin(0.7 * t)) + rng.normal(0, 0.005, (n, 3))
    k = process(t, x)
    assert k.n_frames == n and k.applied["time"]["method"] == "snapped"
    assert k.applied["filter"]["gcv"]["windows"] == 4
    # A 0.11 Hz movement at 240 fps wants more smoothing than order 4 reaches in float64 (its
    # search floor, 1.62 Hz): said so, the search redone at order 3, and the noise (0.005 rad) is
    # still cut nearly tenfold in θ.
    f = k.applied["filter"]
    assert f["order"] == [4, 4, 3] and f["order_3_tried"]["angles"] == ["θ1 (trunk)", "θ2 (neck)"]
    assert any("order 3 used there instead" in note and "1.62 Hz" in note for note in k.notes), k.notes
    assert any("order 3, tried, ended at or next to its floor too" in note for note in k.notes), k.notes
    kept = process(t[:100_000], x[:100_000], ProcessingSpec(whittaker_order=4))
    assert kept.applied["filter"]["gcv"]["at_search_bound"] == ["most smoothing"] * 3
    assert any("GCV wanted more smoothing" in note for note in kept.notes)
    inner = ~k.edge
    truth = three(np.sin(0.7 * k.time))[inner]
    assert np.all(np.sqrt(np.mean((k.theta[inner] - truth) ** 2, axis=0)) < 0.001)
    assert np.all(np.sqrt(np.mean((k.theta_ddot[inner] + 0.49 * truth) ** 2, axis=0)) < 0.05)


def test_the_frames_estimate_bounds_the_grid_before_any_work():
    """frames_estimate (what the service's budget counts before the work) is at least the grid the time
    base builds, at most its cap, and never fails on times the time base refuses."""
    import warnings

    from hns_core.kinematics.timebase import frames_estimate

    t = np.arange(300) / 100.0
    theta = np.column_stack([0.1 * np.sin(t), 0.2 * np.cos(t), 0.05 * t])
    gappy = np.delete(np.arange(400) / 100.0, np.r_[100:105, 200:204])  # dropped frames, filled
    cases = [(t, ProcessingSpec()), (t, ProcessingSpec(sample_rate_hz=250.0, resample="always")),
             (gappy, ProcessingSpec())]
    for times, spec in cases:
        th = np.column_stack([0.1 * np.sin(times), 0.2 * np.cos(times), 0.05 * times])
        built = process(times, th, spec).n_frames
        estimate = frames_estimate(times, spec, 10**6)
        assert built <= estimate <= built + 1, (spec.sample_rate_hz, built, estimate)
    assert frames_estimate(t, ProcessingSpec(sample_rate_hz=1e5), 1000) == 1000  # capped
    assert frames_estimate(t[:1], ProcessingSpec(), 10) == 1
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow on hostile times: the time base refuses them later
        assert frames_estimate([-1.7e308, 0.0, 1.7e308], ProcessingSpec(), 10**6) == 3
        assert frames_estimate([0.0, 5e-324, 1e-323, 1e8], ProcessingSpec(), 10**6) == 10**6
    assert process(t, theta).n_frames == frames_estimate(t, ProcessingSpec(), 10**6)
