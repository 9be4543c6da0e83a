"""The uncertainty's per-frame pass in one compiled kernel (numba): the twin of ``estimate``'s numpy chunks.

:func:`hns_core.uncertainty.estimate` hands :data:`chunk_kernel`, chunk by chunk, θ, θ̇, θ̈ (and the base's
acceleration), and the kernel does per frame what ``uncertainty._numpy_chunks`` does with arrays of the whole
chunk:

1. sin θ and cos θ (libm's, which numpy's float64 ufuncs are here: the same values);
2. C(t), F's three rows over the state of :data:`~hns_core.uncertainty.noise.STATE`: ∂F/∂θ, ∂F/∂θ̇, M(θ)
   and ∂F/∂a, the formulas of :func:`hns_core.equations.linearisation_from`,
   :func:`~hns_core.equations.mass_matrix_from` and :func:`~hns_core.equations.spring_jacobian_from` (the
   small-angle model: ``uncertainty._coefficients``' constant rows), each entry in their order of operations;
3. the noise part's variances of F and of the joint moments (τ = T⁻ᵀF: their rows are sums of F's): the
   level-free blocks through the stationary factor f, |C f|² (``NoisePart.variances_with_moments`` and
   ``noise._norms_with_moments``), the blocks and cross blocks with a level at their interior covariance
   times it (``NoisePart._level_terms``), and within reach of an end the end rows' own covariance
   (``NoisePart._end_terms``: per block z Σ(t) z − z Σ₀ z, mirrored with θ̇'s sign at the last end; per pair
   of correlated blocks the interior correlation at the rows' own sds); then max(·, 0);
4. the smoothing part |C δ| times the uniform factor (``uncertainty._with_moments``);
5. the subject part |Y LJG + R G|²: Y the regressor of :func:`~hns_core.equations.regressor_from` /
   :func:`~hns_core.equations.linear_regressor_from`, R the springs' and gravity's columns of
   ``subject_part.resolved_gradients`` (:func:`~hns_core.equations.spring_parameter_derivatives_from`), only
   when a spread reaches them;
6. the parts' sds and their root-sum-square sqrt((noise² + smoothing²) + subject²), an absent part neither
   written nor added.

Nothing of size (m, 3, 11) or (3m, r) is made: the frames go through in blocks of :data:`LANES`, in lockstep,
their rows in one small work array with the lane (the frame) innermost, so that the compiler's loop vectoriser
runs each step for several frames at once (8 with AVX-512, 4 with AVX2; numba's SLP vectoriser is off). Every
frame's operations are the ones it had alone, in the same order (no fast-math: nothing is reassociated or
fused), so a frame's values do not depend on its block; sin and cos stay libm's, one frame at a time, and so do
the reads of the end rows' covariances (each frame's at its own distance to the end), whose forms then run in
lockstep too. The kernel is one flat function (a call per frame to a compiled helper taking arrays cost more
than the arithmetic). Products and sums run in plain loops where numpy used BLAS or einsum, so the sds agree
with the numpy code (what runs with ``HNS_NUMBA=0``) to rounding: ≤ 1e-13 relative (tests/core/test_kernels.py),
the smoothing part's to 1e-13 of its peak where C δ crosses zero. When equations.py's formulas change, this
kernel must follow.
"""

from __future__ import annotations

import numpy as np

from .. import kernels

__all__ = ["chunk_kernel", "warm_up"]


#: Frames per block of the per-frame pass, processed in lockstep: the block's work arrays hold the lane (frame)
#: innermost, so that the compiler's loop vectoriser takes the loops over lanes.
LANES = 32
# the rows of the work array (rows of 11 values per lane): C's rows 0-5; θ, θ̇, θ̈, the base's acceleration; sin θ,
# cos θ; cos(θi − θj), sin(θi − θj) of the pairs (0, 1), (0, 2), (1, 2); δ; the sums of squares and products (6), the
# products' three; the variances (6) and three scratch values; the levelled terms (6); the regressor's three rows
# (column 9: the resolved columns' product)
_C, _IN, _TRIG, _PAIR, _DELTA, _SUMS, _VAR, _LT, _Y = 0, 6, 7, 8, 9, 10, 11, 12, 13


