"""The per-frame uncertainty (hns_core/uncertainty): operators against the whole operator, the noise
spectrum's fit, the noise part against Monte Carlo, the subject part against central differences, the
smoothing part's identity, noise-free input, chunking, bad input."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import toeplitz

from hns_core import kernels, uncertainty
from hns_core.dynamics import Chain
from hns_core.errors import SubjectError
from hns_core.kinematics import ProcessingSpec, process
from hns_core.subject import DEFAULTS, Subject
from hns_core.uncertainty import population as pop
from hns_core.uncertainty.operators import (
    FAR_TOLERANCE,
    ROWS_MAX_ENTRIES,
    central_rows,
    end_block,
    end_covariance,
    end_residual_variance,
    end_rows,
    half_line_rows,
    integration_grid,
    interior_covariance,
    row_covariance,
    theta_operator,
)
from hns_core.uncertainty.spectra import NoiseSpectrum
from hns_core.uncertainty.subject_part import check_sd

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
import mocap_signals as ms

DEG = math.pi / 180.0
SPECTRA = [NoiseSpectrum(100.0, 1e-6), NoiseSpectrum(100.0, 1e-6, "ar1", 4e-5, 6.4),
           NoiseSpectrum(100.0, 2e-6, "ar2", 4e-5, 15.0, 0.2)]


def _recording(n: int = 700, fs: float = 100.0, noise: str = "marker", seed: int = 0):
    mv, t, y = ms.recording("brisk", noise, fs, seed)
    return mv, t[:n], y[:n]


def _dense_rows(op, n: int) -> np.ndarray:
    """The whole operator (3, n, n): row t of output a, applied to every unit impulse."""
    return np.stack([a if a is not None else np.zeros((n, n)) for a in op.apply(np.eye(n))])


def _autocov(S: NoiseSpectrum, n: int) -> np.ndarray:
    om = np.pi * np.arange(32 * n + 1) / (32 * n)
    return np.fft.irfft(S(om))[:n]


@pytest.mark.parametrize("spec", [ProcessingSpec(), ProcessingSpec(filter="butterworth"),
                                  ProcessingSpec(derivative="spline"), ProcessingSpec(filter="none"),
                                  ProcessingSpec(whittaker_order=3, whittaker_lambda=2e4),
                                  ProcessingSpec(filter="none", central_accuracy=2),
                                  ProcessingSpec(derivative="savgol"),
                                  ProcessingSpec(filter="none", derivative="savgol"),
                                  ProcessingSpec(filter="none", derivative="spline"),
                                  ProcessingSpec(derivative="savgol", savgol_window_s=0.05,
                                                 savgol_polyorder=3)],
                         ids=["default", "butterworth", "spline", "none", "order3", "none-central2", "savgol",
                              "none-savgol", "none-spline", "savgol-short"])
def test_end_rows_are_the_whole_operators(spec: ProcessingSpec) -> None:
    """The rows computed on the truncated problem equal the whole operator's; their covariances under
    coloured noise equal the dense quadratic forms; far from the ends the rows' covariance is the
    interior one (the spectral integral). (No filter and the second-order central stencil: a block of
    K + 1 = 3 columns, too few for the one-sided second difference at the end, raised IndexError.)"""
    _, t, y = _recording()
    n = t.size
    k = process(t, y, spec)
    op = theta_operator(2, "θ3", k.applied, k.sample_rate_hz)
    factored = end_block(op, n).given_rows is None  # white noise's Gram matrices from the banded factor
    W, K = end_rows(op, n)
    full = _dense_rows(op, n)
    scale = np.abs(full).max()
    assert np.abs(W - full[:, :K, :W.shape[2]]).max() <= 3 * FAR_TOLERANCE * scale
    if W.shape[2] < n:
        assert np.abs(full[:, :K, W.shape[2]:]).max() <= 3 * FAR_TOLERANCE * scale
    grid, weights, n_grid = integration_grid([op])
    T = op.transfers(grid, n_grid)
    for S in SPECTRA:
        R = toeplitz(_autocov(S, n))
        C = end_covariance(op, n, S)
        rc = row_covariance(W, S)
        d = np.sqrt(np.einsum("kaa->ka", rc))
        d = np.maximum(d, 1e-9 * d.max())  # an output the error does not reach, or barely
        if factored and S.kind == "white":
            # the rows end N frames in (their tail below FAR_TOLERANCE): the factor's Gram matrices, of a
            # longer problem, differ from theirs by that truncation's square, a few 1e-9 of the sds' scale
            assert (np.abs(C - rc) / (d[:, :, None] * d[:, None, :])).max() <= 3e-8
        elif kernels.ENABLED and S.kind != "white":
            # the compiled forms are exact for the AR noise: against the dense quadratic forms under its
            # autocovariance (the FFT's forms alias it over 16 decay lengths: 1.1e-6 for the AR(2) and the 31
            # rows of 61 frames of Savitzky–Golay without a filter)
            N = W.shape[2]
            exact = np.einsum("akn,nm,bkm->kab", W, R[:N, :N], W)
            assert (np.abs(C - exact) / (d[:, :, None] * d[:, None, :])).max() <= 1e-9
            assert (np.abs(C - rc) / (d[:, :, None] * d[:, None, :])).max() <= 2e-6
        else:
            assert np.allclose(C, rc, rtol=1e-9, atol=1e-12 * np.abs(C).max())
        for i in sorted({0, 1, 2, K // 3, K - 1} & set(range(K))):  # K is 2 for the bare second-order stencil
            dense = np.array([[full[a, i] @ R @ full[b, i] for b in range(3)] for a in range(3)])
            assert np.abs(C[i] - dense).max() <= 3 * FAR_TOLERANCE * np.abs(dense).max()
        mid = n // 2
        dense_mid = np.array([[full[a, mid] @ R @ full[b, mid] for b in range(3)] for a in range(3)])
        inner = interior_covariance(T, T, S(grid), weights)
        assert np.allclose(np.diag(inner), np.diag(dense_mid), rtol=1e-4)
        assert np.allclose(np.diag(C[K - 1]), np.diag(inner), rtol=1e-2)


@pytest.mark.parametrize("w, p", [(61, 6), (5, 2), (7, 3), (31, 4), (9, 8)])
def test_savgol_rows_are_scipys_filter(w: int, p: int) -> None:
    """Savitzky–Golay's first rows as a matrix (its stencil, its end polynomials) equal scipy's savgol_filter
    (mode "interp") run on unit impulses, for the value and both derivatives."""
    from scipy import signal

    from hns_core.uncertainty.operators import savgol_rows
    n, K, dt = 200, 80, 0.01
    c = max(K + (w - 1) // 2, w)
    for d in (0, 1, 2):
        full = signal.savgol_filter(np.eye(n), w, p, deriv=d, delta=dt, axis=0, mode="interp")
        rows = savgol_rows(w, p, d, dt, K, c)
        assert np.abs(rows - full[:K, :c]).max() <= 1e-10 * np.abs(full).max()
        assert not full[:K, c:].any()  # nothing beyond the frames they read


@pytest.mark.parametrize("lam", [1e-8, 1e-5, 1e-2])
def test_spline_rows_are_the_spline_of_unit_impulses(lam: float) -> None:
    """The spline's first rows from banded solves with a few impulses (its value, rate, acceleration) equal
    spline_derivatives run on every unit impulse."""
    from hns_core.kinematics.derivatives import spline_derivatives
    from hns_core.uncertainty.operators import spline_rows
    n, K, dt = 300, 40, 0.01
    full = spline_derivatives(np.eye(n), dt, np.full(n, lam))
    for a, rows in enumerate(spline_rows(n, dt, lam, K)):
        assert np.abs(rows - full[a][:K]).max() <= 1e-9 * np.abs(full[a]).max()


@pytest.mark.parametrize("m, lam", [(2, 50.0), (3, 2e5), (4, 3e4), (4, 1e8), (4, 3e10)])
def test_half_line_rows_are_the_smoother(m: int, lam: float) -> None:
    """The smoother's first rows in closed form (half-line) equal the project's exact solver
    (sine basis) applied to unit impulses on a long problem."""
    from hns_core.kinematics.whittaker import Whittaker
    N, c = 900, 60
    E = np.zeros((N, c))
    E[np.arange(c), np.arange(c)] = 1.0
    exact = Whittaker(E, m).smooth(lam).T
    rows = half_line_rows(m, lam, c, 500)
    assert np.abs(rows - exact[:, :500]).max() <= 1e-5 * np.abs(exact).max()


def test_spectrum_fit_recovers_white_and_correlated_noise() -> None:
    """On the benchmark's motion: white noise is found white at its level; marker noise (0.1° white
    plus 0.4° AR(1), 25 ms) is found correlated, at about its level."""
    for noise, colour, sd_deg in (("white", "white", 0.3), ("marker", "ar1", math.hypot(0.1, 0.4))):
        _, t, y = ms.recording("brisk", noise, 200.0, 3)
        k = process(t, y)
        srcs, _, echo, _ = uncertainty.noise.noise_sources(k)
        for a in echo["angles"]:
            assert a["model"] == colour
            assert abs(a["sd_rad"] / DEG / sd_deg - 1) < 0.1


@pytest.mark.parametrize("window_s, polyorder, fs", [(0.6, 6, 100.0), (0.05, 3, 200.0)])
def test_savgol_without_a_filter_finds_white_noise_at_its_level(window_s: float, polyorder: int, fs: float) -> None:
    """Savitzky–Golay's own smoothing (no filter before it) leaves a residual whose power transfer is
    |1 − T|² with T its stencil's gain, negative in parts of its stopband: white noise is found white at
    its level (the fit once took |1 − |T||² and found the noise 6 % too high with the default window
    at 100 Hz, 16 % and coloured with a short cubic one at 200 Hz)."""
    spec = ProcessingSpec(filter="none", derivative="savgol", savgol_window_s=window_s, savgol_polyorder=polyorder)
    ratios = []
    for seed in (3, 4):
        _, t, y = ms.recording("brisk", "white", fs, seed)
        _, _, echo, _ = uncertainty.noise.noise_sources(process(t, y, spec))
        for a in echo["angles"]:
            assert a["model"] == "white"
            ratios.append(a["sd_rad"] / DEG / ms.WHITE_DEG)
    assert abs(np.mean(ratios) - 1) < 0.03


def _mc(noise: str, fs: float, realisations: int, subject: Subject) -> tuple[float, float]:
    """(median noise part / Monte Carlo spread, coverage of the noise band) over interior frames."""
    mv = ms.motion("brisk", 1)
    t = np.arange(round(10.0 * fs) + 1) / fs
    inner = (t >= 1.0) & (t <= t[-1] - 1.0)
    chain = Chain(subject)
    F_true = chain.inverse_dynamics(*mv(t), mass_matrix=False).F[inner]
    Fs, sds = [], []
    for r in range(realisations):
        k = process(t, mv(t)[0] + ms.noise(noise, t, 500 + r))
        Fs.append(chain.inverse_dynamics(k.theta, k.theta_dot, k.theta_ddot, mass_matrix=False).F[inner])
        sds.append(uncertainty.estimate(k, subject).parts["noise"]["F"][inner])
    Fs, sds = np.array(Fs), np.array(sds)
    ratio = float(np.median(np.sqrt((sds ** 2).mean(0)) / Fs.std(0, ddof=1)))
    return ratio, float((np.abs(Fs - F_true) <= 1.96 * sds).mean())


@pytest.mark.parametrize("noise", ["white", "marker"])
def test_noise_part_is_the_monte_carlo_spread(noise: str) -> None:
    ratio, coverage = _mc(noise, 100.0, 40, Subject.default())
    assert 0.85 <= ratio <= 1.15
    assert 0.9 <= coverage <= 0.98


_VARIANTS = {
    "whittaker2-gcv": (ProcessingSpec(whittaker_order=2, whittaker_lambda="gcv"), 100.0, False),
    "whittaker3-gcv": (ProcessingSpec(whittaker_order=3, whittaker_lambda="gcv"), 100.0, False),
    "butterworth-auto": (ProcessingSpec(filter="butterworth"), 100.0, False),
    "butterworth-6hz": (ProcessingSpec(filter="butterworth", cutoff_hz=6.0), 100.0, False),
    "none-central4": (ProcessingSpec(filter="none"), 100.0, False),
    "none-central2": (ProcessingSpec(filter="none", central_accuracy=2), 100.0, False),
    "savgol": (ProcessingSpec(derivative="savgol"), 100.0, False),
    "none-savgol": (ProcessingSpec(filter="none", derivative="savgol"), 100.0, False),
    "savgol-short": (ProcessingSpec(derivative="savgol", savgol_window_s=0.05, savgol_polyorder=3), 100.0, False),
    "none-savgol-short": (ProcessingSpec(filter="none", derivative="savgol", savgol_window_s=0.05,
                                         savgol_polyorder=3), 100.0, False),
    "spline-gcv": (ProcessingSpec(derivative="spline"), 100.0, False),
    "none-spline": (ProcessingSpec(filter="none", derivative="spline"), 100.0, False),
    "none-spline-fixed": (ProcessingSpec(filter="none", derivative="spline", spline_lambda=1e-6), 100.0, False),
    "theta-dot-given": (ProcessingSpec(), 100.0, True),
    "none-savgol-30hz": (ProcessingSpec(filter="none", derivative="savgol"), 30.0, False),
    "butterworth-6hz-30hz": (ProcessingSpec(filter="butterworth", cutoff_hz=6.0), 30.0, False),
    "none-spline-200hz": (ProcessingSpec(filter="none", derivative="spline"), 200.0, False),
    "savgol-200hz": (ProcessingSpec(derivative="savgol"), 200.0, False),
}
_THETA_DOT_SD = 0.05


def _stated_white(kin, **_):
    """noise_sources with the noise stated exactly (the simulation's): white, of sd WHITE_DEG in θ (and
    _THETA_DOT_SD in a given θ̇), constant level, uncorrelated angles; nothing estimated."""
    from hns_core.kinematics.timebase import ANGLE_NAMES
    from hns_core.uncertainty.noise import Source
    from hns_core.uncertainty.operators import derivative_operator
    from hns_core.uncertainty.spectra import white
    applied, fs = kin.applied, kin.sample_rate_hz
    through = not applied["given"]["theta_dot"]
    sources = [Source(f"θ{j + 1}", j, theta_operator(j, ANGLE_NAMES[j], applied, fs, through_derivatives=through),
                      white(ms.WHITE_DEG * DEG, fs, {})) for j in range(3)]
    if not through:
        sources += [Source(f"θ̇{j + 1}", j, derivative_operator(j, ANGLE_NAMES[j], applied, fs),
                           white(_THETA_DOT_SD, fs, {}), echo={"part": "theta_dot"}) for j in range(3)]
    return sources, {}, {}, []


@pytest.mark.parametrize("variant", list(_VARIANTS))
def test_noise_part_is_the_monte_carlo_spread_for_every_processing(variant: str, monkeypatch) -> None:
    """The noise part of the non-default processings against Monte Carlo, with the noise stated exactly so
    that only its propagation is tested (the time base, filter, derivative method, the ends' exact rows and
    the interior's transfer functions, the linearised dynamics): the RMS predicted sd over the spread of F
    (median over frames and forces) in the interior (1 s from either end; 0.85–1.15) and over the first and
    last 0.5 s (the end rows; 0.75–1.33, 24 realisations' spread being wider over those fewer frames). A
    Savitzky–Golay interior band taken from an impulse too close to an end had 1.9× the sd in θ̇."""
    spec, fs, given = _VARIANTS[variant]
    monkeypatch.setattr(uncertainty, "noise_sources", _stated_white)
    subject = Subject.default()
    chain = Chain(subject)
    mv = ms.motion("brisk", 1)
    t = np.arange(min(round(8.0 * fs), 999) + 1) / fs
    th_true, thd_true, _ = mv(t)
    Fs, sds = [], []
    for r in range(24):
        kw = {}
        if given:
            kw["theta_dot"] = thd_true + np.random.default_rng(700 + r).normal(0.0, _THETA_DOT_SD, th_true.shape)
        k = process(t, th_true + ms.noise("white", t, 500 + r), spec, **kw)
        Fs.append(chain.inverse_dynamics(k.theta, k.theta_dot, k.theta_ddot, mass_matrix=False).F)
        sds.append(uncertainty.estimate(k, subject).parts["noise"]["F"])
    Fs, sds = np.array(Fs), np.array(sds)
    ratio = np.sqrt((sds ** 2).mean(0)) / Fs.std(0, ddof=1)
    regions = {"interior": ((t >= 1.0) & (t <= t[-1] - 1.0), (0.85, 1.15)),
               "start": (t < 0.5, (0.75, 1.33)), "end": (t > t[-1] - 0.5, (0.75, 1.33))}
    for name, (where, (lo, hi)) in regions.items():
        assert lo <= float(np.median(ratio[where])) <= hi, (name, float(np.median(ratio[where])))


def test_a_grid_denser_than_the_samples_is_said_to_narrow_the_band() -> None:
    """Angles sampled at 100 Hz, answered at 200 Hz: half the frames are interpolated, and the noise part,
    which takes every frame as measured, is narrower than the spread of F over noise realisations (about
    0.7×): the answer says so, names the rate that gives a calibrated band, and its echo says the band is
    not calibrated. At the recording's own rate there is no such note, and the band is calibrated."""
    subject = Subject.default()
    chain = Chain(subject)
    mv = ms.motion("brisk", 1)
    t = np.arange(601) / 100.0
    inner = slice(200, -200)
    for rate, narrow in ((200.0, True), ("auto", False)):
        Fs, sds = [], []
        for r in range(16):
            k = process(t, mv(t)[0] + ms.noise("white", t, 900 + r), ProcessingSpec(sample_rate_hz=rate))
            Fs.append(chain.inverse_dynamics(k.theta, k.theta_dot, k.theta_ddot, mass_matrix=False).F[inner])
            u = uncertainty.estimate(k, subject)
            sds.append(u.parts["noise"]["F"][inner])
        ratio = float(np.median(np.sqrt((np.array(sds) ** 2).mean(0)) / np.array(Fs).std(0, ddof=1)))
        said = [x for x in u.notes if x.startswith("the noise part is too narrow here")]
        echo = u.applied["noise"]["time_base"]
        if narrow:
            assert ratio < 0.85, ratio
            assert len(said) == 1 and "2× denser" in said[0] and "about 100 Hz" in said[0]
            assert echo["calibrated"] is False and echo["frames_per_sample"] > 1.9
        else:
            assert 0.85 <= ratio <= 1.15, ratio
            assert not said and echo["calibrated"] is True and echo["interpolated_frames"] == 0


def test_noise_free_input_has_a_negligible_noise_part() -> None:
    for fs in (30.0, 100.0, 500.0):
        mv = ms.motion("fast", 0)
        t = np.arange(round(6 * fs) + 1) / fs
        k = process(t, mv(t)[0])
        F = Chain(Subject.default()).inverse_dynamics(k.theta, k.theta_dot, k.theta_ddot, mass_matrix=False).F
        u = uncertainty.estimate(k, Subject.default())
        assert np.all(u.parts["noise"]["F"].max(axis=0) < 0.01 * np.abs(F).max(axis=0))


def test_totals_are_the_root_sum_square_and_chunks_do_not_matter() -> None:
    _, t, y = _recording(1200, noise="marker")
    k = process(t, y)
    sub = Subject.create(height=1.8, stiffness=[500.0, 300.0, 200.0])
    a = uncertainty.estimate(k, sub)
    b = uncertainty.estimate(k, sub, chunk=97)
    for key in ("F", "joint_moments"):
        rss = np.sqrt(sum(a.parts[p][key] ** 2 for p in uncertainty.PARTS))
        assert np.allclose(getattr(a, key), rss, rtol=1e-12)
        assert np.allclose(getattr(a, key), getattr(b, key), rtol=1e-10)
    # the joint moments' noise part is not the root-sum-square of F's: the parts of F are correlated
    assert not np.allclose(a.parts["noise"]["joint_moments"][:, 0],
                           np.sqrt((a.parts["noise"]["F"] ** 2).sum(axis=1)), rtol=1e-3)


# --- the subject part against central differences ---------------------------------------------

def _perturbed(subject: Subject, name: str, h: float) -> Subject:
    """The subject with primary ``name`` moved by h, everything that follows it following."""
    kw: dict = {"height": subject.height, "mass": subject.mass, "stiffness": list(subject.stiffness),
                "gravity": subject.gravity}
    given = {s.name: {key: getattr(s, key) for key in ("length", "mass", "com", "inertia")
                      if subject.sources.get(f"{s.name}.{key}") == "given"} for s in subject.segments}
    if name in ("height", "mass", "gravity"):
        kw[name] += h
    elif name.startswith("stiffness"):
        kw["stiffness"][int(name[-2])] += h
    else:
        seg, what = name.split(".")
        s = getattr(subject, seg)
        d = DEFAULTS["segments"][seg]
        if what == "length_fraction":
            given[seg]["length"] = (d["length_fraction"] + h) * kw["height"]
        elif what == "mass_fraction":
            given[seg]["mass"] = (d["mass_fraction"] + h) * kw["mass"]
        elif what == "com_fraction":
            given[seg]["com"] = (d["com_fraction"] + h) * s.length
        elif what == "inertia_factor":
            kappa = {"rod": 1 / 12, "sphere": 1 / 10}[d["inertia_model"]]
            given[seg]["inertia"] = (kappa + h) * s.mass * s.length ** 2
        else:
            given[seg][what] = getattr(s, what) + h
    return Subject.create(**kw, **given)


@pytest.mark.parametrize("subject, sd, model, moving", [
    (Subject.default(), None, "nonlinear", False),
    (Subject.default(), None, "linear", True),
    (Subject.create(height=1.62, mass=58.0, trunk={"length": 0.47}, head={"mass": 4.1},
                    stiffness=[800.0, 400.0, 300.0]),
     {"height": 0.01, "trunk": {"length": 0.02, "com": 0.01}, "head": {"mass": 0.3}, "stiffness": [80, 0, 30],
      "gravity": 0.01}, "nonlinear", True),
], ids=["default", "linear-moving-base", "given-values-springs"])
def test_subject_part_is_central_differences(subject: Subject, sd, model: str, moving: bool) -> None:
    """√(gᵀΣg) with g from central differences of F over every primary (the whole Chain, rebuilt for
    each perturbed subject) equals the subject part to 1 %."""
    mv, t, y = _recording(500, noise="white")
    base = np.column_stack([0.05 * np.sin(2 * np.pi * 0.7 * t), 0.02 * np.cos(2 * np.pi * 1.1 * t)])
    k = process(t, y, base=base if moving else None)
    u = uncertainty.estimate(k, subject, model=model, subject_sd=sd)
    spread = uncertainty.subject_part.subject_spread(subject, sd)
    names = spread.names
    assert names, "some parameter has a spread"

    def F(s: Subject) -> np.ndarray:
        d = Chain(s).inverse_dynamics(k.theta, k.theta_dot, k.theta_ddot, base_acceleration=k.base_ddot,
                                      model=model, mass_matrix=False)
        return np.concatenate([d.F, d.joint_moments], axis=1)

    grads = []
    for name in names:
        h = 1e-5 * max(1.0, abs(_primary_value(subject, name)))
        grads.append((F(_perturbed(subject, name, h)) - F(_perturbed(subject, name, -h))) / (2 * h))
    g = np.stack(grads, axis=-1)  # (n, 6, P)
    cov = spread.factor @ spread.factor.T
    var = np.einsum("npa,ab,npb->np", g, cov, g)
    expected = np.sqrt(var)
    got = np.concatenate([u.parts["subject"]["F"], u.parts["subject"]["joint_moments"]], axis=1)
    big = expected > 1e-3 * expected.max(axis=0)
    assert np.all(np.abs(got[big] - expected[big]) <= 0.01 * expected[big])


def _primary_value(subject: Subject, name: str) -> float:
    if name in ("height", "mass", "gravity"):
        return getattr(subject, name)
    if name.startswith("stiffness"):
        return subject.stiffness[int(name[-2])]
    seg, what = name.split(".")
    if what.endswith(("fraction", "factor")):
        return 0.1
    return getattr(getattr(subject, seg), what)


@pytest.mark.parametrize("by", ["mass", "mass_height"])
@pytest.mark.parametrize("subject_kw", [
    {},
    {"height": 1.74, "mass": 71.0, "sd": {"height": 0.02, "mass": 2.5}},
    {"height": 1.62, "mass": 58.0, "trunk": {"mass": 30.0}, "sd": {"mass": 3.0, "gravity": 0.01}},
], ids=["defaulted", "given-with-sd", "segment-mass-given"])
def test_normalised_subject_part_is_central_differences(by: str, subject_kw: dict) -> None:
    """The subject part of a normalised series F/D (D the body mass, or m·g·h and m·g) is √(g′ᵀΣg′) with g′ the
    gradient of F/D, D's own dependence on the primaries included: central differences of F/D and τ/D over every
    primary with a spread (D recomputed from each perturbed subject) equal the answer's normalised subject part to
    1 %, and the normalised total is the root-sum-square of the normalised parts. (The subject part was the
    un-normalised one divided by D: F/M with the segments' masses fractions of M hardly moves with M, yet it carried
    all of M's share.)"""
    from hns_core.analysis import AnalysisOptions, analyse
    from hns_core.normalisation import normalisation
    from hns_core.results import present_columns

    _, t, y = _recording(400, noise="white")
    options = AnalysisOptions.create(subject=subject_kw, angle_unit="rad", normalise=by)
    a = analyse(t, y, options)
    subject, k = options.subject, a.kinematics
    spread = uncertainty.subject_part.subject_spread(subject, subject.sd)
    assert {"mass"} <= set(spread.names)

    def FD(s: Subject) -> np.ndarray:
        d = Chain(s).inverse_dynamics(k.theta, k.theta_dot, k.theta_ddot, mass_matrix=False)
        return np.concatenate([d.F, d.joint_moments], axis=1) / normalisation(by, s).moment_divisor

    grads = []
    for name in spread.names:
        h = 1e-5 * max(1.0, abs(_primary_value(subject, name)))
        grads.append((FD(_perturbed(subject, name, h)) - FD(_perturbed(subject, name, -h))) / (2 * h))
    g = np.stack(grads, axis=-1)
    expected = np.sqrt(np.einsum("npa,ab,npb->np", g, spread.factor @ spread.factor.T, g))
    cols = {c.key: v for c, v in present_columns(a)}
    joints = ("lumbosacral", "cervicothoracic", "craniocervical")

    def six(prefix: tuple[str, ...]) -> np.ndarray:
        return np.column_stack([cols[(*prefix, f"F{j}")] for j in (1, 2, 3)]
                               + [cols[(*prefix, "joint_moments", joint)] for joint in joints])

    got = six(("uncertainty", "subject"))
    big = expected > 1e-3 * expected.max(axis=0)
    worst = float(np.max(np.abs(got[big] - expected[big]) / expected[big]))
    assert worst <= 0.01, f"worst relative error {worst:.3g}"
    total = np.column_stack([cols[(f"F{j}_sd",)] for j in (1, 2, 3)]
                            + [cols[("joint_moments_sd", joint)] for joint in joints])
    rss = np.sqrt(sum(six(("uncertainty", p)) ** 2 for p in uncertainty.PARTS))
    np.testing.assert_allclose(total, rss, rtol=1e-12)


def test_subject_spread_follows_the_sources() -> None:
    """Defaults carry the population's sd (height, mass, each ratio, with ANSUR II's correlations);
    a given value is measured (sd 0) unless subject.sd gives one."""
    sp = uncertainty.subject_part
    d = sp.subject_spread(Subject.default())
    de = sp.subject_echo(Subject.default())
    e = de["parameters"]
    assert e["height"]["sd"] == pop.HEIGHT_SD_M and e["mass"]["sd"] == pop.MASS_SD_KG
    assert e["trunk.length_fraction"]["sd"] == pop.LENGTH_FRACTION_SD["trunk"]
    assert math.isclose(e["trunk.mass_fraction"]["sd"], 0.497 * 4.56 / 43.46)
    assert de["correlated"] == sorted(pop.CORRELATED)
    g_subject = Subject.create(height=1.8, mass=80.0, trunk={"mass": 40.0})
    g = sp.subject_spread(g_subject)
    assert "height" not in g.names and "mass" not in g.names and "trunk.mass" not in g.names
    assert "trunk.mass_fraction" not in g.names
    assert sp.subject_echo(g_subject)["parameters"]["height"] == {"sd": 0.0, "source": "given: taken as measured (m)"}
    s_subject, s_sd = Subject.create(height=1.8), {"height": 0.01, "trunk": {"mass": 2.0}}
    s = sp.subject_spread(s_subject, s_sd)
    assert sp.subject_echo(s_subject, s_sd)["parameters"]["height"] == {"sd": 0.01, "source": "subject.sd.height given"}
    assert "trunk.mass" in s.names and "trunk.mass_fraction" not in s.names
    # the spread's primaries are exactly the echo's with an sd, in its order
    for subject, sd, spread in ((Subject.default(), None, d), (g_subject, None, g), (s_subject, s_sd, s)):
        echoed = sp.subject_echo(subject, sd)["parameters"]
        assert spread.names == tuple(n for n, v in echoed.items() if v["sd"] > 0)
        assert [v["sd"] for v in echoed.values() if v["sd"] > 0] == pytest.approx(
            np.sqrt(np.diag(spread.factor @ spread.factor.T)), rel=1e-12)
    w = np.linalg.eigvalsh(pop.CORRELATION)
    assert w.min() > 0


def test_subject_echo_is_made_for_each_answer() -> None:
    """The subject part's echo is made from the request each time, never read from the spread kept per subject:
    an answer's echo written to by its receiver leaves the next answer's as it should be."""
    mv, t, y = _recording(200, noise="white")
    k = process(t, y)
    subject = Subject.default()
    first = uncertainty.estimate(k, subject)
    first.applied["subject"]["parameters"]["height"]["sd"] = -1.0
    first.applied["subject"]["correlated"].clear()
    second = uncertainty.estimate(k, subject)
    assert second.applied["subject"] == uncertainty.subject_part.subject_echo(subject)
    assert second.applied["subject"]["parameters"]["height"]["sd"] == pop.HEIGHT_SD_M
    assert second.applied["subject"]["correlated"] == sorted(pop.CORRELATED)


@pytest.mark.parametrize("sd, path", [
    ({"height": -0.1}, ("subject", "sd", "height")),
    ({"mass": float("nan")}, ("subject", "sd", "mass")),
    ({"trunk": {"length": float("inf")}}, ("subject", "sd", "trunk", "length")),
    ({"weight": 1.0}, ("subject", "sd", "weight")),
    ({"neck": {"colour": 1.0}}, ("subject", "sd", "neck", "colour")),
    ({"stiffness": [1.0, -2.0, 0.0]}, ("subject", "sd", "stiffness", 1)),
    ({"stiffness": [1.0]}, ("subject", "sd", "stiffness")),
    ({"head": 0.2}, ("subject", "sd", "head")),
    ({"height": True}, ("subject", "sd", "height")),
])
def test_bad_subject_sd_is_refused_naming_the_field(sd, path) -> None:
    with pytest.raises(SubjectError) as e:
        check_sd(sd)
    assert path in [f.path for f in e.value.faults]


# --- given derivatives, stated noise, short recordings ----------------------------------------

def test_given_derivatives_have_no_noise_part_unless_their_sd_is_given() -> None:
    mv, t, _ = _recording(400, noise="white")
    th, thd, thdd = mv(t)
    k = process(t, th, theta_dot=thd, theta_ddot=thdd)
    u = uncertainty.estimate(k, Subject.default())
    assert np.all(u.parts["noise"]["F"] == 0)
    assert any("no noise part" in n for n in u.notes)
    u2 = uncertainty.estimate(k, Subject.default(), theta_ddot_sd=np.array([0.1, 0.2, 0.3]))
    M0 = Chain(Subject.default()).M0
    # θ̈'s white error passes through M(θ): Var F_i = Σ_j M_ij² sd_j²
    from hns_core import equations as eq
    M = eq.mass_matrix(Subject.default(), k.theta)
    expected = np.sqrt(np.einsum("nij,j->ni", M ** 2, np.array([0.1, 0.2, 0.3]) ** 2))
    assert np.allclose(u2.parts["noise"]["F"], expected, rtol=1e-10)
    assert M0.shape == (3, 3)


def test_stated_theta_sd_sets_the_level() -> None:
    _, t, y = _recording(800, noise="white")
    k = process(t, y)
    a = uncertainty.estimate(k, Subject.default())
    b = uncertainty.estimate(k, Subject.default(), theta_sd=np.full(3, 0.6 * DEG))
    est = np.array([x["sd_rad"] for x in b.applied["noise"]["angles"]])
    assert np.allclose(est, 0.6 * DEG)
    ratio = np.median(b.parts["noise"]["F"] / a.parts["noise"]["F"], axis=0)
    assert np.all((ratio > 1.7) & (ratio < 2.3))  # the estimate is about 0.3°


def test_a_stated_theta_sd_of_zero_is_the_limit_of_small_ones() -> None:
    """theta_sd 0 for an angle (or one whose square underflows: 5e-324, 1e-170) says that angle has no
    noise: the noise part is that of the other angles alone, continuous with a tiny positive sd (it
    raised ZeroDivisionError, undoing the stated level to find the estimate's). The noise part scales
    with the one sd left, and is zero with all three 0."""
    _, t, y = _recording(800, noise="white")
    k = process(t, y)

    def noise(sd):
        return uncertainty.estimate(k, Subject.default(), theta_sd=np.asarray(sd, dtype=float)).parts["noise"]["F"]

    s = 0.6 * DEG
    alone = noise([0.0, s, 0.0])
    assert np.all(np.isfinite(alone)) and np.all(alone > 0)
    np.testing.assert_allclose(noise([1e-9 * s, s, 1e-9 * s]), alone, rtol=1e-6)
    for tiny in (5e-324, 1e-170):
        np.testing.assert_array_equal(noise([tiny, s, 0.0]), alone)
    np.testing.assert_allclose(noise([0.0, 2 * s, 0.0]), 2 * alone, rtol=1e-9)
    assert np.all(noise([0.0, 0.0, 0.0]) == 0.0)


@pytest.mark.parametrize("m", [3, 4])
def test_a_given_lambda_is_refused_where_float64_cannot_hold_the_smoothers_system(m) -> None:
    """A given λ up to 1e16 / 4^m (GIVEN_CONDITION_MAX) gets a band with its noise part, estimated above zero
    on noisy angles; beyond it a ProcessingError at whittaker_lambda. At λ = 1e15 (allowed by the option's
    range) the end rows' Cholesky factor was not positive definite: the rows were NaN, the noise estimate
    "zero: the residual is zero" on 0.3° of noise, and on 10 frames a LinAlgError."""
    from hns_core.errors import ProcessingError
    from hns_core.kinematics.auto import GIVEN_CONDITION_MAX

    most = GIVEN_CONDITION_MAX / 4.0 ** m
    for n in (12, 300, 3000):
        t = np.arange(n) / 100.0
        y = np.column_stack([np.sin(t), 0.5 * np.sin(2 * t), 0.3 * np.cos(t)])
        y = y + np.random.default_rng(n).normal(0, 0.3 * DEG, y.shape)
        k = process(t, y, ProcessingSpec(whittaker_order=m, whittaker_lambda=most))
        u = uncertainty.estimate(k, Subject.default())
        assert all(a["sd_rad"] > 0.1 * DEG for a in u.applied["noise"]["angles"])
        assert np.all(np.isfinite(u.F)) and np.all(u.parts["noise"]["F"] > 0)
        for lam in (most * 1.01, 1e15):
            with pytest.raises(ProcessingError) as err:
                process(t, y, ProcessingSpec(whittaker_order=m, whittaker_lambda=lam))
            assert err.value.fault.path == ("processing", "whittaker_lambda")


@pytest.mark.parametrize("spec", [ProcessingSpec(filter="none"), ProcessingSpec(whittaker_lambda=1e-10)],
                         ids=["no filter", "tiny lambda"])
def test_noise_the_smoothing_leaves_no_residual_of_is_said_to_be_unestimated(spec) -> None:
    """With no smoothing below the Nyquist frequency the residual holds nothing of the noise: the estimate is
    "none", the band has no noise part, and a note says so for every such angle (the answer said nothing,
    with 0.3° of noise on the angles). A stated theta_sd gives the band its noise part, without the note."""
    _, t, y = _recording(300, noise="white")
    k = process(t, y, spec)
    u = uncertainty.estimate(k, Subject.default())
    assert all(a["estimate"].startswith("none") for a in u.applied["noise"]["angles"])
    assert np.all(u.parts["noise"]["F"] == 0)
    note = [n for n in u.notes if "cannot be estimated from the data" in n]
    assert len(note) == 1 and all(name in note[0] for name in ("θ1 (trunk)", "θ2 (neck)", "θ3 (head)"))
    stated = uncertainty.estimate(k, Subject.default(), theta_sd=np.full(3, 0.3 * DEG))
    assert np.all(stated.parts["noise"]["F"] > 0)
    assert not any("cannot be estimated from the data" in n for n in stated.notes)


def test_base_noise_the_smoothing_leaves_no_residual_of_is_said_to_be_unestimated() -> None:
    """The base's measured positions likewise: unsmoothed, their noise is "none" and a note says so; smoothed
    (the default), it is estimated above zero and no such note is made."""
    _, t, y = _recording(300, noise="white")
    base = np.column_stack([0.5 * t, 0.02 * np.sin(t)]) + np.random.default_rng(2).normal(0, 0.002, (t.size, 2))
    for spec, seen in ((ProcessingSpec(filter="none"), False), (ProcessingSpec(), True)):
        u = uncertainty.estimate(process(t, y, spec, base=base), Subject.default())
        sds = [b["sd_m"] for b in u.applied["noise"]["base"]]
        notes = [n for n in u.notes if n.startswith("the noise in the base x and base y cannot be estimated")]
        assert (all(sd > 0.001 for sd in sds) and not notes) if seen else (sds == [0.0, 0.0] and len(notes) == 1)


def test_short_recording_gets_white_noise_with_a_note() -> None:
    mv = ms.motion("brisk", 0)
    t = np.arange(60) / 30.0
    y = mv(t)[0] + ms.noise("marker", t, 1)
    k = process(t, y)
    u = uncertainty.estimate(k, Subject.default())
    assert all(a["model"] == "white" for a in u.applied["noise"]["angles"])
    assert any("too short to estimate the correlation" in n for n in u.notes)
    assert np.all(u.parts["noise"]["F"] > 0)


def test_smoothing_part_is_the_alternative_smoothings_difference() -> None:
    """Where the doubled block wants more smoothing, the part is |F(λ′) − F(λ)|/√3 to first order
    (checked against the whole processing at λ′ given); where it agrees, zero."""
    mv, t, y = ms.recording("brisk", "AR(1) 0.4° 100 ms", 200.0, 1)
    k = process(t, y)
    u = uncertainty.estimate(k, Subject.default())
    rows = u.applied["smoothing"]["range"]
    alt = [r["alternative"] for r in rows]
    assert any(alt)
    fs = k.sample_rate_hz
    from hns_core.kinematics.whittaker import lambda_for
    lam = list(k.applied["filter"]["lambda"])
    for j, r in enumerate(rows):
        if r["alternative"]:
            lam[j] = float(lambda_for(r["doubled_block_cutoff_hz"], fs, k.applied["filter"]["order"][j]))
    chain = Chain(Subject.default())
    F0 = chain.inverse_dynamics(k.theta, k.theta_dot, k.theta_ddot, mass_matrix=False).F
    # the alternative as the processing would do it, each angle at its own order and λ
    alt_theta = np.empty_like(k.theta)
    alt_d1 = np.empty_like(k.theta)
    alt_d2 = np.empty_like(k.theta)
    from hns_core.kinematics.derivatives import central
    from hns_core.kinematics.whittaker import Whittaker
    for j in range(3):
        z = Whittaker(k.theta_raw[:, j:j + 1], k.applied["filter"]["order"][j]).smooth(lam[j])
        d1, d2 = central(z, 1 / fs, 4)
        alt_theta[:, j], alt_d1[:, j], alt_d2[:, j] = z[:, 0], d1[:, 0], d2[:, 0]
    F1 = chain.inverse_dynamics(alt_theta, alt_d1, alt_d2, mass_matrix=False).F
    exact = np.abs(F1 - F0) / math.sqrt(3)
    got = u.parts["smoothing"]["F"]
    big = exact > 0.05 * exact.max()
    assert np.median(np.abs(got[big] / exact[big] - 1)) < 0.02
    w = process(*ms.recording("fast", "white", 100.0, 0)[1:])
    uw = uncertainty.estimate(w, Subject.default())
    assert not any(r["alternative"] for r in uw.applied["smoothing"]["range"])
    assert np.all(uw.parts["smoothing"]["F"] == 0)


@pytest.mark.parametrize("accuracy", [2, 4])
@pytest.mark.parametrize("n", [4, 5, 6, 37, 520])
def test_the_rows_stencils_are_the_derivatives_own_numbers(n: int, accuracy: int) -> None:
    """central_rows (written into its outputs, no temporaries) gives hns_core.kinematics.derivatives.central's
    numbers bit for bit: its compiled pass and its numpy code (the written expressions, with their temporaries)
    on real blocks, its numpy code on complex ones, at the rates the benchmark uses."""
    from hns_core.kinematics import derivatives

    rng = np.random.default_rng(n)
    x = rng.normal(size=(n, 9)) * 1e3
    z = x + 1j * rng.normal(size=x.shape)
    for dt in (0.01, 1 / 30, 0.002):
        got = central_rows(x, dt, accuracy)
        numpy_code = [d[:, :, 0] for d in derivatives.central(x[:, :, None], dt, accuracy)]  # (3-D: not compiled)
        for want in (derivatives.central(x, dt, accuracy), numpy_code):
            for g, w in zip(got, want):
                np.testing.assert_array_equal(g, w)
        for g, w in zip(central_rows(z, dt, accuracy), derivatives.central(z, dt, accuracy)):  # complex: numpy code
            np.testing.assert_array_equal(g, w)


@pytest.mark.parametrize("noise", ["white", "wobble", "marker", "slow"])
def test_levels_in_one_batch_are_each_noises_own(monkeypatch, noise) -> None:
    """_levels makes every noise's kernel convolution (and the kernels' autocorrelations) in one FFT, and its
    test in one compiled pass; each level and its test's numbers are those local_level computes alone in
    numpy (oaconvolve, correlate, _smooth_profile), to rounding. "slow": slow sinusoids with 0.2° of white
    noise, whose heavy smoothing of θ1 has end blocks spanning the recording, so that the expected profiles'
    deviations are convolved in the batch's FFT too (for every angle, and directly for none)."""
    from hns_core.uncertainty import noise as nz

    if noise == "slow":
        t = np.arange(1000) / 100.0
        A, w = np.array([8.0, 25.0, 35.0]), 2 * np.pi * np.array([0.4, 0.9, 1.3])
        y = np.radians(A * np.sin(w * t[:, None]) + np.random.default_rng(1).normal(0, 0.2, (1000, 3)))
        monkeypatch.setattr(nz, "PROFILE_FFT_WORK", 0)
    else:
        _, t, y = ms.recording("fast", noise, 100.0, 0)
    k = process(t, y)
    n = t.size
    ops = [theta_operator(j, "θ", k.applied, 100.0) for j in range(3)]
    est, _, _ = nz._estimate(np.asarray(k.theta_raw), np.asarray(k.theta), ops, 100.0, 20000, ("a", "b", "c"))
    items = [(ops[j], *nz._split(est[j].spectrum), est[j].residual) for j in range(3)]
    batch = nz._levels(items, n)
    alone = []
    real = nz.local_level
    with monkeypatch.context() as mp:  # each noise's level with local_level's own convolutions
        mp.setattr(nz, "local_level", lambda *a, power=None, autocorrelation=None, smoothed=None: real(*a))
        for item in items:
            alone.append(nz._levels([item], n)[0])
    assert any(v is not None for v, _ in batch) or noise != "wobble"  # wobble comes and goes: a level
    for (v, info), (v0, info0) in zip(batch, alone):
        assert (v is None) == (v0 is None)
        if v is not None:
            np.testing.assert_allclose(v, v0, rtol=1e-12, atol=1e-13)  # a modulation of mean 1
        for key in ("local_power_variance", "expected_if_stationary", "dispersion", "level_weight"):
            if key in info0:
                assert info[key] == pytest.approx(info0[key], rel=1e-11, abs=1e-14)


def _ar_autocov(S: NoiseSpectrum, n: int) -> np.ndarray:
    """The exact autocovariance of S's autoregressive part (unit variance times its level), lags 0..n−1, by
    the Yule–Walker recursion: ρ(1) = a1/(1 − a2), ρ(k) = a1 ρ(k−1) + a2 ρ(k−2)."""
    a1, a2, _ = S.ar_coefficients()
    rho = np.empty(n)
    rho[0] = 1.0
    rho[1] = a1 / (1.0 - a2)
    for k in range(2, n):
        rho[k] = a1 * rho[k - 1] + a2 * rho[k - 2]
    return S.level * rho


@pytest.mark.parametrize("spec", [ProcessingSpec(), ProcessingSpec(filter="butterworth")],
                         ids=["default", "butterworth"])
@pytest.mark.parametrize("S", [NoiseSpectrum(100.0, 0.0, "ar1", 4e-5, 6.4), NoiseSpectrum(100.0, 0.0, "ar1", 1e-5, 1.2),
                               NoiseSpectrum(100.0, 3e-6, "ar2", 4e-5, 15.0, 0.2),
                               NoiseSpectrum(100.0, 0.0, "ar2", 2e-5, 4.0, 0.6)],
                         ids=["ar1", "ar1-slow", "ar2", "ar2-slow"])
def test_autoregressive_end_forms_are_the_dense_quadratic_forms(spec, S) -> None:
    """The end rows' covariances and residual variances under an autoregressive noise (the rows filtered back
    by its recursion, compiled; with the kernels off the FFT of the rows) are the quadratic forms of the rows
    with the noise's exact Toeplitz covariance (Yule–Walker), and those of the residual's rows e_t − x_t."""
    _, t, y = _recording()
    n = t.size
    k = process(t, y, spec)
    op = theta_operator(1, "θ2", k.applied, k.sample_rate_hz)
    W, K = end_rows(op, n)
    N = W.shape[2]
    R = toeplitz(_ar_autocov(S, N)) + S.white * np.eye(N)
    C = end_covariance(op, n, S)
    dense = np.einsum("akn,nm,bkm->kab", W, R, W)
    d = np.sqrt(np.einsum("kaa->ka", dense))
    # with the kernels off the FFT of the rows is exact for the autocovariance aliased over 16 decay lengths
    tol = 1e-9 if kernels.ENABLED else 1e-6
    assert (np.abs(C - dense) / (d[:, :, None] * d[:, None, :])).max() <= tol
    r = -W[0]
    r[np.arange(K), np.arange(K)] += 1.0
    dense_res = np.einsum("kn,nm,km->k", r, R, r)
    np.testing.assert_allclose(end_residual_variance(op, n, S), dense_res, rtol=tol, atol=tol * dense_res.max())


@pytest.mark.skipif(not kernels.ENABLED, reason="HNS_NUMBA=0: the compiled kernels are switched off")
@pytest.mark.parametrize("a1, a2", [(0.3, 0.0), (0.927, 0.0), (0.995, 0.0), (-0.6, 0.0),
                                    (1.045, -0.404), (1.7, -0.81), (0.2, -0.9)])
def test_autoregressive_start_in_closed_form_is_the_long_continuation(a1, a2) -> None:
    """The AR forms' terms before the first frame, a quadratic form of the recursion's state (z_0, z_1) by the
    2×2 Lyapunov equation, against filtering on through zeros until the poles have decayed to 1e-30 (scipy's
    lfilter on the reversed rows): the rows' forms and the residual rows' to rounding, from one frame to a few
    hundred."""
    from scipy.signal import lfilter

    from hns_core.uncertainty.operators import _ar_forms_kernel

    rng = np.random.default_rng(17)
    radius = math.sqrt(-a2) if a2 else abs(a1)
    pad = int(math.ceil(math.log(1e-30) / math.log(radius))) + 2
    for K, N in ((1, 1), (1, 2), (2, 3), (12, 40), (60, 300)):
        rows = [rng.normal(size=(K, N)) * 10.0 ** rng.integers(-3, 3, (K, 1)) for _ in range(3)]
        cov, res = np.zeros((K, 3, 3)), np.zeros(K)
        _ar_forms_kernel(*rows, np.ones(3, dtype=bool), a1, a2, cov, res)
        residual = -rows[0]
        residual[np.arange(K), np.arange(K)] += 1.0
        Z = [lfilter([1.0], [1.0, -a1, -a2], np.concatenate((r[:, ::-1], np.zeros((K, pad))), axis=1), axis=1)
             for r in (*rows, residual)]
        ref = np.einsum("akn,bkn->kab", np.array(Z[:3]), np.array(Z[:3]))
        d = np.sqrt(np.einsum("kaa->ka", ref))
        assert (np.abs(cov - ref) / (d[:, :, None] * d[:, None, :])).max() <= 1e-13, (K, N)
        np.testing.assert_allclose(res, np.einsum("kn,kn->k", Z[3], Z[3]), rtol=1e-13, atol=0)


def test_coloured_shape_made_once_per_estimate_and_the_same_numbers(monkeypatch) -> None:
    """With marker (coloured) noise each angle's unit shape on the integration grid is made once per estimate:
    the levels and the noise part's blocks share it through the angle's operator, and the spectrum on the grid
    is the one S(ω) computes, byte for byte; a grid that is not a read-only integration grid is not kept."""
    from hns_core.uncertainty import noise, spectra

    fs, n = 100.0, 1000
    t = np.arange(n) / fs
    k = process(t, ms.motion("brisk", 0)(t)[0] + ms.noise("marker", t, 0))
    calls = []
    real = spectra.unit_shape

    def counted(*a):
        if not a[3].flags.writeable:  # the integration grid (the end rows' own grids, numpy code, are fresh)
            calls.append(a[:3])
        return real(*a)

    monkeypatch.setattr(spectra, "unit_shape", counted)
    sources, groups, _, _ = noise.noise_sources(k)
    part = noise.NoisePart(sources, n, groups)
    coloured = [s for s in sources if s.spectrum.shape_key is not None]
    assert len(coloured) == 3  # the recording's marker noise is estimated coloured in every angle
    assert len(calls) == len(set(calls)) == len({s.spectrum.shape_key for s in coloured})
    for s in coloured:
        grid, weights, n_grid = integration_grid([s.op])
        kept = noise._spectrum_on(s.op, s.spectrum, grid)
        assert np.array_equal(kept, s.spectrum(grid)) and kept.tobytes() == s.spectrum(grid).tobytes()
        T = s.op.transfers(grid, n_grid)
        b = next(b for b in part.blocks if b.source is s)
        full = interior_covariance(T, T, s.spectrum(grid), weights)[np.ix_(b.outputs, b.outputs)]
        assert np.array_equal(b.interior, full)
        kept_shapes = dict(s.op.__dict__["_shapes"])
        fresh = grid.copy()  # writeable: computed anew, never kept
        assert np.array_equal(noise._spectrum_on(s.op, s.spectrum, fresh), s.spectrum(fresh))
        assert s.op.__dict__["_shapes"] == kept_shapes


def _periodograms_by_outer_products(r: np.ndarray, windows: list[slice]) -> tuple[np.ndarray, np.ndarray]:
    """The periodograms as spectra.periodograms made them before it kept only the pairs' real parts: each
    window's mean by seg.mean, the (K, k, k) outer product of the transforms, the complex division."""
    from hns_core.uncertainty.spectra import _taper

    L = windows[0].stop - windows[0].start
    taper, s2, _ = _taper(L)
    k = r.shape[1]
    P = np.zeros((L // 2 + 1, k))
    C = np.zeros((L // 2 + 1, k, k), dtype=complex)
    for w in windows:
        seg = r[w] - r[w].mean(axis=0)
        X = np.fft.rfft(seg * taper[:, None], axis=0)
        P += X.real ** 2 + X.imag ** 2
        C += X[:, :, None] * np.conj(X[:, None, :])
    P /= s2 * len(windows)
    C /= s2 * len(windows)
    return P, C


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_periodograms_pairs_are_the_outer_products_real_parts(k) -> None:
    """periodograms returns the real parts of the pairs' cross periodograms (pairs, K), the coherence's only use
    of them: the same numbers as the real parts of the full (K, k, k) outer product it made before, and the same
    periodograms, on residuals of very different sizes, one or several windows, and a constant column."""
    from hns_core.uncertainty.spectra import periodograms

    rng = np.random.default_rng(k)
    for n, L in ((1000, 1000), (999, 999), (4000, 1000), (64, 64), (300, 100)):
        r = rng.normal(0.0, 1.0, (n, k)) * 10.0 ** rng.uniform(-9, 2, k)
        if k > 1:
            r[:, -1] = 0.25  # constant: its transforms are zero after the mean
        windows = [slice(s, s + L) for s in range(0, n - L + 1, max(1, (n - L) // 3 or 1))][:4]
        omega, P, X, dof = periodograms(r, windows)
        P0, C0 = _periodograms_by_outer_products(r, windows)
        np.testing.assert_array_equal(P, P0)
        ia, ib = np.triu_indices(k, 1)
        assert X.shape == (ia.size, L // 2 + 1)
        for pair, (a, b) in enumerate(zip(ia, ib)):
            np.testing.assert_array_equal(X[pair], C0[:, a, b].real)
        assert omega.shape == (L // 2 + 1,) and dof > 0


def test_levels_transforms_over_rows_are_each_rows_own() -> None:
    """_levels makes the kernels', squared residuals' and profiles' transforms in one rfft over the rows (short
    rows zero-padded) and the autocorrelations and convolutions in one irfft: each row's transform is the one a
    call of its own gives, bit for bit (pocketfft transforms the rows of an axis independently), so batching
    moves no number."""
    from scipy import fft

    rng = np.random.default_rng(7)
    for n, short, rows in ((1000, 307, 7), (97, 41, 3), (4000, 1201, 9)):
        nf = fft.next_fast_len(n + short, real=True)
        x = np.zeros((rows, n))
        x[: rows // 2, :short] = rng.random((rows // 2, short))
        x[rows // 2:] = rng.normal(0.0, 1.0, (rows - rows // 2, n)) ** 2
        spec = fft.rfft(x, nf, axis=1)
        for i in range(rows):
            alone = fft.rfft(x[i, :short] if i < rows // 2 else x[i], nf)
            assert np.array_equal(spec[i].view(np.int64), alone.view(np.int64))
        spec[: rows // 2] = spec[: rows // 2].real ** 2 + spec[: rows // 2].imag ** 2
        back = fft.irfft(spec, nf, axis=1)
        for i in range(rows):
            assert np.array_equal(back[i].view(np.int64), fft.irfft(spec[i], nf).view(np.int64))
        power = spec[0].real.copy()
        assert np.array_equal(back[0].view(np.int64), fft.irfft(power, nf).view(np.int64))  # a real spectrum


def test_cutoffs_of_every_column_are_each_columns_own() -> None:
    """noise._cutoffs: the −3 dB frequency of each column's smoothing transfer, as the one-column search gives it:
    a transfer below −3 dB from its first ordinate (0 Hz), one that never falls there (Nyquist), and crossings
    interpolated between ordinates."""
    from hns_core.uncertainty import noise as nz

    omega = np.linspace(0.0, np.pi, 501)
    fs = 100.0
    T0 = np.stack([1.0 / (1.0 + (omega / wc) ** 8) for wc in (0.3, 1.1, 2.9)]
                  + [np.full(501, 0.5), np.full(501, 0.9), -1.0 / (1.0 + (omega / 0.7) ** 4)], axis=1)
    got = nz._cutoffs(T0, omega, fs)
    for j in range(T0.shape[1]):
        g = np.abs(T0[:, j])
        below = np.flatnonzero(g <= 1.0 / math.sqrt(2.0))
        if below.size == 0:
            want = fs / 2.0
        elif below[0] == 0:
            want = 0.0
        else:
            i = int(below[0])
            w = omega[i - 1] + (omega[i] - omega[i - 1]) * (g[i - 1] - 1.0 / math.sqrt(2.0)) / (g[i - 1] - g[i])
            want = float(w * fs / (2.0 * math.pi))
        assert got[j] == want
    assert got[3] == 0.0 and got[4] == fs / 2.0 and 0.0 < got[0] < got[1] < got[2] < fs / 2.0
    assert nz._cutoffs(np.zeros((0, 2)), omega[:0], fs).tolist() == [fs / 2.0, fs / 2.0]


def test_read_only_passes_read_only_arrays_as_they_are() -> None:
    """What the chunk kernel is given of the kinematics: a C-contiguous read-only float64 array itself (the processed
    θ, θ̇, θ̈ are), anything else as a read-only C-contiguous float64 view or copy, never writeable, the values the
    same; without a base, one read-only (0, 2) array."""
    from hns_core.uncertainty import _NO_BASE, _read_only

    _, t, y = _recording(200, noise="white")
    k = process(t, y)
    for x in (k.theta, k.theta_dot, k.theta_ddot):
        assert not x.flags.writeable and _read_only(x) is x
    w = np.arange(12.0).reshape(4, 3)
    for x in (w, w[:, :2], w.astype(np.float32), w.tolist()):
        v = _read_only(x)
        assert v.dtype == np.float64 and v.flags.c_contiguous and not v.flags.writeable
        assert np.array_equal(v, np.asarray(x, dtype=float))
    assert w.flags.writeable  # a view of it is read-only, it is not
    assert _NO_BASE.shape == (0, 2) and not _NO_BASE.flags.writeable and _NO_BASE.dtype == np.float64


def _packed_by_fancy_indexing(part) -> tuple:
    """NoisePart's stationary Σ and packed blocks as they were made before the slices and the layout table:
    each block's entries added through np.ix_-style index arrays, the packed arrays zeroed and filled block by
    block, the mirrored signs and state indices by list comprehension per source."""
    from hns_core.uncertainty.noise import STATE, _state_index

    D = len(STATE)
    S = np.zeros((D, D))
    for b in part.blocks:
        if b.level is None:
            ix = np.array(b.idx)
            S[ix[:, None], ix] += b.interior
    for bj, bk, X in part.cross:
        if bj.level is None and bk.level is None:
            ij, ik = np.array(bj.idx), np.array(bk.idx)
            S[ij[:, None], ik] += X
            S[ik[:, None], ij] += X.T
    nb = len(part.blocks)
    kmax = max((b.ends.shape[0] for b in part.blocks), default=1)
    idx = np.zeros((nb, 3), dtype=np.int64)
    dims = np.zeros(nb, dtype=np.int64)
    interior = np.zeros((nb, 3, 3))
    ends = np.zeros((nb, max(kmax, 1), 3, 3))
    K = np.zeros(nb, dtype=np.int64)
    flip = np.ones((nb, 3))
    for i, b in enumerate(part.blocks):
        outs = [a for a in range(3) if b.source.op.reaches[a] and _state_index(b.source.channel, a) is not None]
        assert b.outputs == outs and b.idx == [_state_index(b.source.channel, a) for a in outs]
        assert b.flip.tolist() == [(1.0, -1.0, 1.0)[a] for a in outs]
        d = len(b.idx)
        dims[i], K[i] = d, b.ends.shape[0]
        idx[i, :d] = b.idx
        interior[i, :d, :d] = b.interior
        ends[i, :K[i], :d, :d] = b.ends
        flip[i, :d] = b.flip
    return S, (idx, dims, interior, ends, K, flip)


@pytest.mark.parametrize("case", ["marker", "wobble", "given-derivatives", "base", "stated-correlated"])
def test_noise_part_packed_blocks_are_the_fancy_indexed_ones(case) -> None:
    """The stationary factor's Σ (blocks added through slices where a block's state indices are evenly spaced)
    and the blocks packed for the chunk kernel (from lists in one array each) are, byte for byte, what adding
    through index arrays and filling zeroed arrays block by block made: for estimated coloured noise (six blocks
    of three), wobble with a coherence (cross blocks, levels), given derivatives with their sds (blocks of two
    and of one), a moving base (the base's blocks: one output, state index 9 or 10), and stated sds with a
    correlation."""
    from hns_core.uncertainty import noise

    fs, n = 100.0, 1000
    t = np.arange(n) / fs
    kw: dict = {}
    if case in ("marker", "wobble", "stated-correlated"):
        k = process(t, ms.motion("brisk", 0)(t)[0] + ms.noise("marker" if case != "wobble" else "wobble", t, 0))
        if case == "stated-correlated":
            kw = {"theta_sd": np.array([0.01, 0.02, 0.015]),
                  "correlation": np.array([[1.0, 0.3, 0.1], [0.3, 1.0, -0.2], [0.1, -0.2, 1.0]])}
    elif case == "given-derivatives":
        th, thd, thdd = ms.motion("brisk", 0)(t)
        k = process(t, th + ms.noise("white", t, 0), theta_dot=thd)
        kw = {"theta_dot_sd": np.array([0.05, 0.1, 0.2])}
    else:
        base = np.column_stack([0.05 * np.sin(2 * np.pi * 0.7 * t), 0.02 * np.cos(2 * np.pi * 1.1 * t)])
        base = base + 1e-4 * np.random.default_rng(3).normal(size=base.shape)
        k = process(t, ms.motion("brisk", 0)(t)[0] + ms.noise("white", t, 0), base=base)
    sources, groups, _, _ = noise.noise_sources(k, **kw)
    part = noise.NoisePart(sources, n, groups)
    dims = {len(b.idx) for b in part.blocks}
    S, packed = _packed_by_fancy_indexing(part)
    w, V = np.linalg.eigh(S)
    keep = w > max(float(w.max()), 0.0) * 1e-13
    assert part.factor.tobytes() == np.ascontiguousarray(V[:, keep] * np.sqrt(w[keep])).tobytes()
    got = part._end_packed()[:6]
    for a, b in zip(got, packed):
        assert a.dtype == b.dtype and a.shape == b.shape and a.flags.c_contiguous and a.tobytes() == b.tobytes()
    if case == "wobble":
        assert part.cross and any(b.level is not None for b in part.blocks)
    if case == "given-derivatives":
        assert dims == {2, 3} or 2 in dims
    if case == "base":
        assert 1 in dims and any(b.idx in ([9], [10]) for b in part.blocks)
    if case == "stated-correlated":
        assert part.cross


def test_whittaker_decay_is_the_slowest_poles_rate_as_numpy_takes_it() -> None:
    """_whittaker_decay's min over the m poles' |Im ω| (Python's min and abs on the m values) is numpy's
    np.min(np.abs(...)) of the same values exactly, over orders 1-6 and λ from 1e-3 to 1e13 (and the extremes),
    and it is the rate at which the smoother's impulse response decays: h(τ) falls by e^(−decay) per frame far out."""
    from hns_core.uncertainty.operators import _unit_roots, _whittaker_decay

    rng = np.random.default_rng(0)
    for m in range(1, 7):
        for lam in [*(10 ** rng.uniform(-3, 13, 300)).tolist(), 1e-300, 1.0, 1e300]:
            w = 2.0 * np.arcsin(lam ** (-1.0 / (2 * m)) * _unit_roots(m) / 2.0)
            got = _whittaker_decay(lam, m)
            assert type(got) is float and got == float(np.min(np.abs(w.imag)))
    m, lam = 4, 1e6
    n = 1 << 14
    om = 2.0 * np.pi * np.arange(n // 2 + 1) / n
    h = np.abs(np.fft.irfft(1.0 / (1.0 + lam * (2.0 * np.sin(om / 2.0)) ** (2 * m)), n))
    # far out, the slowest poles' envelope: the peaks of |h| over windows of 40 frames, their log's slope
    tau = np.arange(100, 420, 40)
    peaks = np.log([h[a:a + 40].max() for a in tau])
    rate = -np.polyfit(tau, peaks, 1)[0]
    assert abs(rate - _whittaker_decay(lam, m)) < 0.05 * _whittaker_decay(lam, m)


# --- the end blocks' budget -------------------------------------------------------------------------

def _slow_sines(n: int, fs: float = 100.0) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(n) / fs
    th = np.radians(np.c_[10 * np.sin(2 * np.pi * 0.5 * t), 20 * np.sin(2 * np.pi * 0.7 * t),
                          30 * np.sin(2 * np.pi * 0.9 * t)] + np.random.default_rng(0).normal(0, 0.3, (n, 3)))
    return t, th


@pytest.mark.parametrize("processing, n, path", [
    ({"derivative": "spline", "spline_lambda": 1e6}, 3000, "apply"),  # was 16 s and 1.5 GB; 12k frames: MemoryError
    ({"filter": "butterworth", "cutoff_hz": 0.05}, 3000, "apply"),  # 10k frames: > 5 GB, then MemoryError
    ({"whittaker_order": 2, "whittaker_lambda": 1e14}, 20000, "rows"),  # 100k frames asked for 37 GB
])
def test_a_band_beyond_the_end_blocks_budget_is_refused_before_the_work_and_said(monkeypatch, processing, n, path):
    """An operator whose end effects reach far has rows of that reach at each end; beyond APPLY_MAX_FRAMES (the
    processing run on unit impulses) or ROWS_MAX_ENTRIES (a Whittaker block's rows) the answer has the forces and
    no band, with a note that says why, and the rows are never made."""
    from hns_core.analysis import AnalysisOptions, analyse
    from hns_core.uncertainty import operators as ops

    made = []
    for name in ("half_line_rows", "_whittaker_band", "_time_derivatives", "spline_rows",
                 "savgol_rows"):  # the rows' work, were it reached
        monkeypatch.setattr(ops, name, lambda *a, _n=name: made.append(_n))
    t, th = _slow_sines(n)
    a = analyse(t, th, AnalysisOptions.create(angle_unit="rad", processing=processing))
    assert a.uncertainty is None and not made
    note = [x for x in a.notes if x.startswith("no uncertainty band")]
    assert len(note) == 1
    assert (f"{ops.APPLY_MAX_FRAMES} frames" if path == "apply" else f"{ops.ROWS_MAX_ENTRIES} values") in note[0]
    assert np.isfinite(a.dynamics.F).all()
    # the same request without the band has the same forces
    b = analyse(t, th, AnalysisOptions.create(angle_unit="rad", processing=processing, omit=["uncertainty"]))
    np.testing.assert_array_equal(a.dynamics.F, b.dynamics.F)


def test_the_budget_leaves_every_benchmark_recording_its_band():
    """The matrix's and the extra noises' recordings (30 to 1000 Hz, the default processing) are far inside the
    end blocks' budget: the band is never lost where the method was calibrated."""
    worst = 0.0
    for fs in (30.0, 500.0, 1000.0):
        for noise in ("white", "marker"):
            _, t, th = ms.recording("brisk", noise, fs, 0)
            k = process(t, th)
            for j in range(3):
                op = theta_operator(j, "x", k.applied, fs, through_derivatives=True)
                K = op.edge_frames()
                N = K + op.kernel_frames()
                if 2 * N >= k.n_frames:
                    N, K = k.n_frames, (k.n_frames + 1) // 2
                worst = max(worst, min(N, K + op.stencil + 1) * N / ROWS_MAX_ENTRIES)
    assert worst < 0.5
