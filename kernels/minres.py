"""Warp kernels of the preconditioned MINRES saddle-point solve (:mod:`warpskin.dynamics.minres`).

The KKT matrix K = [Ã G̃ᵀ; G̃ −εI] ((n + nc) × (n + nc), CSR float32, dofs first, then one row per
constraint) is multiplied with :func:`kernels.fem.csr_mv`; dot products use
:func:`kernels.fem.dot_accumulate`. The SPD preconditioner is block diagonal: the inverted 3×3
diagonal blocks D_i of Ã (:func:`kernels.fem.diag_block_inverse`) for the dofs, and 1/S_jj for the
constraints, S = G̃ D⁻¹ G̃ᵀ + εI (the block-Jacobi approximation of the Schur complement).

All scalars of the Paige–Saunders recurrences live in one device array ``scal`` (float32):

====  ==========  ===================================================
slot  name        meaning
====  ==========  ===================================================
0     beta        β_k (M-norm of the current Lanczos vector)
1     oldb        β_{k−1} (0 before the first iteration)
2     alfa        α_k = v·K v (accumulated by dot_accumulate)
3     beta2       β_{k+1}² (accumulated by dot_accumulate)
4     dbar        δ̄ of the last plane rotation
5     epsln       ε of the last rotation
6     phibar      φ̄_k: the preconditioned residual norm ‖r_k‖_{M⁻¹}
7     cs          cosine of the last rotation
8     sn          sine of the last rotation
9     phi         φ_k: step length of this iteration
10    oldeps      ε_{k−1}
11    delta       δ_k
12    gamma       γ_k
13    count       iterations done
14    bref        b·M⁻¹b (reference for the relative residual)
15    true        r·M⁻¹r of the true residual r = b − K x (final check)
====  ==========  ===================================================
"""

import warp as wp

BETA, OLDB, ALFA, BETA2, PHIBAR, COUNT, BREF, TRUE = 0, 1, 2, 3, 6, 13, 14, 15
NSCAL = 16


