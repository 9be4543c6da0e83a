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

Nothing of size (m, 3, 11) or (3m, r) is made: a frame's rows live in small work arrays, and the kernel is
one flat loop (a call per frame to a compiled helper taking arrays cost more than the arithmetic). Products
and sums run in plain loops where numpy used BLAS or einsum, so the sds agree with the numpy code (what
runs with ``HNS_NUMBA=0``) to rounding: ≤ 1e-13 relative (tests/core/test_kernels.py), the smoothing part's
to 1e-13 of its peak where C δ crosses zero. When equations.py's formulas change, this kernel must follow.
"""

from __future__ import annotations

import numpy as np

from .. import kernels

__all__ = ["chunk_kernel", "warm_up"]


def _chunk_loops(th, thd, thdd, acc, has_base, linear, M0, gamma, g, Kc, ell, k, A, springs,
                 fval, fidx, fdim, levelled, idx, dims, interior, lev, levels, pairs, X, cross_lev, ends, K, flip,
                 reach, start, n,
                 delta, smoothing, uniform, LJG, subject, resolved, G, springs_g, gravity_g,
                 o_noise, o_smooth, o_subj, total):  # pragma: no cover - compiled by numba
    """Frames start .. start + m of ``estimate`` (see the module's docstring). Arguments: θ, θ̇, θ̈
    (m, 3) and the base's acceleration (m, 2) (or (0, 2)); the model's constants (M0, γ, g, K_g + K_s for the
    small-angle model, L = Jx(0), k, A = Lᵀ diag(k) L, whether there are springs); the noise part's
    (:meth:`~hns_core.uncertainty.noise.NoisePart.kernel_arrays`, the blocks' levels (nb, m) of
    :meth:`~hns_core.uncertainty.noise.NoisePart.chunk_levels`); δ (m, 11) and the uniform factor; the subject
    part's LJG (9, P), G (16, P) and which resolved columns move; the outputs (m, 6) each."""
    m = th.shape[0]
    D = 11 if has_base else 9  # the state's columns of C (the base's two only with a base)
    r = fdim.shape[0]
    P = LJG.shape[1]
    nb = idx.shape[0]
    rows = np.zeros((6, D))
    sv, cv = np.empty(3), np.empty(3)
    Y = np.zeros((3, 9))
    R = np.zeros((3, 16))
    var = np.empty(6)
    lt = np.empty(6)
    S = np.zeros((max(nb, 1), 3, 3))
    rr = np.ones((max(nb, 1), 3))
    for i in range(m):
        # ---- C(t)'s rows (equations.linearisation_from, mass_matrix_from, spring_jacobian_from)
        if linear:  # the small-angle forms of sin θ and cos θ (subject_part.resolved_gradients'): θ and 1
            for p in range(3):
                sv[p] = th[i, p]
                cv[p] = 1.0
        else:  # libm's sin and cos, as numpy's (the same values: tests/core/test_kernels.py)
            for p in range(3):
                sv[p] = np.sin(th[i, p])
                cv[p] = np.cos(th[i, p])
        s0, s1, s2 = sv[0], sv[1], sv[2]
        c0, c1, c2 = cv[0], cv[1], cv[2]
        w0, w1, w2 = thd[i, 0], thd[i, 1], thd[i, 2]
        a0, a1, a2 = thdd[i, 0], thdd[i, 1], thdd[i, 2]
        # the pairs (0, 1), (0, 2), (1, 2): cos(θi − θj), sin(θi − θj) (equations._pair_trig)
        cd01, cd02, cd12 = c0 * c1 + s0 * s1, c0 * c2 + s0 * s2, c1 * c2 + s1 * s2
        sd01, sd02, sd12 = s0 * c1 - c0 * s1, s0 * c2 - c0 * s2, s1 * c2 - c1 * s2
        if linear:  # C = [K_g + K_s (− γ a_y on the diagonal), 0, M0, γ, −γ θ]
            for p in range(3):
                for j in range(3):
                    rows[p, j] = Kc[p, j]
                    rows[p, 3 + j] = 0.0
                    rows[p, 6 + j] = M0[p, j]
                if has_base:
                    rows[p, p] -= gamma[p] * acc[i, 1]
                    rows[p, 9] = gamma[p]
                    rows[p, 10] = -gamma[p] * th[i, p]
        else:
            mu01, mu02, mu12 = M0[0, 1], M0[0, 2], M0[1, 2]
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
                ax, ay = acc[i, 0], acc[i, 1]
                d00 -= gamma[0] * ((g + ay) * c0 + ax * s0)
                d11 -= gamma[1] * ((g + ay) * c1 + ax * s1)
                d22 -= gamma[2] * ((g + ay) * c2 + ax * s2)
            else:
                d00 -= (g * gamma[0]) * c0
                d11 -= (g * gamma[1]) * c1
                d22 -= (g * gamma[2]) * c2
            rows[0, 0], rows[0, 1], rows[0, 2] = d00, 0.0 - P01, 0.0 - P02
            rows[1, 0], rows[1, 1], rows[1, 2] = 0.0 - P10, d11, 0.0 - P12
            rows[2, 0], rows[2, 1], rows[2, 2] = 0.0 - P20, 0.0 - P21, d22
            if springs:  # + ∂S/∂θ = 2 diag(c) A diag(c) − 2 diag(s q), q = Lᵀ diag(k) x, x = L s
                for p in range(3):
                    q_p = 0.0
                    for kk in range(3):
                        x_k = (ell[kk, 0] * s0 + ell[kk, 1] * s1) + ell[kk, 2] * s2
                        q_p += (k[kk] * x_k) * ell[kk, p]
                    for j in range(3):
                        v = ((2.0 * cv[p]) * A[p, j]) * cv[j]
                        if j == p:
                            v -= (2.0 * sv[p]) * q_p
                        rows[p, j] += v
            # ∂F/∂θ̇: 2 μ sin Δ θ̇_j in F_i, −2 μ sin Δ θ̇_i in F_j
            rows[0, 3], rows[0, 4], rows[0, 5] = 0.0, ((2.0 * mu01) * sd01) * w1, ((2.0 * mu02) * sd02) * w2
            rows[1, 3], rows[1, 4], rows[1, 5] = ((-2.0 * mu01) * sd01) * w0, 0.0, ((2.0 * mu12) * sd12) * w2
            rows[2, 3], rows[2, 4], rows[2, 5] = ((-2.0 * mu02) * sd02) * w0, ((-2.0 * mu12) * sd12) * w1, 0.0
            # M(θ): M0 on the diagonal, M0_ij cos(θi − θj) off it
            m01, m02, m12 = mu01 * cd01, mu02 * cd02, mu12 * cd12
            rows[0, 6], rows[0, 7], rows[0, 8] = M0[0, 0], m01, m02
            rows[1, 6], rows[1, 7], rows[1, 8] = m01, M0[1, 1], m12
            rows[2, 6], rows[2, 7], rows[2, 8] = m02, m12, M0[2, 2]
            if has_base:  # ∂F/∂a = (γ c, −γ s)
                for p in range(3):
                    rows[p, 9] = gamma[p] * cv[p]
                    rows[p, 10] = -gamma[p] * sv[p]
        # ---- the noise part: the level-free blocks through the stationary factor, |C f|² (noise._norms_loops)
        v0 = v1 = v2 = e01 = e02 = e12 = 0.0
        for q in range(r):
            z0 = z1 = z2 = 0.0
            for j in range(fdim[q]):  # the column's nonzero entries, in order (a zero adds nothing)
                a = fidx[q, j]
                fa = fval[q, j]
                z0 += rows[0, a] * fa
                z1 += rows[1, a] * fa
                z2 += rows[2, a] * fa
            v0 += z0 * z0
            v1 += z1 * z1
            v2 += z2 * z2
            e01 += z0 * z1
            e02 += z0 * z2
            e12 += z1 * z2
        var[0], var[1], var[2], var[5] = v0, v1, v2, v2
        var[4] = v1 + v2 + 2.0 * e12
        var[3] = var[4] + v0 + 2.0 * (e01 + e02)
        frame = start + i
        ti = min(frame, n - 1 - frame)
        near = ti < reach
        if levelled or near:  # the moments' rows: F1 + F2 + F3, F2 + F3, F3 (noise.with_moment_rows)
            for a in range(D):
                rows[5, a] = rows[2, a]
                rows[4, a] = rows[1, a] + rows[2, a]
                rows[3, a] = rows[0, a] + rows[4, a]
        if levelled:  # the blocks and cross blocks with a level, at their interior covariance, times it
            for p in range(6):
                lt[p] = 0.0
            for b in range(nb):
                if not lev[b]:
                    continue
                d = dims[b]
                for p in range(6):
                    qf = 0.0
                    for cc in range(d):
                        u = 0.0
                        for a in range(d):
                            u += rows[p, idx[b, a]] * interior[b, a, cc]
                        qf += u * rows[p, idx[b, cc]]
                    lt[p] += qf * levels[b, i]
            for e in range(pairs.shape[0]):
                if not cross_lev[e]:
                    continue
                bj, bk = pairs[e, 0], pairs[e, 1]
                w = np.sqrt(levels[bj, i] * levels[bk, i])
                for p in range(6):
                    qf = 0.0
                    for a in range(dims[bj]):
                        u = 0.0
                        for cc in range(dims[bk]):
                            u += X[e, a, cc] * rows[p, idx[bk, cc]]
                        qf += rows[p, idx[bj, a]] * u
                    lt[p] += 2.0 * (qf * w)
            for p in range(6):
                var[p] += lt[p]
        if near:  # the end rows' own covariance (NoisePart._end_terms); a block past its end rows adds zero
            at_end = (n - 1 - frame) < frame
            for b in range(nb):
                d = dims[b]
                if ti >= K[b]:
                    for a in range(d):
                        rr[b, a] = 1.0
                    continue
                for a in range(d):  # S = Σ(t) − Σ₀ (z Σ(t) z − z Σ₀ z as one form), rr Σ(t)'s sds over Σ₀'s
                    for cc in range(d):
                        v = ends[b, ti, a, cc]
                        if at_end:
                            v = v * (flip[b, a] * flip[b, cc])
                        if cc == a:
                            rr[b, a] = np.sqrt(max(v, 0.0)) / np.sqrt(max(interior[b, a, a], 1e-300))
                        S[b, a, cc] = v - interior[b, a, cc]
            for p in range(6):
                acc_p = 0.0
                for b in range(nb):
                    if ti >= K[b]:
                        continue
                    d = dims[b]
                    q1 = 0.0
                    for a in range(d):
                        s1_ = 0.0
                        for cc in range(d):
                            s1_ += S[b, a, cc] * rows[p, idx[b, cc]]
                        q1 += rows[p, idx[b, a]] * s1_
                    acc_p += q1 * levels[b, i]
                for e in range(pairs.shape[0]):
                    bj, bk = pairs[e, 0], pairs[e, 1]
                    if ti >= K[bj] and ti >= K[bk]:  # both at their interior sds: r r − 1 = 0
                        continue
                    qf = 0.0
                    for a in range(dims[bj]):
                        u = 0.0
                        for cc in range(dims[bk]):
                            u += X[e, a, cc] * (rr[bj, a] * rr[bk, cc] - 1.0) * rows[p, idx[bk, cc]]
                        qf += rows[p, idx[bj, a]] * u
                    acc_p += 2.0 * qf * np.sqrt(levels[bj, i] * levels[bk, i])
                var[p] += acc_p
        for p in range(6):
            o_noise[i, p] = max(var[p], 0.0)  # a variance until the last pass
        # ---- the smoothing part: |C δ| times the uniform factor
        if smoothing:
            x0 = x1 = x2 = 0.0
            for a in range(D):
                x0 += rows[0, a] * delta[i, a]
                x1 += rows[1, a] * delta[i, a]
                x2 += rows[2, a] * delta[i, a]
            x4 = x1 + x2
            o_smooth[i, 0] = np.abs(x0) * uniform
            o_smooth[i, 1] = np.abs(x1) * uniform
            o_smooth[i, 2] = np.abs(x2) * uniform
            o_smooth[i, 3] = np.abs(x0 + x4) * uniform
            o_smooth[i, 4] = np.abs(x4) * uniform
            o_smooth[i, 5] = np.abs(x2) * uniform
        # ---- the subject part: |Y LJG (+ R G)|² (equations.regressor_from / linear_regressor_from)
        if subject:
            for p in range(3):
                Y[p, p] = thdd[i, p]
            if linear:
                Y[0, 3], Y[1, 3] = thdd[i, 1], thdd[i, 0]
                Y[0, 4], Y[2, 4] = thdd[i, 2], thdd[i, 0]
                Y[1, 5], Y[2, 5] = thdd[i, 2], thdd[i, 1]
                for p in range(3):
                    if has_base:
                        Y[p, 6 + p] = acc[i, 0] - (g + acc[i, 1]) * th[i, p]
                    else:
                        Y[p, 6 + p] = -g * th[i, p]
            else:
                q0_, q1_, q2_ = w0 * w0, w1 * w1, w2 * w2
                Y[0, 3], Y[1, 3] = cd01 * a1 + sd01 * q1_, cd01 * a0 - sd01 * q0_
                Y[0, 4], Y[2, 4] = cd02 * a2 + sd02 * q2_, cd02 * a0 - sd02 * q0_
                Y[1, 5], Y[2, 5] = cd12 * a2 + sd12 * q2_, cd12 * a1 - sd12 * q1_
                for p in range(3):
                    if has_base:
                        Y[p, 6 + p] = acc[i, 0] * cv[p] - (g + acc[i, 1]) * sv[p]
                    else:
                        Y[p, 6 + p] = -g * sv[p]
            if resolved:  # subject_part.resolved_gradients' springs and gravity columns (θ, 1 for s, c if linear)
                for p in range(3):
                    for q in range(16):
                        R[p, q] = 0.0
                if springs_g:  # equations.spring_parameter_derivatives_from
                    for kk in range(3):
                        xk = (ell[kk, 0] * s0 + ell[kk, 1] * s1) + ell[kk, 2] * s2
                        for p in range(3):
                            R[p, 12 + kk] = ((2.0 * cv[p]) * ell[kk, p]) * xk
                    for kk, ll, col in ((0, 0, 6), (1, 0, 0), (2, 0, 0), (1, 1, 7), (2, 1, 1), (2, 2, 8)):
                        sl = sv[ll]
                        xk = (ell[kk, 0] * s0 + ell[kk, 1] * s1) + ell[kk, 2] * s2
                        for p in range(3):
                            term = ((2.0 * k[kk]) * ell[kk, p]) * sl
                            if p == ll:
                                term += (2.0 * k[kk]) * xk
                            R[p, col] += cv[p] * term
                if gravity_g:
                    for p in range(3):
                        R[p, 15] = -gamma[p] * sv[p]
            u0 = u1 = u2 = e01 = e02 = e12 = 0.0
            for q in range(P):  # Y's nonzero columns: row 0: 0, 3, 4, 6; row 1: 1, 3, 5, 7; row 2: 2, 4, 5, 8
                z0 = ((Y[0, 0] * LJG[0, q] + Y[0, 3] * LJG[3, q]) + Y[0, 4] * LJG[4, q]) + Y[0, 6] * LJG[6, q]
                z1 = ((Y[1, 1] * LJG[1, q] + Y[1, 3] * LJG[3, q]) + Y[1, 5] * LJG[5, q]) + Y[1, 7] * LJG[7, q]
                z2 = ((Y[2, 2] * LJG[2, q] + Y[2, 4] * LJG[4, q]) + Y[2, 5] * LJG[5, q]) + Y[2, 8] * LJG[8, q]
                if resolved:
                    y0 = y1 = y2 = 0.0
                    for a in range(16):
                        y0 += R[0, a] * G[a, q]
                        y1 += R[1, a] * G[a, q]
                        y2 += R[2, a] * G[a, q]
                    z0 += y0
                    z1 += y1
                    z2 += y2
                u0 += z0 * z0
                u1 += z1 * z1
                u2 += z2 * z2
                e01 += z0 * z1
                e02 += z0 * z2
                e12 += z1 * z2
            lt[0], lt[1], lt[2], lt[5] = u0, u1, u2, u2
            lt[4] = u1 + u2 + 2.0 * e12
            lt[3] = lt[4] + u0 + 2.0 * (e01 + e02)
            for p in range(6):
                o_subj[i, p] = lt[p]  # a variance until the last pass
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
    factor = (np.ones((2, 9)), np.zeros((2, 9), dtype=np.int64), np.full(2, 9, dtype=np.int64))
    blocks = (np.zeros((nb, 3), dtype=np.int64), np.ones(nb, dtype=np.int64), np.ones((nb, 3, 3)))
    ends = (np.ones((nb, 2, 3, 3)), np.full(nb, 2, dtype=np.int64), np.ones((nb, 3)))
    flags = np.ones(nb, dtype=np.bool_), np.zeros(0, dtype=np.bool_)
    chunk_kernel(x, x, x, np.zeros((0, 2)), False, False, e3, ones, 9.81, e3, e3, ones, e3, True,
                 *factor, True, *blocks, flags[0], np.ones((nb, m)), np.zeros((0, 2), dtype=np.int64),
                 np.zeros((0, 3, 3)), flags[1], *ends, 2, 0, m, np.zeros((m, 11)), True, 1.0, np.ones((9, 2)), True,
                 True, np.ones((16, 2)), True, True, *(np.empty((m, 6)) for _ in range(4)))