def _chunk_loops(th, thd, thdd, acc, has_base, linear, M0, gamma, g, Kc, ell, k, A, springs,
                 fval, fidx, fdim, levelled, idx, dims, interior, lev, levels, pairs, X, cross_lev, ends, K, flip,
                 reach, start, n,
                 delta, smoothing, uniform, LJG, subject, resolved, G, springs_g, gravity_g,
                 o_noise, o_smooth, o_subj, total):  # pragma: no cover - compiled by numba
    """Frames start .. start + m of ``estimate`` (see the module's docstring), in blocks of :data:`LANES` frames
    in lockstep. Arguments: θ, θ̇, θ̈ (m, 3) and the base's acceleration (m, 2) (or (0, 2)); the model's
    constants (M0, γ, g, K_g + K_s for the small-angle model, L = Jx(0), k, A = Lᵀ diag(k) L, whether there are
    springs); the noise part's (:meth:`~hns_core.uncertainty.noise.NoisePart.kernel_arrays`, the blocks' levels
    (nb, m) of :meth:`~hns_core.uncertainty.noise.NoisePart.chunk_levels`); δ (m, 11) and the uniform factor; the
    subject part's LJG (9, P), G (16, P) and which resolved columns move; the outputs (m, 6) each."""
    m = th.shape[0]
    D = 11 if has_base else 9  # the state's columns of C (the base's two only with a base)
    r = fdim.shape[0]
    P = LJG.shape[1]
    nb = idx.shape[0]
    # the lanes per block: a count known at run time only (numba runs no SLP vectoriser, and a loop of a constant
    # count is unrolled before the loop vectoriser sees it)
    B = min(LANES, max(m, 1))
    # the block's work arrays in one, LANES wide whatever B (see _C .. _Y): rows at constant distances from one base,
    # so that the vectoriser needs no run-time overlap checks between them (separate arrays needed too many)
    wk = np.zeros((_Y + 3, 11, LANES))
    lvb = np.ones((max(nb, 1), LANES))  # the blocks' levels
    R = np.zeros((3, 16, LANES))  # the resolved springs' and gravity's columns
    # the end rows' terms by lane: Σ(t) − Σ₀, Σ(t)'s sds over Σ₀'s, whether the block's end rows reach the frame
    S = np.zeros((max(nb, 1), 3, 3, LANES))
    rr = np.ones((max(nb, 1), 3, LANES))
    act = np.zeros((max(nb, 1), LANES))
    mu01, mu02, mu12 = M0[0, 1], M0[0, 2], M0[1, 2]
    M00, M11, M22 = M0[0, 0], M0[1, 1], M0[2, 2]
    g0, g1, g2 = gamma[0], gamma[1], gamma[2]
    for i0 in range(0, m, B):
        L = min(B, m - i0)
        # ---- the block's inputs by lane (a short last block's spare lanes keep the block before's frames: computed,
        # never written)
        for ln in range(L):
            i = i0 + ln
            for p in range(3):
                wk[_IN, p, ln] = th[i, p]
                wk[_IN, 3 + p, ln] = thd[i, p]
                wk[_IN, 6 + p, ln] = thdd[i, p]
            if has_base:
                wk[_IN, 9, ln] = acc[i, 0]
                wk[_IN, 10, ln] = acc[i, 1]
            for b in range(nb):
                lvb[b, ln] = levels[b, i]
            if smoothing:
                for a in range(D):
                    wk[_DELTA, a, ln] = delta[i, a]
        # ---- C(t)'s rows (equations.linearisation_from, mass_matrix_from, spring_jacobian_from)
        if linear:  # the small-angle forms of sin θ and cos θ (subject_part.resolved_gradients'): θ and 1
            for p in range(3):
                for ln in range(B):
                    wk[_TRIG, p, ln] = wk[_IN, p, ln]
                    wk[_TRIG, 3 + p, ln] = 1.0
        else:  # libm's sin and cos, as numpy's (the same values: tests/core/test_kernels.py)
            for p in range(3):
                for ln in range(L):
                    wk[_TRIG, p, ln] = np.sin(wk[_IN, p, ln])
                    wk[_TRIG, 3 + p, ln] = np.cos(wk[_IN, p, ln])
        if linear:  # C = [K_g + K_s (− γ a_y on the diagonal), 0, M0, γ, −γ θ]
            for p in range(3):
                for j in range(3):
                    for ln in range(B):
                        wk[p, j, ln] = Kc[p, j]
                        wk[p, 3 + j, ln] = 0.0
                        wk[p, 6 + j, ln] = M0[p, j]
                if has_base:
                    for ln in range(B):
                        wk[p, p, ln] -= gamma[p] * wk[_IN, 10, ln]
                        wk[p, 9, ln] = gamma[p]
                        wk[p, 10, ln] = -gamma[p] * wk[_IN, p, ln]
        else:
            for ln in range(B):
                s0, s1, s2 = wk[_TRIG, 0, ln], wk[_TRIG, 1, ln], wk[_TRIG, 2, ln]
                c0, c1, c2 = wk[_TRIG, 3, ln], wk[_TRIG, 4, ln], wk[_TRIG, 5, ln]
                # the pairs (0, 1), (0, 2), (1, 2): cos(θi − θj), sin(θi − θj) (equations._pair_trig)
                cd01, cd02, cd12 = c0 * c1 + s0 * s1, c0 * c2 + s0 * s2, c1 * c2 + s1 * s2
                sd01, sd02, sd12 = s0 * c1 - c0 * s1, s0 * c2 - c0 * s2, s1 * c2 - c1 * s2
                wk[_PAIR, 0, ln], wk[_PAIR, 1, ln], wk[_PAIR, 2, ln] = cd01, cd02, cd12
                wk[_PAIR, 3, ln], wk[_PAIR, 4, ln], wk[_PAIR, 5, ln] = sd01, sd02, sd12
            for ln in range(B):
                s0, s1, s2 = wk[_TRIG, 0, ln], wk[_TRIG, 1, ln], wk[_TRIG, 2, ln]
                c0, c1, c2 = wk[_TRIG, 3, ln], wk[_TRIG, 4, ln], wk[_TRIG, 5, ln]
                w0, w1, w2 = wk[_IN, 3, ln], wk[_IN, 4, ln], wk[_IN, 5, ln]
                a0, a1, a2 = wk[_IN, 6, ln], wk[_IN, 7, ln], wk[_IN, 8, ln]
                cd01, cd02, cd12 = wk[_PAIR, 0, ln], wk[_PAIR, 1, ln], wk[_PAIR, 2, ln]
                sd01, sd02, sd12 = wk[_PAIR, 3, ln], wk[_PAIR, 4, ln], wk[_PAIR, 5, ln]
                # ∂F/∂θ: P_ij = μ (cos Δ θ̇_j² − sin Δ θ̈_j), P_ji = μ (cos Δ θ̇_i² + sin Δ θ̈_i), added pair by pair
                P01 = mu01 * (cd01 * (w1 * w1) - sd01 * a1)
                P10 = mu01 * (cd01 * (w0 * w0) + sd01 * a0)
                P02 = mu02 * (cd02 * (w2 * w2) - sd02 * a2)
                P20 = mu02 * (cd02 * (w0 * w0) + sd02 * a0)
                P12 = mu12 * (cd12 * (w2 * w2) - sd12 * a2)
                P21 = mu12 * (cd12 * (w1 * w1) + sd12 * a1)
                d00 = (0.0 + P01) + P02
                d11 = (0.0 + P10) + P12
                d22 = (0.0 + P20) + P21
                if has_base:
                    ax, ay = wk[_IN, 9, ln], wk[_IN, 10, ln]
                    d00 -= g0 * ((g + ay) * c0 + ax * s0)
                    d11 -= g1 * ((g + ay) * c1 + ax * s1)
                    d22 -= g2 * ((g + ay) * c2 + ax * s2)
                    wk[0, 9, ln], wk[0, 10, ln] = g0 * c0, -g0 * s0  # ∂F/∂a = (γ c, −γ s)
                    wk[1, 9, ln], wk[1, 10, ln] = g1 * c1, -g1 * s1
                    wk[2, 9, ln], wk[2, 10, ln] = g2 * c2, -g2 * s2
                else:
                    d00 -= (g * g0) * c0
                    d11 -= (g * g1) * c1
                    d22 -= (g * g2) * c2
                wk[0, 0, ln], wk[0, 1, ln], wk[0, 2, ln] = d00, 0.0 - P01, 0.0 - P02
                wk[1, 0, ln], wk[1, 1, ln], wk[1, 2, ln] = 0.0 - P10, d11, 0.0 - P12
                wk[2, 0, ln], wk[2, 1, ln], wk[2, 2, ln] = 0.0 - P20, 0.0 - P21, d22
                # ∂F/∂θ̇: 2 μ sin Δ θ̇_j in F_i, −2 μ sin Δ θ̇_i in F_j
                wk[0, 3, ln], wk[0, 4, ln], wk[0, 5, ln] = 0.0, ((2.0 * mu01) * sd01) * w1, ((2.0 * mu02) * sd02) * w2
                wk[1, 3, ln], wk[1, 4, ln], wk[1, 5, ln] = ((-2.0 * mu01) * sd01) * w0, 0.0, ((2.0 * mu12) * sd12) * w2
                wk[2, 3, ln], wk[2, 4, ln], wk[2, 5, ln] = ((-2.0 * mu02) * sd02) * w0, ((-2.0 * mu12) * sd12) * w1, 0.0
                # M(θ): M0 on the diagonal, M0_ij cos(θi − θj) off it
                m01, m02, m12 = mu01 * cd01, mu02 * cd02, mu12 * cd12
                wk[0, 6, ln], wk[0, 7, ln], wk[0, 8, ln] = M00, m01, m02
                wk[1, 6, ln], wk[1, 7, ln], wk[1, 8, ln] = m01, M11, m12
                wk[2, 6, ln], wk[2, 7, ln], wk[2, 8, ln] = m02, m12, M22
            if springs:  # + ∂S/∂θ = 2 diag(c) A diag(c) − 2 diag(s q), q = Lᵀ diag(k) x, x = L s
                for p in range(3):
                    for ln in range(B):
                        s0, s1, s2 = wk[_TRIG, 0, ln], wk[_TRIG, 1, ln], wk[_TRIG, 2, ln]
                        q_p = 0.0
                        for kk in range(3):
                            x_k = (ell[kk, 0] * s0 + ell[kk, 1] * s1) + ell[kk, 2] * s2
                            q_p += (k[kk] * x_k) * ell[kk, p]
                        wk[_VAR, 7, ln] = q_p
                    for j in range(3):
                        for ln in range(B):
                            v = ((2.0 * wk[_TRIG, 3 + p, ln]) * A[p, j]) * wk[_TRIG, 3 + j, ln]
                            if j == p:
                                v -= (2.0 * wk[_TRIG, p, ln]) * wk[_VAR, 7, ln]
                            wk[p, j, ln] += v
        # ---- the noise part: the level-free blocks through the stationary factor, |C f|² (noise._norms_loops)
        for e in range(6):
            for ln in range(B):
                wk[_SUMS, e, ln] = 0.0
        for q in range(r):
            for ln in range(B):
                wk[_SUMS, 6, ln] = 0.0
                wk[_SUMS, 7, ln] = 0.0
                wk[_SUMS, 8, ln] = 0.0
            for j in range(fdim[q]):  # the column's nonzero entries, in order (a zero adds nothing)
                a = fidx[q, j]
                fa = fval[q, j]
                for ln in range(B):
                    wk[_SUMS, 6, ln] += wk[0, a, ln] * fa
                    wk[_SUMS, 7, ln] += wk[1, a, ln] * fa
                    wk[_SUMS, 8, ln] += wk[2, a, ln] * fa
            for ln in range(B):
                z0, z1, z2 = wk[_SUMS, 6, ln], wk[_SUMS, 7, ln], wk[_SUMS, 8, ln]
                wk[_SUMS, 0, ln] += z0 * z0
                wk[_SUMS, 1, ln] += z1 * z1
                wk[_SUMS, 2, ln] += z2 * z2
                wk[_SUMS, 3, ln] += z0 * z1
                wk[_SUMS, 4, ln] += z0 * z2
                wk[_SUMS, 5, ln] += z1 * z2
        for ln in range(B):  # F's three, then the moments' (e01, e02, e12 the cross sums)
            v0, v1, v2 = wk[_SUMS, 0, ln], wk[_SUMS, 1, ln], wk[_SUMS, 2, ln]
            wk[_VAR, 0, ln], wk[_VAR, 1, ln], wk[_VAR, 2, ln], wk[_VAR, 5, ln] = v0, v1, v2, v2
            wk[_VAR, 4, ln] = v1 + v2 + 2.0 * wk[_SUMS, 5, ln]
            wk[_VAR, 3, ln] = wk[_VAR, 4, ln] + v0 + 2.0 * (wk[_SUMS, 3, ln] + wk[_SUMS, 4, ln])
        near = False  # any of the block's frames within reach of an end
        for ln in range(L):
            frame = start + i0 + ln
            if min(frame, n - 1 - frame) < reach:
                near = True
        if levelled or near:  # the moments' rows: F1 + F2 + F3, F2 + F3, F3 (noise.with_moment_rows)
            for a in range(D):
                for ln in range(B):
                    wk[5, a, ln] = wk[2, a, ln]
                    wk[4, a, ln] = wk[1, a, ln] + wk[2, a, ln]
                    wk[3, a, ln] = wk[0, a, ln] + wk[4, a, ln]
        if levelled:  # the blocks and cross blocks with a level, at their interior covariance, times it
            for p in range(6):
                for ln in range(B):
                    wk[_LT, p, ln] = 0.0
            for b in range(nb):
                if not lev[b]:
                    continue
                d = dims[b]
                for p in range(6):
                    for ln in range(B):
                        wk[_VAR, 7, ln] = 0.0
                    for cc in range(d):
                        for ln in range(B):
                            wk[_VAR, 6, ln] = 0.0
                        for a in range(d):
                            ra, ic = idx[b, a], interior[b, a, cc]
                            for ln in range(B):
                                wk[_VAR, 6, ln] += wk[p, ra, ln] * ic
                        rc = idx[b, cc]
                        for ln in range(B):
                            wk[_VAR, 7, ln] += wk[_VAR, 6, ln] * wk[p, rc, ln]
                    for ln in range(B):
                        wk[_LT, p, ln] += wk[_VAR, 7, ln] * lvb[b, ln]
            for e in range(pairs.shape[0]):
                if not cross_lev[e]:
                    continue
                bj, bk = pairs[e, 0], pairs[e, 1]
                for ln in range(B):
                    wk[_VAR, 8, ln] = np.sqrt(lvb[bj, ln] * lvb[bk, ln])
                for p in range(6):
                    for ln in range(B):
                        wk[_VAR, 7, ln] = 0.0
                    for a in range(dims[bj]):
                        for ln in range(B):
                            wk[_VAR, 6, ln] = 0.0
                        for cc in range(dims[bk]):
                            x, rc = X[e, a, cc], idx[bk, cc]
                            for ln in range(B):
                                wk[_VAR, 6, ln] += x * wk[p, rc, ln]
                        ra = idx[bj, a]
                        for ln in range(B):
                            wk[_VAR, 7, ln] += wk[p, ra, ln] * wk[_VAR, 6, ln]
                    for ln in range(B):
                        wk[_LT, p, ln] += 2.0 * (wk[_VAR, 7, ln] * wk[_VAR, 8, ln])
            for p in range(6):
                for ln in range(B):
                    wk[_VAR, p, ln] += wk[_LT, p, ln]
        if near:  # the end rows' own covariance (NoisePart._end_terms); a block past its end rows adds nothing
            for ln in range(B):  # each lane's rows at its own distance to the end (scattered reads: lane by lane)
                frame = start + i0 + ln
                ti = min(frame, n - 1 - frame)
                on = ln < L and ti < reach  # a spare lane never
                wk[_LT, 9, ln] = 1.0 if on else 0.0
                at_end = (n - 1 - frame) < frame
                for b in range(nb):
                    d = dims[b]
                    if not on or ti >= K[b]:
                        act[b, ln] = 0.0
                        for a in range(d):
                            rr[b, a, ln] = 1.0
                            for cc in range(d):
                                S[b, a, cc, ln] = 0.0
                        continue
                    act[b, ln] = 1.0
                    for a in range(d):  # S = Σ(t) − Σ₀ (z Σ(t) z − z Σ₀ z as one form), rr Σ(t)'s sds over Σ₀'s
                        for cc in range(d):
                            v = ends[b, ti, a, cc]
                            if at_end:
                                v = v * (flip[b, a] * flip[b, cc])
                            if cc == a:
                                rr[b, a, ln] = np.sqrt(max(v, 0.0)) / np.sqrt(max(interior[b, a, a], 1e-300))
                            S[b, a, cc, ln] = v - interior[b, a, cc]
            for p in range(6):  # the forms in lockstep, each term added only where its block's end rows reach
                for ln in range(B):
                    wk[_LT, 6, ln] = 0.0
                for b in range(nb):
                    d = dims[b]
                    for ln in range(B):
                        wk[_LT, 7, ln] = 0.0
                    for a in range(d):
                        for ln in range(B):
                            wk[_LT, 8, ln] = 0.0
                        for cc in range(d):
                            rc = idx[b, cc]
                            for ln in range(B):
                                wk[_LT, 8, ln] += S[b, a, cc, ln] * wk[p, rc, ln]
                        ra = idx[b, a]
                        for ln in range(B):
                            wk[_LT, 7, ln] += wk[p, ra, ln] * wk[_LT, 8, ln]
                    for ln in range(B):
                        if act[b, ln] != 0.0:
                            wk[_LT, 6, ln] += wk[_LT, 7, ln] * lvb[b, ln]
                for e in range(pairs.shape[0]):
                    bj, bk = pairs[e, 0], pairs[e, 1]
                    for ln in range(B):
                        wk[_LT, 7, ln] = 0.0
                    for a in range(dims[bj]):
                        for ln in range(B):
                            wk[_LT, 8, ln] = 0.0
                        for cc in range(dims[bk]):
                            x, rc = X[e, a, cc], idx[bk, cc]
                            for ln in range(B):
                                wk[_LT, 8, ln] += x * (rr[bj, a, ln] * rr[bk, cc, ln] - 1.0) * wk[p, rc, ln]
                        ra = idx[bj, a]
                        for ln in range(B):
                            wk[_LT, 7, ln] += wk[p, ra, ln] * wk[_LT, 8, ln]
                    for ln in range(B):  # both at their interior sds: r r − 1 = 0, not added
                        if act[bj, ln] != 0.0 or act[bk, ln] != 0.0:
                            wk[_LT, 6, ln] += 2.0 * wk[_LT, 7, ln] * np.sqrt(lvb[bj, ln] * lvb[bk, ln])
                for ln in range(B):
                    if wk[_LT, 9, ln] != 0.0:
                        wk[_VAR, p, ln] += wk[_LT, 6, ln]
        for p in range(6):
            for ln in range(L):
                o_noise[i0 + ln, p] = max(wk[_VAR, p, ln], 0.0)  # a variance until the last pass
        # ---- the smoothing part: |C δ| times the uniform factor
        if smoothing:
            for ln in range(B):
                wk[_SUMS, 6, ln] = 0.0
                wk[_SUMS, 7, ln] = 0.0
                wk[_SUMS, 8, ln] = 0.0
            for a in range(D):
                for ln in range(B):
                    wk[_SUMS, 6, ln] += wk[0, a, ln] * wk[_DELTA, a, ln]
                    wk[_SUMS, 7, ln] += wk[1, a, ln] * wk[_DELTA, a, ln]
                    wk[_SUMS, 8, ln] += wk[2, a, ln] * wk[_DELTA, a, ln]
            for ln in range(L):
                x0, x1, x2 = wk[_SUMS, 6, ln], wk[_SUMS, 7, ln], wk[_SUMS, 8, ln]
                x4 = x1 + x2
                i = i0 + ln
                o_smooth[i, 0] = np.abs(x0) * uniform
                o_smooth[i, 1] = np.abs(x1) * uniform
                o_smooth[i, 2] = np.abs(x2) * uniform
                o_smooth[i, 3] = np.abs(x0 + x4) * uniform
                o_smooth[i, 4] = np.abs(x4) * uniform
                o_smooth[i, 5] = np.abs(x2) * uniform
        # ---- the subject part: |Y LJG (+ R G)|² (equations.regressor_from / linear_regressor_from)
        if subject:
            for ln in range(B):
                wk[_Y, 0, ln], wk[_Y + 1, 1, ln], wk[_Y + 2, 2, ln] = wk[_IN, 6, ln], wk[_IN, 7, ln], wk[_IN, 8, ln]
            if linear:
                for ln in range(B):
                    wk[_Y, 3, ln], wk[_Y + 1, 3, ln] = wk[_IN, 7, ln], wk[_IN, 6, ln]
                    wk[_Y, 4, ln], wk[_Y + 2, 4, ln] = wk[_IN, 8, ln], wk[_IN, 6, ln]
                    wk[_Y + 1, 5, ln], wk[_Y + 2, 5, ln] = wk[_IN, 8, ln], wk[_IN, 7, ln]
                for p in range(3):
                    for ln in range(B):
                        if has_base:
                            wk[_Y + p, 6 + p, ln] = wk[_IN, 9, ln] - (g + wk[_IN, 10, ln]) * wk[_IN, p, ln]
                        else:
                            wk[_Y + p, 6 + p, ln] = -g * wk[_IN, p, ln]
            else:
                for ln in range(B):
                    w0, w1, w2 = wk[_IN, 3, ln], wk[_IN, 4, ln], wk[_IN, 5, ln]
                    a0, a1, a2 = wk[_IN, 6, ln], wk[_IN, 7, ln], wk[_IN, 8, ln]
                    cd01, cd02, cd12 = wk[_PAIR, 0, ln], wk[_PAIR, 1, ln], wk[_PAIR, 2, ln]
                    sd01, sd02, sd12 = wk[_PAIR, 3, ln], wk[_PAIR, 4, ln], wk[_PAIR, 5, ln]
                    q0_, q1_, q2_ = w0 * w0, w1 * w1, w2 * w2
                    wk[_Y, 3, ln], wk[_Y + 1, 3, ln] = cd01 * a1 + sd01 * q1_, cd01 * a0 - sd01 * q0_
                    wk[_Y, 4, ln], wk[_Y + 2, 4, ln] = cd02 * a2 + sd02 * q2_, cd02 * a0 - sd02 * q0_
                    wk[_Y + 1, 5, ln], wk[_Y + 2, 5, ln] = cd12 * a2 + sd12 * q2_, cd12 * a1 - sd12 * q1_
                for p in range(3):
                    for ln in range(B):
                        if has_base:
                            ax, ay = wk[_IN, 9, ln], wk[_IN, 10, ln]
                            wk[_Y + p, 6 + p, ln] = ax * wk[_TRIG, 3 + p, ln] - (g + ay) * wk[_TRIG, p, ln]
                        else:
                            wk[_Y + p, 6 + p, ln] = -g * wk[_TRIG, p, ln]
            if resolved:  # subject_part.resolved_gradients' springs and gravity columns (θ, 1 for s, c if linear)
                for p in range(3):
                    for q in range(16):
                        for ln in range(B):
                            R[p, q, ln] = 0.0
                if springs_g:  # equations.spring_parameter_derivatives_from
                    for kk in range(3):
                        for ln in range(B):
                            s0, s1, s2 = wk[_TRIG, 0, ln], wk[_TRIG, 1, ln], wk[_TRIG, 2, ln]
                            xk = (ell[kk, 0] * s0 + ell[kk, 1] * s1) + ell[kk, 2] * s2
                            for p in range(3):
                                R[p, 12 + kk, ln] = ((2.0 * wk[_TRIG, 3 + p, ln]) * ell[kk, p]) * xk
                    for kk, ll, col in ((0, 0, 6), (1, 0, 0), (2, 0, 0), (1, 1, 7), (2, 1, 1), (2, 2, 8)):
                        for ln in range(B):
                            sl = wk[_TRIG, ll, ln]
                            s0, s1, s2 = wk[_TRIG, 0, ln], wk[_TRIG, 1, ln], wk[_TRIG, 2, ln]
                            xk = (ell[kk, 0] * s0 + ell[kk, 1] * s1) + ell[kk, 2] * s2
                            for p in range(3):
                                term = ((2.0 * k[kk]) * ell[kk, p]) * sl
                                if p == ll:
                                    term += (2.0 * k[kk]) * xk
                                R[p, col, ln] += wk[_TRIG, 3 + p, ln] * term
                if gravity_g:
                    for p in range(3):
                        for ln in range(B):
                            R[p, 15, ln] = -gamma[p] * wk[_TRIG, p, ln]
            for e in range(6):
                for ln in range(B):
                    wk[_SUMS, e, ln] = 0.0
            for q in range(P):  # Y's nonzero columns: row 0: 0, 3, 4, 6; row 1: 1, 3, 5, 7; row 2: 2, 4, 5, 8
                j0, j1, j2, j3, j4 = LJG[0, q], LJG[1, q], LJG[2, q], LJG[3, q], LJG[4, q]
                j5, j6, j7, j8 = LJG[5, q], LJG[6, q], LJG[7, q], LJG[8, q]
                if resolved:
                    for ln in range(B):
                        y0 = y1 = y2 = 0.0
                        for a in range(16):
                            y0 += R[0, a, ln] * G[a, q]
                            y1 += R[1, a, ln] * G[a, q]
                            y2 += R[2, a, ln] * G[a, q]
                        wk[_Y, 9, ln], wk[_Y + 1, 9, ln], wk[_Y + 2, 9, ln] = y0, y1, y2
                for ln in range(B):
                    y0, y1, y2 = _Y, _Y + 1, _Y + 2
                    z0 = ((wk[y0, 0, ln] * j0 + wk[y0, 3, ln] * j3) + wk[y0, 4, ln] * j4) + wk[y0, 6, ln] * j6
                    z1 = ((wk[y1, 1, ln] * j1 + wk[y1, 3, ln] * j3) + wk[y1, 5, ln] * j5) + wk[y1, 7, ln] * j7
                    z2 = ((wk[y2, 2, ln] * j2 + wk[y2, 4, ln] * j4) + wk[y2, 5, ln] * j5) + wk[y2, 8, ln] * j8
                    if resolved:
                        z0 += wk[_Y, 9, ln]
                        z1 += wk[_Y + 1, 9, ln]
                        z2 += wk[_Y + 2, 9, ln]
                    wk[_SUMS, 0, ln] += z0 * z0
                    wk[_SUMS, 1, ln] += z1 * z1
                    wk[_SUMS, 2, ln] += z2 * z2
                    wk[_SUMS, 3, ln] += z0 * z1
                    wk[_SUMS, 4, ln] += z0 * z2
                    wk[_SUMS, 5, ln] += z1 * z2
            for ln in range(L):
                u0, u1, u2 = wk[_SUMS, 0, ln], wk[_SUMS, 1, ln], wk[_SUMS, 2, ln]
                u4 = u1 + u2 + 2.0 * wk[_SUMS, 5, ln]
                i = i0 + ln
                o_subj[i, 0], o_subj[i, 1], o_subj[i, 2], o_subj[i, 5] = u0, u1, u2, u2  # variances until the last pass
                o_subj[i, 4] = u4
                o_subj[i, 3] = u4 + u0 + 2.0 * (wk[_SUMS, 3, ln] + wk[_SUMS, 4, ln])
    # ---- the sds and the total sqrt((noise² + smoothing²) + subject²), over the chunk's flat arrays, a loop
    # per combination of parts (so that the compiler vectorises the square roots)
    vn, vs, vj, tt = o_noise.reshape(m * 6), o_smooth.reshape(m * 6), o_subj.reshape(m * 6), total.reshape(m * 6)
    if smoothing and subject:
        for e in range(m * 6):
            a_ = np.sqrt(vn[e])
            c_ = np.sqrt(vj[e])
            vn[e] = a_
            vj[e] = c_
            tt[e] = np.sqrt((a_ * a_ + vs[e] * vs[e]) + c_ * c_)
    elif smoothing:
        for e in range(m * 6):
            a_ = np.sqrt(vn[e])
            vn[e] = a_
            tt[e] = np.sqrt(a_ * a_ + vs[e] * vs[e])
    elif subject:
        for e in range(m * 6):
            a_ = np.sqrt(vn[e])
            c_ = np.sqrt(vj[e])
            vn[e] = a_
            vj[e] = c_
            tt[e] = np.sqrt(a_ * a_ + c_ * c_)
    else:
        for e in range(m * 6):
            a_ = np.sqrt(vn[e])
            vn[e] = a_
            tt[e] = np.sqrt(a_ * a_)