@wp.kernel
def schur_diag_inverse(
    indptr: wp.array(dtype=wp.int32), indices: wp.array(dtype=wp.int32), data: wp.array(dtype=float),
    inv_blocks: wp.array(dtype=wp.mat33), n: int, out: wp.array(dtype=float),
):
    """out[j] = 1 / S_jj, S_jj = g_jᵀ D⁻¹ g_j + ε_j for constraint row n + j of K (entries left of column n
    are g_j, grouped by 3×3 block; the diagonal entry −ε_j ≤ 0 of the −εI block adds ε_j)."""
    j = wp.tid()
    row = n + j
    s = float(0.0)
    for k in range(indptr[row], indptr[row + 1]):
        c = indices[k]
        if c < n:
            B = inv_blocks[c // 3]
            for l in range(indptr[row], indptr[row + 1]):
                c2 = indices[l]
                if c2 < n and c2 // 3 == c // 3:
                    s += data[k] * B[c % 3, c2 % 3] * data[l]
        elif c == row:
            s -= data[k]
    if s > 0.0:
        out[j] = 1.0 / s
    else:
        out[j] = 1.0


@wp.kernel
def saddle_prec_apply(
    inv_blocks: wp.array(dtype=wp.mat33), inv_sdiag: wp.array(dtype=float), nb: int,
    r: wp.array(dtype=float), z: wp.array(dtype=float),
):
    """z = M⁻¹ r: thread i < nb applies the 3×3 block D_i⁻¹ to dofs 3i..3i+2, thread nb + j scales
    constraint j by 1/S_jj."""
    i = wp.tid()
    if i < nb:
        v = inv_blocks[i] * wp.vec3(r[3 * i], r[3 * i + 1], r[3 * i + 2])
        z[3 * i] = v[0]
        z[3 * i + 1] = v[1]
        z[3 * i + 2] = v[2]
    else:
        j = i - nb
        z[3 * nb + j] = inv_sdiag[j] * r[3 * nb + j]


@wp.kernel
def minres_init(scal: wp.array(dtype=float)):
    """β₁ = √(r₀·M⁻¹r₀) from slot 3; φ̄ = β = β₁; rotation state cs = −1, sn = 0; accumulators cleared."""
    b1 = wp.sqrt(wp.max(scal[3], 0.0))
    scal[0] = b1
    scal[1] = 0.0
    scal[2] = 0.0
    scal[3] = 0.0
    scal[4] = 0.0
    scal[5] = 0.0
    scal[6] = b1
    scal[7] = -1.0
    scal[8] = 0.0
    scal[13] = 0.0


@wp.kernel
def minres_lanczos_v(scal: wp.array(dtype=float), y: wp.array(dtype=float), v: wp.array(dtype=float)):
    """v = y / β (the new M-orthonormal Lanczos vector; 0 after a breakdown β = 0)."""
    i = wp.tid()
    beta = scal[0]
    s = float(0.0)
    if beta > 0.0:
        s = 1.0 / beta
    v[i] = s * y[i]


@wp.kernel
def minres_lanczos_a(scal: wp.array(dtype=float), r1: wp.array(dtype=float), y: wp.array(dtype=float)):
    """y −= (β_k / β_{k−1}) r1 (skipped in the first iteration, β₀ = 0)."""
    i = wp.tid()
    oldb = scal[1]
    if oldb > 0.0:
        y[i] = y[i] - (scal[0] / oldb) * r1[i]


@wp.kernel
def minres_lanczos_b(
    scal: wp.array(dtype=float), y: wp.array(dtype=float), r1: wp.array(dtype=float), r2: wp.array(dtype=float)
):
    """y −= (α_k / β_k) r2; then r1 = r2, r2 = y (shift of the three-term recurrence)."""
    i = wp.tid()
    beta = scal[0]
    c = float(0.0)
    if beta > 0.0:
        c = scal[2] / beta
    yi = y[i] - c * r2[i]
    y[i] = yi
    r1[i] = r2[i]
    r2[i] = yi


@wp.kernel
def minres_rotation(scal: wp.array(dtype=float)):
    """One thread: β_{k+1} = √slot3, the plane rotation that eliminates β_{k+1} from the tridiagonal
    (Paige–Saunders), φ_k and the new φ̄ (the residual norm); accumulators cleared, count += 1."""
    beta_old = scal[0]
    beta = wp.sqrt(wp.max(scal[3], 0.0))
    alfa = scal[2]
    cs = scal[7]
    sn = scal[8]
    dbar = scal[4]
    oldeps = scal[5]
    delta = cs * dbar + sn * alfa
    gbar = sn * dbar - cs * alfa
    epsln = sn * beta
    dbar = -cs * beta
    gamma = wp.sqrt(gbar * gbar + beta * beta)
    gamma = wp.max(gamma, 1.0e-30)
    cs = gbar / gamma
    sn = beta / gamma
    phi = cs * scal[6]
    scal[6] = sn * scal[6]
    scal[0] = beta
    scal[1] = beta_old
    scal[2] = 0.0
    scal[3] = 0.0
    scal[4] = dbar
    scal[5] = epsln
    scal[7] = cs
    scal[8] = sn
    scal[9] = phi
    scal[10] = oldeps
    scal[11] = delta
    scal[12] = gamma
    scal[13] = scal[13] + 1.0


@wp.kernel
def minres_update_x(
    scal: wp.array(dtype=float), v: wp.array(dtype=float), w2: wp.array(dtype=float), w: wp.array(dtype=float),
    x: wp.array(dtype=float),
):
    """w_new = (v − ε_{k−1} w2 − δ_k w) / γ_k (w2, w: the two previous directions); w2 = w, w = w_new;
    x += φ_k w_new."""
    i = wp.tid()
    a = w2[i]
    b = w[i]
    wn = (v[i] - scal[10] * a - scal[11] * b) / scal[12]
    w2[i] = b
    w[i] = wn
    x[i] = x[i] + scal[9] * wn
