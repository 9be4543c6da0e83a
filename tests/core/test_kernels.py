"""The compiled kernels (numba) against the numpy code they shadow: the same numbers, bit for bit.

Each compiled path is run beside its numpy twin (the module's kernel set to None runs the numpy
code) on the same inputs; every result array must be equal, signed zeros and NaN included: an
answer must not depend on whether numba is installed.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

from hns_core import chain, dynamics, kernels, uncertainty
from hns_core.analysis import AnalysisOptions, analyse
from hns_core.kinematics import ProcessingSpec, bandwidth, derivatives, process, whittaker
from hns_core.subject import Subject
from hns_core.uncertainty import frames, noise, operators, spectra

pytestmark = pytest.mark.skipif(os.environ.get("HNS_NUMBA", "1") == "0",
                                reason="HNS_NUMBA=0: the compiled kernels are switched off")

RNG = np.random.default_rng(20261224)
PARTS = ("F", "joint_moments", "inertial", "coriolis", "gravity", "spring", "base", "cg_force",
         "cg_force_singular", "base_force")


#: Every compiled kernel, by the module attribute its numpy twin checks.
KERNELS = [(dynamics, "_frames_kernel"), (whittaker, "_residual_kernel"), (bandwidth, "_cosine_rows"),
           (chain, "_rows_kernel"), (derivatives, "_central_kernel"), (spectra, "_irls_kernel"),
           (operators, "_central_rows_kernel"), (frames, "chunk_kernel"),
           (noise, "_norms_kernel"), (spectra, "_fit_kernel"),
           (operators, "_ar_forms_kernel"), (operators, "_selected_kernel"), (noise, "_level_test_kernel"),
           (operators, "_half_line_kernel"), (operators, "_interior_kernel"), (spectra, "_pairwise"),
           (spectra, "_bin_kernel"), (spectra, "_bins_kernel"), (spectra, "_coherence_kernel"),
           (spectra, "_taper_kernel"), (spectra, "_pairwise_run")]


def test_no_kernel_calls_a_compiled_function_of_another_module() -> None:
    """numba's disk cache keys a kernel by its own source file's content only: a kernel calling a compiled
    function of another module keeps the callee's old machine code after that module changes and its own does
    not (a stale cache: wrong numbers or a crash after an update, until the cache is cleared). So a kernel's
    compiled callees live in its own module; this holds every kernel to that."""
    if not kernels.ENABLED:
        pytest.skip("numba switched off (HNS_NUMBA=0): no kernels")
    assert len(kernels._KERNELS) >= len(KERNELS)
    crossing = []
    for k in kernels._KERNELS:
        f = k.py_func
        for name in f.__code__.co_names:
            callee = getattr(f.__globals__.get(name), "py_func", None)
            if callee is not None and callee.__module__ != f.__module__:
                crossing.append(f"{f.__module__}.{f.__name__} -> {callee.__module__}.{callee.__name__}")
    assert not crossing, crossing


def test_numba_is_installed_and_used() -> None:
    """numba is a dependency (pyproject): the kernels are on unless switched off."""
    assert kernels.ENABLED
    for module, name in KERNELS:
        assert getattr(module, name) is not None, name


def _numpy_only(monkeypatch: pytest.MonkeyPatch, run, *args, **kwargs):
    """run(*args, **kwargs) with every kernel, then with the numpy code only."""
    compiled = run(*args, **kwargs)
    with monkeypatch.context() as m:
        for module, name in KERNELS:
            m.setattr(module, name, None)
        reference = run(*args, **kwargs)
    return compiled, reference


def _both(monkeypatch: pytest.MonkeyPatch, module, name: str, run, *args, **kwargs):
    """run(*args, **kwargs) with the kernel ``module.name``, then with the numpy code."""
    compiled = run(*args, **kwargs)
    with monkeypatch.context() as m:
        m.setattr(module, name, None)
        reference = run(*args, **kwargs)
    return compiled, reference


def _identical(a: np.ndarray, b: np.ndarray) -> None:
    assert a.shape == b.shape and a.dtype == b.dtype
    np.testing.assert_array_equal(a, b)
    if a.dtype.kind == "f":
        np.testing.assert_array_equal(np.signbit(a), np.signbit(b))


@pytest.mark.parametrize("subject", [Subject.default(), Subject.create(stiffness=[1000, 500, 300]),
                                     Subject.create(height=1.6, mass=60, stiffness=[1, 2, 3], neck={"com": 0.01})])
@pytest.mark.parametrize("n", [1, 7, 1000, 45_001])
def test_inverse_dynamics_compiled_is_the_numpy_code_bit_for_bit(monkeypatch, subject, n) -> None:
    chain = dynamics.Chain(subject)
    th = RNG.uniform(-np.pi, np.pi, (n, 3))
    th[::7, 1] = np.pi / 2  # horizontal segments: CG forces null there
    th[::11, 2] = 0.0
    thd, thdd = RNG.normal(0, 3, (n, 3)), RNG.normal(0, 20, (n, 3))
    th[::5], thd[::5], thdd[::5] = 0.0, -0.0, -0.0  # upright at rest: zeros, whose signs must match too
    thdd[1::5] = 0.0
    for base in (None, RNG.normal(0, 3, (n, 2))):
        for mass_matrix, threads in ((True, 1), (False, 2)):
            a, b = _both(monkeypatch, dynamics, "_frames_kernel", chain.inverse_dynamics, th, thd, thdd,
                         base_acceleration=base, mass_matrix=mass_matrix, threads=threads)
            for part in PARTS:
                _identical(getattr(a, part), getattr(b, part))
            assert (a.M is None) == (not mass_matrix)
            if mass_matrix:
                _identical(a.M, b.M)


def test_analysis_compiled_is_the_numpy_code_bit_for_bit(monkeypatch) -> None:
    """A whole default analysis, and one with the base moving and springs: every array equal."""
    t = np.arange(1500) / 100.0
    th = np.array([8.0, 25.0, 35.0]) * np.sin(2 * np.pi * np.array([0.4, 0.9, 1.3]) * t[:, None])
    th += RNG.normal(0, 0.2, th.shape)
    base = np.column_stack([0.3 * t, 0.02 * np.sin(5 * t)])
    for opts, kw in ((AnalysisOptions(), {}),
                     (AnalysisOptions.create(subject={"stiffness": [800, 800, 800]}), {"base": base})):
        a, b = _both(monkeypatch, dynamics, "_frames_kernel", analyse, t, th, opts, **kw)
        for part in PARTS:
            _identical(getattr(a.dynamics, part), getattr(b.dynamics, part))
        _identical(a.dynamics.M, b.dynamics.M)


@pytest.mark.parametrize("fs", [30.0, 100.0, 240.0, 1000.0])
@pytest.mark.parametrize("rule", ["block_cv", "gcv", 3e4])
def test_processing_compiled_is_the_numpy_code_bit_for_bit(monkeypatch, fs, rule) -> None:
    """Smoothing (each order) and the λ searches with the kernels on and off: the same θ, θ̇, θ̈ and
    λ bit for bit. (The searches' λ is so sensitive to rounding that anything less would show.)"""
    n = int(6 * fs)
    t = np.arange(n) / fs
    th = np.radians(np.array([8.0, 25.0, 35.0]) * np.sin(2 * np.pi * np.array([0.4, 0.9, 1.3]) * t[:, None]))
    th += RNG.normal(0, 0.004, th.shape) + 0.004 * np.sin(2 * np.pi * 15 * t[:, None])
    for order in ("auto", 2, 3):
        spec = ProcessingSpec(whittaker_lambda=rule, whittaker_order=order)
        a, b = _numpy_only(monkeypatch, process, t, th, spec)
        for part in ("theta", "theta_dot", "theta_ddot"):
            _identical(getattr(a, part), getattr(b, part))
        assert a.applied == b.applied


def test_whittaker_smooth_and_cosine_table_compiled_bit_for_bit(monkeypatch) -> None:
    for n, m in ((12, 2), (301, 3), (997, 4), (4096, 4)):
        y = np.cumsum(RNG.normal(size=(n, 3)), axis=0)
        y[: n // 4] = -0.0
        w = whittaker.Whittaker(y, m)
        lam = np.array([1e-2, 3e4, 3e4]) if m < 4 else np.array([5.0, 1e9, 2e6])
        a, b = _numpy_only(monkeypatch, w.smooth, lam)
        _identical(a, b)
    omega, _ = bandwidth.difference_spectrum(RNG.normal(size=(500, 3)), 4, [slice(0, 500)])
    tables = bandwidth._frequency_tables.__wrapped__  # not the cache: both paths compute
    a, b = _numpy_only(monkeypatch, tables, omega.tobytes(), 4, 15)
    for x, y in zip(a, b):
        _identical(np.asarray(x), np.asarray(y))


def test_products_by_T_compiled_are_numpys_bit_for_bit(monkeypatch) -> None:
    """φ = Tθ, θ = T⁻¹φ and Q = Tᵀτ row by row: the same numbers as numpy's matrix product, signed zeros too."""
    x = RNG.normal(size=(20_001, 3)) * 10.0 ** RNG.integers(-8, 8, (20_001, 3))
    x[::3] = -0.0
    x[1::3, 1] = x[1::3, 0]  # differences that are exactly zero
    for fn in (chain.relative_from_absolute, chain.absolute_from_relative, dynamics.forces_from_joint_moments):
        a, b = _numpy_only(monkeypatch, fn, x)
        _identical(a, b)
        a, b = _numpy_only(monkeypatch, fn, x[::2])  # a strided view
        _identical(a, b)


@pytest.mark.parametrize("n", [4, 5, 6, 1000])
@pytest.mark.parametrize("accuracy", [2, 4])
def test_central_differences_compiled_bit_for_bit(monkeypatch, n, accuracy) -> None:
    x = np.cumsum(RNG.normal(size=(n, 3)), axis=0)
    x[: n // 3] = -0.0
    for dt in (0.01, 1 / 30, 1 / 240):
        a, b = _numpy_only(monkeypatch, derivatives.central, x, dt, accuracy)
        for u, v in zip(a, b):
            _identical(u, v)


@pytest.mark.parametrize("noise", ["white", "wobble", "marker"])
@pytest.mark.parametrize("fs", [30.0, 100.0, 500.0])
def test_noise_spectrum_fits_compiled_bit_for_bit(monkeypatch, noise, fs) -> None:
    """The Whittle fits' IRLS over every candidate spectrum (hns_core/uncertainty/spectra.py), compiled and
    numpy, on the matrix's recordings: the same parts, means and chosen spectra, and so the same noise part."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
    import mocap_signals as ms

    seen = []
    numpy_irls = spectra._irls

    def recording(*args):
        seen.append(args)
        return numpy_irls(*args)

    _, t, y = ms.recording("brisk", noise, fs, 0)
    k = process(t, y)
    monkeypatch.setattr(spectra, "_fit_kernel", None)  # the IRLS kernel alone (the fused fit: the next test)
    with monkeypatch.context() as m:
        m.setattr(spectra, "_irls_kernel", None)
        m.setattr(spectra, "_irls", recording)
        reference = uncertainty.estimate(k, Subject.default())
    assert seen
    for args in seen:
        for u, v in zip(spectra._irls_kernel(*args, spectra._IRLS), numpy_irls(*args)):
            _identical(u, v)
    compiled = uncertainty.estimate(k, Subject.default())
    assert compiled.applied == reference.applied
    for part in ("noise", "smoothing", "subject"):
        for key in ("F", "joint_moments"):
            _identical(compiled.parts[part][key], reference.parts[part][key])


@pytest.mark.parametrize("noise", ["white", "wobble", "marker"])
@pytest.mark.parametrize("fs", [30.0, 100.0, 500.0])
def test_noise_spectrum_fits_fused_within_rounding(monkeypatch, noise, fs) -> None:
    """The fits from the bins on in one compiled pass (white fit, candidate shapes, IRLS, deviances) against
    numpy's: the same chosen spectra; their parts and deviances equal to rounding (the compiler's exp, cos
    and log, and plain sums, may round last bits otherwise, which the IRLS steps carry: ≤ 1e-9 relative),
    and so the noise part."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
    import mocap_signals as ms

    _, t, y = ms.recording("fast", noise, fs, 0)
    k = process(t, y)
    compiled = uncertainty.estimate(k, Subject.default())
    with monkeypatch.context() as m:
        m.setattr(spectra, "_fit_kernel", None)
        reference = uncertainty.estimate(k, Subject.default())
    for a, b in zip(compiled.applied["noise"]["angles"], reference.applied["noise"]["angles"]):
        assert a.keys() == b.keys()
        for key, v in b.items():
            if isinstance(v, float) or (isinstance(v, list) and all(isinstance(x, float) for x in v)):
                assert a[key] == pytest.approx(v, rel=1e-9, abs=1e-300), key
            else:
                assert a[key] == v, key
    for key in ("F", "joint_moments"):
        np.testing.assert_allclose(compiled.parts["noise"][key], reference.parts["noise"][key], rtol=1e-9)


def _scalar_fit_loops(Pb, Tb, nu, wb, B, w0, w2, dampings, steps, s0, d0, a, b, dev):  # pragma: no cover
    """The fused fit as it was before its candidates ran side by side (one candidate at a time, each through
    spectra._irls_steps, on compact arrays of B bins): the reference for the batched kernel."""
    k = Pb.shape[0]
    Pb, Tb, nu, wb = Pb[:, :B].copy(), Tb[:, :B].copy(), nu[:, :B].copy(), wb[:, :B].copy()
    C1 = w0.shape[1]
    nd = dampings.shape[0]
    tiny = np.finfo(np.float64).tiny
    X1 = np.empty(B)
    mu = np.empty(B)
    c1 = np.empty(B)
    c2 = np.empty(B)
    for i in range(k):
        n0 = 0.0
        d = 0.0
        for j in range(B):
            n0 += nu[i, j] * Pb[i, j] * Tb[i, j]
            d += nu[i, j] * Tb[i, j] * Tb[i, j]
        s = n0 / d
        for _ in range(3):
            n0 = 0.0
            d = 0.0
            for j in range(B):
                m = s * Tb[i, j]
                wt = nu[i, j] / (m * m)
                n0 += wt * Tb[i, j] * Pb[i, j]
                d += wt * Tb[i, j] * Tb[i, j]
            s = n0 / d
        s0[i] = s
        dv = 0.0
        for j in range(B):
            x = Pb[i, j] / (s * Tb[i, j])
            dv += nu[i, j] * (x - np.log(x) - 1.0)
        d0[i] = dv
        for j in range(B):
            c1[j] = np.cos(wb[i, j])
            c2[j] = np.cos(2.0 * wb[i, j])
        for c in range(C1 * (1 + nd)):
            if c < C1:
                phi = np.exp(-w0[i, c])
                for j in range(B):
                    X1[j] = (1.0 - phi * phi) / (1.0 - 2.0 * phi * c1[j] + phi * phi) * Tb[i, j]
            else:
                z = dampings[c // C1 - 1]
                w = w2[i, c % C1]
                r = np.exp(-z * w)
                a1 = 2.0 * r * np.cos(w * np.sqrt(1.0 - z * z))
                a2 = -r * r
                g = (1.0 + a2) * ((1.0 - a2) ** 2 - a1 * a1) / (1.0 - a2)
                for j in range(B):
                    den = 1.0 + a1 * a1 + a2 * a2 - 2.0 * a1 * (1.0 - a2) * c1[j] - 2.0 * a2 * c2[j]
                    X1[j] = g / den * Tb[i, j]
            ai, bi = spectra._irls_steps(Pb[i], Tb[i], nu[i], X1, mu, s, steps, tiny)
            a[i, c] = ai
            b[i, c] = bi
            dv = 0.0
            for j in range(B):
                x = Pb[i, j] / mu[j]
                dv += nu[i, j] * (x - np.log(x) - 1.0)
            dev[i, c] = dv


def _batched_fit_loops(Pb, Tb, nu, wb, B, w0, w2, dampings, steps, s0, d0, a, b, dev):  # pragma: no cover
    """spectra._fit_loops as it was at dd36e58 (the candidates side by side; every step's means stored, then read;
    the refit's choices as branches; every candidate's logarithms taken): the reference for its bit-for-bit
    successor."""
    k = Pb.shape[0]
    C1 = w0.shape[1]
    nd = dampings.shape[0]
    C = C1 * (1 + nd)
    tiny = np.finfo(np.float64).tiny
    X = np.empty((B, C))
    mu = np.empty((B, C))
    c1 = np.empty(B)
    c2 = np.empty(B)
    ai = np.empty(C)
    bi = np.empty(C)
    g00 = np.empty(C)
    g01 = np.empty(C)
    g11 = np.empty(C)
    h0 = np.empty(C)
    h1 = np.empty(C)
    dv = np.empty(C)
    for i in range(k):
        n0 = 0.0
        d = 0.0
        for j in range(B):
            n0 += nu[i, j] * Pb[i, j] * Tb[i, j]
            d += nu[i, j] * Tb[i, j] * Tb[i, j]
        s = n0 / d
        for _ in range(3):
            n0 = 0.0
            d = 0.0
            for j in range(B):
                m = s * Tb[i, j]
                wt = nu[i, j] / (m * m)
                n0 += wt * Tb[i, j] * Pb[i, j]
                d += wt * Tb[i, j] * Tb[i, j]
            s = n0 / d
        s0[i] = s
        dv0 = 0.0
        for j in range(B):
            x = Pb[i, j] / (s * Tb[i, j])
            dv0 += nu[i, j] * (x - np.log(x) - 1.0)
        d0[i] = dv0
        for j in range(B):
            c1[j] = np.cos(wb[i, j])
            c2[j] = np.cos(2.0 * wb[i, j])
        # every candidate's shape times the transfer, X[j, c]
        for c in range(C):
            if c < C1:
                phi = np.exp(-w0[i, c])
                for j in range(B):
                    X[j, c] = (1.0 - phi * phi) / (1.0 - 2.0 * phi * c1[j] + phi * phi) * Tb[i, j]
            else:
                z = dampings[c // C1 - 1]
                w = w2[i, c % C1]
                r = np.exp(-z * w)
                a1 = 2.0 * r * np.cos(w * np.sqrt(1.0 - z * z))
                a2 = -r * r
                g = (1.0 + a2) * ((1.0 - a2) ** 2 - a1 * a1) / (1.0 - a2)
                for j in range(B):
                    den = 1.0 + a1 * a1 + a2 * a2 - 2.0 * a1 * (1.0 - a2) * c1[j] - 2.0 * a2 * c2[j]
                    X[j, c] = g / den * Tb[i, j]
        # the IRLS of every candidate from the white fit (_irls_steps_loops, candidate by candidate)
        for c in range(C):
            ai[c] = s
            bi[c] = 0.0
        for j in range(B):
            t = Tb[i, j]
            for c in range(C):
                mu[j, c] = s * t
        for _ in range(steps):
            for c in range(C):
                g00[c] = 0.0
                g01[c] = 0.0
                g11[c] = 0.0
                h0[c] = 0.0
                h1[c] = 0.0
            for j in range(B):
                t = Tb[i, j]
                p = Pb[i, j]
                n = nu[i, j]
                tt = t * t
                for c in range(C):
                    m = mu[j, c]
                    wt = n / (m * m)
                    x = X[j, c]
                    g00[c] += wt * tt
                    g01[c] += wt * t * x
                    g11[c] += wt * x * x
                    h0[c] += wt * t * p
                    h1[c] += wt * x * p
            for c in range(C):
                det = g00[c] * g11[c] - g01[c] * g01[c]
                if det > 0:
                    aa = (g11[c] * h0[c] - g01[c] * h1[c]) / det
                    bb = (g00[c] * h1[c] - g01[c] * h0[c]) / det
                else:
                    aa = h0[c] / g00[c]
                    bb = 0.0
                if not (bb > 0):
                    aa = h0[c] / g00[c]
                    bb = 0.0
                if aa < 0:
                    aa = 0.0
                    bb = max(h1[c] / max(g11[c], tiny), 0.0)
                ai[c] = aa
                bi[c] = bb
            for j in range(B):
                t = Tb[i, j]
                for c in range(C):
                    mu[j, c] = max(ai[c] * t + bi[c] * X[j, c], tiny)
        for c in range(C):
            dv[c] = 0.0
        for j in range(B):
            p = Pb[i, j]
            n = nu[i, j]
            for c in range(C):
                x = p / mu[j, c]
                dv[c] += n * (x - np.log(x) - 1.0)
        for c in range(C):
            a[i, c] = ai[c]
            b[i, c] = bi[c]
            dev[i, c] = dv[c]


def _matrix_recordings():
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
    import mocap_signals as ms

    for motion in ("brisk", "fast"):
        for kind in ("white", "wobble", "marker"):
            for fs in (30.0, 100.0, 500.0):
                _, t, y = ms.recording(motion, kind, fs, 0)
                yield process(t, y)


def _brisk_1000():
    """The cost section's 1000-frame inputs (bench/bench_uncertainty.py): brisk motion at 100 Hz with white, wobble
    and marker noise."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
    import mocap_signals as ms

    t = np.arange(1000) / 100.0
    for kind in ("white", "wobble", "marker"):
        yield process(t, ms.motion("brisk", 0)(t)[0] + ms.noise(kind, t, 0))


def test_fits_with_the_candidates_side_by_side_are_each_candidates_own_bit_for_bit(monkeypatch) -> None:
    """The fused fit's kernel runs the 80 candidates' IRLS side by side (the innermost loop over them): every
    part, deviance and white fit equal to the candidate-by-candidate kernel's and to the batched kernel's of
    dd36e58 (whose first step's weights, refit choices and logarithms it now makes otherwise), bit for bit, on the
    inputs of the matrix's recordings and of the cost section's 1000-frame ones, and on edge cases: a padded bin
    of ν = 0, arrays wider than the B bins read, a single bin, zero to three IRLS steps, and perturbed
    periodograms whose candidates fail (refitted as white noise alone, or with no white part), some of them
    refitted as white noise alone with means of their own, not the first such candidate's."""
    import numba

    references = (numba.njit(error_model="numpy")(_scalar_fit_loops),
                  numba.njit(error_model="numpy")(_batched_fit_loops))
    seen = []
    fused = spectra._fit_kernel

    def capture(*args):
        seen.append(args)
        return fused(*args)

    monkeypatch.setattr(spectra, "_fit_kernel", capture)
    for k in _matrix_recordings():
        noise.noise_sources(k)
    assert len(seen) == 18
    for k in _brisk_1000():
        noise.noise_sources(k)
    assert len(seen) == 21
    padded = list(seen[0])
    padded[2] = padded[2].copy()
    padded[2][:, -1] = 0.0
    wider = [np.pad(x, ((0, 0), (0, 5)), constant_values=v) for x, v in zip(seen[2][:4], (1.0, 1.0, 0.0, 2.0))]
    rng = np.random.default_rng(5)
    perturbed = []
    for steps in (2, 6):
        for _ in range(5):
            args = list(seen[20])  # marker noise, 1000 frames
            args[0] = args[0] * np.exp(rng.normal(0.0, 1.0, args[0].shape))
            args[8] = steps
            perturbed.append(tuple(args))
    cases = (seen + [tuple(padded), (*wider, *seen[2][4:]), (*seen[19][:4], 1, *seen[19][5:])] + perturbed
             + [(*seen[i][:8], steps, *seen[i][9:]) for i in (1, 18, 20) for steps in (0, 1, 2, 3)])
    own_white_means = no_white_part = refitted = 0
    for args in cases:
        outs = []
        for kernel in (fused, *references):
            k, C = args[11].shape
            out = (np.empty(k), np.empty(k), np.empty((k, C)), np.empty((k, C)), np.empty((k, C)))
            kernel(*args[:9], *out)
            outs.append(out)
        for other in outs[1:]:
            for u, v in zip(outs[0], other):
                _identical(u, v)
        a, b = outs[0][2], outs[0][3]
        for i in range(a.shape[0]):
            refitted += int((b[i] == 0).sum())
            no_white_part += int((a[i] == 0).sum())
            own_white_means += len(set(a[i][b[i] == 0].tolist())) > 1
    assert refitted and no_white_part and own_white_means  # the edge cases are reached


def test_pairwise_sum_is_numpys_bit_for_bit() -> None:
    """spectra._pairwise: numpy's pairwise summation of a run of values, bit for bit, for runs short and long
    (up to 128 values summed directly by spectra._pairwise_run, the halving beyond, several levels deep), at any
    offset, signed zeros included: np.sum is +0 plus it, np.add.reduceat's sum of a segment its first value plus
    the rest's."""
    for n in list(range(0, 140)) + [255, 256, 257, 1000, 4099, 20001]:
        for _ in range(8):
            x = RNG.normal(size=n + 5) * 10.0 ** RNG.integers(-8, 8, n + 5)
            lo = int(RNG.integers(0, 5))
            got = np.float64(0.0 + spectra._pairwise(x, lo, n))  # np.sum starts from +0
            _identical(np.atleast_1d(got), np.atleast_1d(np.sum(x[lo:lo + n])))
            if n:
                seg = np.add.reduceat(x[lo:lo + n], [0])
                _identical(np.atleast_1d(x[lo] + spectra._pairwise(x, lo + 1, n - 1)), seg)
    _identical(np.atleast_1d(np.float64(spectra._pairwise(np.array([-0.0, -0.0]), 0, 2))), np.atleast_1d(-0.0))


def test_periodogram_taper_compiled_bit_for_bit() -> None:
    """spectra._taper_kernel: a window's residual minus its column means, times the taper, as numpy's
    (seg − seg.mean(axis=0)) · taper gives it, bit for bit: two to four columns (numpy then sums each column row
    by row), windows of 1 to 20000 rows cut from a longer array, offsets and magnitudes far apart, a constant
    column and one of signed zeros."""
    for trial in range(400):
        L = int(RNG.integers(1, 20001)) if trial % 4 else int(RNG.integers(1, 40))
        k = int(RNG.integers(2, 5))
        r = RNG.normal(0.0, 1.0, (L + 30, k)) * 10.0 ** RNG.uniform(-12, 4, k) + RNG.uniform(-5.0, 5.0, k)
        if trial % 5 == 0:
            r[:, 0] = 0.3
        if trial % 7 == 0:
            r[:, -1] = -0.0
        lo = int(RNG.integers(0, 30))
        seg = r[lo:lo + L]
        taper = RNG.random(L)
        got = np.empty((L, k))
        spectra._taper_kernel(seg, taper, got)
        _identical(got, (seg - seg.mean(axis=0)) * taper[:, None])


def test_fit_bins_and_coherence_compiled_bit_for_bit(monkeypatch) -> None:
    """The fits' bins (spectra._bins_kernel, every column's in one call) and the coherence's sums
    (spectra._coherence_kernel), compiled and numpy, on the matrix's recordings and on one whose angles share a
    correlated noise (the coherence used, its matrix made positive semi-definite): the same spectra and echo (every
    float's bits), the same coherence."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
    import mocap_signals as ms

    recordings = list(_matrix_recordings())
    t = np.arange(2000) / 100.0
    y = ms.motion("brisk", 1)(t)[0]
    common = RNG.normal(0.0, 0.004, (2000, 1))
    recordings.append(process(t, y + common * np.array([1.0, -0.8, 0.9]) + RNG.normal(0.0, 0.001, (2000, 3))))
    used = 0
    for k in recordings:
        compiled = noise.noise_sources(k)
        with monkeypatch.context() as m:
            m.setattr(spectra, "_bins_kernel", None)
            m.setattr(spectra, "_coherence_kernel", None)
            reference = noise.noise_sources(k)
        assert repr(compiled[2]) == repr(reference[2])  # the echo: spectra, bands, bins, deviances, coherence
        for key in reference[1]:
            _identical(compiled[1][key], reference[1][key])
        for a, b in zip(compiled[0], reference[0]):
            assert repr(a.spectrum) == repr(b.spectrum) and a.spectrum.basis == b.spectrum.basis
        used += sum(v["used"] for v in compiled[2].get("coherence", {}).values())
    assert used >= 2


@pytest.mark.parametrize("n", [4, 5, 6, 97, 600])
@pytest.mark.parametrize("accuracy", [2, 4])
def test_central_rows_compiled_bit_for_bit(monkeypatch, n, accuracy) -> None:
    """The uncertainty's stencils on blocks of rows (time along axis 0): compiled and numpy, signed zeros too;
    wide blocks, a transposed (strided) one, and the complex blocks that keep the numpy code."""
    x = np.cumsum(RNG.normal(size=(n, 240)), axis=0) * 10.0 ** RNG.integers(-6, 6, (1, 240))
    x[: n // 3, :7] = -0.0
    for block in (x, np.asfortranarray(x), x[:, ::3]):
        for dt in (0.01, 1 / 30, 1 / 240):
            a, b = _both(monkeypatch, operators, "_central_rows_kernel", operators.central_rows, block, dt, accuracy)
            for u, v in zip(a, b):
                _identical(u, v)
    z = x[:, :5] + 1j * x[:, 5:10]
    a, b = _both(monkeypatch, operators, "_central_rows_kernel", operators.central_rows, z, 0.01, accuracy)
    for u, v in zip(a, b):
        _identical(u, v)


def _close_to_numpy(a, b) -> None:
    """The compiled chunk pass's estimate a against the numpy chunks' b: the noise and subject parts and the
    totals per value to 1e-13 relative (sums of squares: no cancellation beyond the moments' own), the
    smoothing part |C δ| to 1e-13 of its series' peak (C δ crosses zero: a value near a crossing is a
    difference of terms of the peak's size)."""
    assert a.applied == b.applied
    for part in uncertainty.PARTS:
        for key in ("F", "joint_moments"):
            x, y = a.parts[part][key], b.parts[part][key]
            if part == "smoothing":
                assert np.all(np.abs(x - y) <= 1e-13 * np.abs(y).max(axis=0)), (part, key)
            else:
                np.testing.assert_allclose(x, y, rtol=1e-13, atol=0, err_msg=f"{part} {key}")
    np.testing.assert_allclose(a.F, b.F, rtol=1e-13, atol=0)
    np.testing.assert_allclose(a.joint_moments, b.joint_moments, rtol=1e-13, atol=0)


CHUNK_CASES = ["default", "linear", "no parts", "springs and sd", "springs, gravity sd, linear",
               "moving base, 20k frames", "moving base, linear, springs", "stated sds, correlated"]


@pytest.mark.parametrize("case", CHUNK_CASES)
def test_uncertainty_chunk_pass_compiled_within_rounding(monkeypatch, case) -> None:
    """The estimate's per-frame pass in one compiled kernel (hns_core/uncertainty/frames.py: C(t)'s rows, the
    noise, smoothing and subject parts, the sds and the total) against the numpy chunks it shadows (equations.py's
    functions, the noise part's products and end rows): the nonlinear and the small-angle model, with and without
    a base and springs, the subject part through the lumped parameters alone and with the springs' and gravity's
    columns, stated sds of correlated angles, over several chunks."""
    n = 20_000 if "20k" in case else 1500
    t = np.arange(n) / 100.0
    th = np.radians(np.array([8.0, 25.0, 35.0]) * np.sin(2 * np.pi * np.array([0.4, 0.9, 1.3]) * t[:, None]))
    th += RNG.normal(0, 0.003, th.shape)
    subject = Subject.default()
    kw = {"model": "linear" if "linear" in case else "nonlinear"}
    if case == "no parts":  # every value measured (sd 0 unless stated): no subject part
        subject = Subject.create(height=1.75, mass=70, trunk={"length": 0.5, "mass": 30.0, "com": 0.25, "inertia": 1.0},
                                 neck={"length": 0.1, "mass": 1.0, "com": 0.05, "inertia": 0.01},
                                 head={"length": 0.2, "mass": 4.0, "com": 0.1, "inertia": 0.02})
        kw["subject_sd"] = {}
    elif "springs" in case:
        subject = Subject.create(stiffness=[800, 500, 300])
        kw["subject_sd"] = {"mass": 2.0, "stiffness": [50, 50, 50]}
        if "gravity" in case:
            kw["subject_sd"]["gravity"] = 0.05
    elif "correlated" in case:
        kw["theta_sd"] = np.radians([0.3, 0.2, 0.4])
        kw["correlation"] = np.array([[1.0, 0.6, -0.3], [0.6, 1.0, 0.2], [-0.3, 0.2, 1.0]])
    base = np.column_stack([0.3 * t, 0.02 * np.sin(5 * t)]) if "base" in case else None
    k = process(t, th) if base is None else process(t, th, base=base)
    a, b = _both(monkeypatch, frames, "chunk_kernel", uncertainty.estimate, k, subject, chunk=4096, **kw)
    _close_to_numpy(a, b)
    if case == "no parts":
        assert not a.parts["subject"]["F"].any() and not b.parts["subject"]["F"].any()
    if "correlated" in case:
        sources, rho, _, _ = noise.noise_sources(k, theta_sd=kw["theta_sd"], correlation=kw["correlation"])
        assert noise.NoisePart(sources, n, rho).cross


@pytest.mark.parametrize("case", ["levels and cross blocks", "moving base, springs, gravity sd", "linear, 40 frames"])
def test_uncertainty_chunk_pass_a_frames_values_do_not_depend_on_its_lane(case) -> None:
    """The compiled chunk pass runs blocks of frames.LANES frames in lockstep, each frame's operations in their own
    order: a frame's sds are the same bytes whichever lane and block it falls in. Chunks of 8192, 97 (blocks of 32
    and a short last one), 33 (a block of 1 after a full one), 31 and 5 (fewer frames than lanes) and 1 put every
    frame in other lanes and blocks (and a short block's spare lanes hold the block before's frames); the noise
    part's end rows (the first and last frames) and its levels are in the case of the matrix recording."""
    import sys
    from pathlib import Path

    if case.startswith("levels"):
        sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
        import mocap_signals as ms

        _, t, y = ms.recording("brisk", "wobble", 100.0, 0)
        k, subject, kw = process(t, y), Subject.default(), {}
    else:
        n = 40 if "40" in case else 700
        t = np.arange(n) / 100.0
        th = np.radians(np.array([8.0, 25.0, 35.0]) * np.sin(2 * np.pi * np.array([0.4, 0.9, 1.3]) * t[:, None]))
        th += RNG.normal(0, 0.003, th.shape)
        base = np.column_stack([0.3 * t, 0.02 * np.sin(5 * t)]) if "base" in case else None
        k = process(t, th) if base is None else process(t, th, base=base)
        subject = Subject.create(stiffness=[800, 500, 300]) if "springs" in case else Subject.default()
        kw = {"subject_sd": {"mass": 2.0, "stiffness": [50, 50, 50], "gravity": 0.05}} if "springs" in case else {}
        kw["model"] = "linear" if "linear" in case else "nonlinear"
    ref = uncertainty.estimate(k, subject, chunk=8192, **kw)
    assert frames.LANES < k.n_frames
    for chunk in (97, 33, 31, 5, 1):
        u = uncertainty.estimate(k, subject, chunk=chunk, **kw)
        for part in uncertainty.PARTS:
            for key in ("F", "joint_moments"):
                x, y = u.parts[part][key], ref.parts[part][key]
                assert np.array_equal(x, y) and np.array_equal(np.signbit(x), np.signbit(y)), (chunk, part, key)
        assert np.array_equal(u.F, ref.F) and np.array_equal(u.joint_moments, ref.joint_moments), chunk


@pytest.mark.parametrize("r", [1, 6, 9, 17])
def test_moment_norms_compiled_within_rounding(monkeypatch, r) -> None:
    """The squared norms of F's rows and of the moments' rows (their sums): the compiled loop sums each inner
    product in order where numpy's einsum vectorises, so the two agree to rounding: 1e-15 of the terms
    summed (|z_a|² and |z_b|², whatever the cancellation between them), F's own exactly as sums of squares."""
    Z = RNG.normal(size=(5000, 3, r)) * 10.0 ** RNG.integers(-5, 5, (5000, 1, 1))
    Z[::7, 2] = -Z[::7, 1]  # the neck's and head's rows cancel: τ's variance is zero there
    Z[::11] = 0.0
    a, b = _both(monkeypatch, noise, "_norms_kernel", noise._norms_with_moments, Z)
    scale = b[:, :3].sum(axis=1, keepdims=True) + 1e-300
    assert np.all(np.abs(a - b) <= 1e-15 * 4 * scale)
    assert np.all(a[::11] == 0.0)
    np.testing.assert_allclose(a[:, :3], b[:, :3], rtol=1e-15 * r, atol=0)


@pytest.mark.parametrize("motion, kind, fs", [("brisk", "wobble", 100.0), ("brisk", "marker", 500.0),
                                              ("brisk", "white", 100.0), ("fast", "wobble", 30.0)])
def test_uncertainty_chunk_pass_levels_and_ends_compiled_within_rounding(monkeypatch, motion, kind, fs) -> None:
    """The compiled chunk pass on the matrix's recordings, whose estimated noises have local levels, correlated
    angles (cross blocks) and coloured end rows: the end frames' own covariances (each block's end rows,
    mirrored at the last end, with its level; the cross blocks at the rows' own sds) and the levelled blocks
    the same as numpy's to rounding, in a chunk that holds both ends and in chunks that split them."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
    import mocap_signals as ms

    _, t, y = ms.recording(motion, kind, fs, 0)
    k = process(t, y)
    sources, rho, _, _ = noise.noise_sources(k)
    part = noise.NoisePart(sources, k.n_frames, rho)
    if (motion, kind, fs) == ("brisk", "wobble", 100.0):  # the case that has both
        assert part.cross and any(b.level is not None for b in part.blocks)
    assert 0 < part.reach < k.n_frames // 2
    for chunk in (uncertainty._CHUNK, 97):
        a, b = _both(monkeypatch, frames, "chunk_kernel", uncertainty.estimate, k, Subject.default(), chunk=chunk)
        _close_to_numpy(a, b)
        if kind == "marker":  # a smoothing part (the criteria disagree for one angle here)
            assert a.parts["smoothing"]["F"].any()


@pytest.mark.parametrize("m", [1, 3, 4])
def test_selected_inversion_fixed_loops_are_the_general_loops_bit_for_bit(m) -> None:
    """The selected inversion's fixed-length loops (order 4, the rows whose band lies inside the matrix) against
    its general loops, which every order and both ends run: the factor's band, the recurrence's and the Gram
    matrices the same numbers, signed zeros too, at short and long blocks and λ from 30 to 4·10⁹."""
    kernel = operators._selected_kernel
    for N in (8, 9, 12, 16, 17, 64, 301, 1000):
        for lam in (30.0, 1.9e5, 4.6e6, 4.0e9):
            for fourth in (True, False):
                K = (N + 1) // 2 if N < 100 else N // 5
                args = (operators._whittaker_band(N, m, lam), operators._dtd_band(N, m), lam, K, 0.01, fourth)
                for u, v in zip(kernel(*args, True), kernel(*args, False)):
                    _identical(u, v)


def _ar_forms_one_row_at_a_time(x, d1, d2, reach, a1, a2, cov, res):
    """The autoregressive forms' kernel as it was before its rows went through in lockstep (dd36e58): one row
    at a time, its four recursions side by side and its seven inner products in one read of them. The
    reference of test_ar_forms_rows_in_lockstep_are_each_rows_own_bit_for_bit (compiled there)."""
    K, N = x.shape
    z = np.zeros((N, 4))
    ar1 = a2 == 0.0
    c = a1 * a1 * (1.0 + a2) / (1.0 - a2) + a2 * a2
    g = 1.0 / (1.0 - c)
    p11 = c * g
    p12 = a1 * a2 * g / (1.0 - a2)
    p22 = a2 * a2 * g
    for t in range(K):
        p0 = p1 = p2 = p3 = 0.0
        q0 = q1 = q2 = q3 = 0.0
        for u in range(N - 1, -1, -1):
            v0, v1, v2 = x[t, u], d1[t, u], d2[t, u]
            v3 = (1.0 if u == t else 0.0) - v0
            if ar1:
                z0 = v0 + a1 * p0
                z1 = v1 + a1 * p1
                z2 = v2 + a1 * p2
                z3 = v3 + a1 * p3
            else:
                z0 = v0 + a1 * p0 + a2 * q0
                z1 = v1 + a1 * p1 + a2 * q1
                z2 = v2 + a1 * p2 + a2 * q2
                z3 = v3 + a1 * p3 + a2 * q3
            z[u, 0] = z0
            z[u, 1] = z1
            z[u, 2] = z2
            z[u, 3] = z3
            q0, q1, q2, q3 = p0, p1, p2, p3
            p0, p1, p2, p3 = z0, z1, z2, z3
        s00 = p11 * p0 * p0 + p12 * (p0 * q0 + q0 * p0) + p22 * q0 * q0
        s01 = p11 * p0 * p1 + p12 * (p0 * q1 + q0 * p1) + p22 * q0 * q1
        s02 = p11 * p0 * p2 + p12 * (p0 * q2 + q0 * p2) + p22 * q0 * q2
        s11 = p11 * p1 * p1 + p12 * (p1 * q1 + q1 * p1) + p22 * q1 * q1
        s12 = p11 * p1 * p2 + p12 * (p1 * q2 + q1 * p2) + p22 * q1 * q2
        s22 = p11 * p2 * p2 + p12 * (p2 * q2 + q2 * p2) + p22 * q2 * q2
        s33 = p11 * p3 * p3 + p12 * (p3 * q3 + q3 * p3) + p22 * q3 * q3
        for i in range(N):
            z0, z1, z2, z3 = z[i, 0], z[i, 1], z[i, 2], z[i, 3]
            s00 += z0 * z0
            s01 += z0 * z1
            s02 += z0 * z2
            s11 += z1 * z1
            s12 += z1 * z2
            s22 += z2 * z2
            s33 += z3 * z3
        cov[t, 0, 0] = s00
        cov[t, 0, 1] = cov[t, 1, 0] = s01
        cov[t, 0, 2] = cov[t, 2, 0] = s02
        cov[t, 1, 1] = s11
        cov[t, 1, 2] = cov[t, 2, 1] = s12
        cov[t, 2, 2] = s22
        res[t] = s33
    for a in range(3):
        if not reach[a]:
            for t in range(K):
                for b in range(3):
                    cov[t, a, b] = 0.0
                    cov[t, b, a] = 0.0


@pytest.mark.parametrize("a1, a2", [(0.591, 0.0), (-0.6, 0.0), (0.995, 0.0), (1.045, -0.404), (1.7, -0.81)],
                         ids=["ar1", "ar1-negative", "ar1-slow", "ar2", "ar2-slow"])
def test_ar_forms_rows_in_lockstep_are_each_rows_own_bit_for_bit(a1, a2) -> None:
    """The autoregressive forms' kernel, its rows in blocks of operators.AR_LANES (two at a time), against the same
    recursions and sums one row at a time (the kernel before, kept above): every form and residual form the
    same numbers, signed zeros too, whether a row falls in a full block or the tail (K = 1 .. 3 blocks and a
    part, K > N included), on real end blocks' rows (Whittaker orders 2, 3 and 4, Butterworth) and on random
    rows of mixed magnitudes with zero rows, signed zeros and outputs the error does not reach."""
    import numba

    reference = numba.njit(error_model="numpy")(_ar_forms_one_row_at_a_time)
    kernel = operators._ar_forms_kernel
    L = operators.AR_LANES

    def check(rows, reach):
        K = rows[0].shape[0]
        out = [(np.full((K, 3, 3), 7.0), np.full(K, 7.0)) for _ in range(2)]
        for f, (cov, res) in zip((kernel, reference), out):
            f(*rows, reach, a1, a2, cov, res)
        for u, v in zip(out[0], out[1]):
            _identical(u, v)

    n, fs = 1000, 100.0
    t = np.arange(n) / fs
    th = np.cumsum(RNG.normal(size=(n, 3)), axis=0) * 0.01
    for spec in (ProcessingSpec(whittaker_order=2), ProcessingSpec(whittaker_order=3),
                 ProcessingSpec(whittaker_order=4), ProcessingSpec(filter="butterworth")):
        k = process(t, th, spec)
        for j in range(3):
            blk = operators.end_block(operators.theta_operator(j, "θ", k.applied, fs), n)
            rows = [np.zeros((blk.K, blk.N)) if r is None else r for r in blk.rows]
            reach = np.array([r is not None for r in blk.rows])
            for K in sorted({blk.K, blk.K - 1, L + 1, L, 3}):
                check([np.ascontiguousarray(r[:K]) for r in rows], reach)
    for K, N in ((1, 1), (1, 2), (2, 3), (L - 1, 40), (L, L), (L + 1, 7), (2 * L + 5, 206), (3 * L, 152), (60, 300)):
        rows = [RNG.normal(size=(K, N)) * 10.0 ** RNG.integers(-6, 4, (K, 1)) for _ in range(3)]
        rows[1][K // 2] = 0.0
        rows[2][:, N // 2] = -0.0
        rows[0][K - 1, :] = -0.0
        for reach in (np.ones(3, dtype=bool), np.array([True, False, True])):
            if not reach[1]:
                rows[1] = np.zeros((K, N))
            check(rows, reach)


@pytest.mark.parametrize("spec", [ProcessingSpec(), ProcessingSpec(filter="butterworth"),
                                  ProcessingSpec(derivative="spline")], ids=["whittaker", "butterworth", "spline"])
def test_interior_covariance_compiled_bit_for_bit(monkeypatch, spec) -> None:
    """The interior covariance (1/π)∫ Re(Ta Tb*) S dω on the integration grid: compiled (one pass for an error's
    own three transfers, pair by pair for two errors') and numpy's einsum, the same numbers bit for bit, on the
    transfers of real operators (closed form and impulse responses) under coloured and white spectra."""
    n, fs = 1000, 100.0
    t = np.arange(n) / fs
    k = process(t, np.cumsum(RNG.normal(size=(n, 3)), axis=0) * 0.01, spec)
    ops = [operators.theta_operator(j, "θ", k.applied, fs) for j in range(3)]
    grid, w, n_grid = operators.integration_grid(ops)
    for S in (spectra.NoiseSpectrum(fs, 1e-6, "ar1", 4e-5, 6.4)(grid),
              spectra.NoiseSpectrum(fs, 1e-6, "ar2", 4e-5, 15.0, 0.2)(grid), np.full(grid.size, 2e-6)):
        for Ta, Tb in [(op.transfers(grid, n_grid),) * 2 for op in ops] + [
                (ops[0].transfers(grid, n_grid), ops[2].transfers(grid, n_grid))]:
            a, b = _both(monkeypatch, operators, "_interior_kernel", operators.interior_covariance, Ta, Tb, S, w)
            _identical(a, b)


@pytest.mark.skipif(not kernels.ENABLED, reason="the compiled kernels are switched off (HNS_NUMBA=0)")
def test_the_chunk_kernel_compiles_once_whatever_the_kinematics() -> None:
    """uncertainty._compiled_chunks hands frames.chunk_kernel every argument with one type, read-only kinematics
    included, whether they come processed (read-only), posted with their derivatives (writable) or with a base:
    after frames.warm_up and estimates of all three the kernel holds one signature (each one more is ~15 s of
    compilation at a cold start; three were compiled before read-only views were passed)."""
    frames.warm_up()
    t = np.arange(600) / 100.0
    th = np.radians(np.array([8.0, 25.0, 35.0]) * np.sin(2 * np.pi * np.array([0.4, 0.9, 1.3]) * t[:, None]))
    th += RNG.normal(0, 0.003, th.shape)
    w = 2 * np.pi * np.array([0.4, 0.9, 1.3])
    amp = np.radians([8.0, 25.0, 35.0])
    posted = process(t, th, theta_dot=amp * w * np.cos(w * t[:, None]),
                     theta_ddot=-amp * w ** 2 * np.sin(w * t[:, None]))
    based = process(t, th, base=np.column_stack([0.3 * t, 0.02 * np.sin(5 * t)]))
    for k in (process(t, th), posted, based):
        uncertainty.estimate(k, Subject.default())
    assert len(frames.chunk_kernel.signatures) == 1, frames.chunk_kernel.signatures