#: :func:`_chunk_loops` compiled (None without numba or with ``HNS_NUMBA=0``: the numpy chunks run).
chunk_kernel = kernels.jit(_chunk_loops)


def warm_up() -> None:
    """Compile (or load) :data:`chunk_kernel` with the argument types ``uncertainty._compiled_chunks`` gives it
    (one signature whatever the request)."""
    if chunk_kernel is None:
        return
    m, nb = 4, 1
    x, e3, ones = np.full((m, 3), 0.1), np.eye(3), np.ones(3)
    no_base = np.zeros((0, 2))
    x.flags.writeable = no_base.flags.writeable = False  # the kinematics as _compiled_chunks passes them
    factor = (np.ones((2, 9)), np.zeros((2, 9), dtype=np.int64), np.full(2, 9, dtype=np.int64))
    blocks = (np.zeros((nb, 3), dtype=np.int64), np.ones(nb, dtype=np.int64), np.ones((nb, 3, 3)))
    ends = (np.ones((nb, 2, 3, 3)), np.full(nb, 2, dtype=np.int64), np.ones((nb, 3)))
    flags = np.ones(nb, dtype=np.bool_), np.zeros(0, dtype=np.bool_)
    chunk_kernel(x, x, x, no_base, False, False, e3, ones, 9.81, e3, e3, ones, e3, True,
                 *factor, True, *blocks, flags[0], np.ones((nb, m)), np.zeros((0, 2), dtype=np.int64),
                 np.zeros((0, 3, 3)), flags[1], *ends, 2, 0, m, np.zeros((m, 11)), True, 1.0, np.ones((9, 2)), True,
                 True, np.ones((16, 2)), True, True, *(np.empty((m, 6)) for _ in range(4)))
