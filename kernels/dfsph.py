"""Warp kernels of DFSPH (Bender & Koschier 2015), the divergence-free SPH solver: the factor α, the
density rate and the Jacobi stiffness of both velocity projections, their convergence test and
velocity corrections, and the CPU path that stores each pair's kernel gradient once per sub-step.
Units and conventions as in :mod:`warpskin.kernels.sph`, whose neighbour lists and smoothing
kernels these read.
"""

import warp as wp

from .neighbor_lists import NeighborList, fluid_neighbor, separation, wall_neighbor
from .smoothing import kernel_grad, kernel_w


# --------------------------------------------------------------------------------------------------
# DFSPH (Bender & Koschier 2015): divergence-free and constant-density velocity projections
# --------------------------------------------------------------------------------------------------
@wp.kernel
def dfsph_alpha(
    nl: NeighborList,
    x: wp.array(dtype=wp.vec3),
    rho: wp.array(dtype=float),
    mass: float,
    xb: wp.array(dtype=wp.vec3),
    psi: wp.array(dtype=float),
    H: float,
    kind: int,
    alpha: wp.array(dtype=float),
):
    """α_i = ρ_i / (|Σ_j m∇W_ij + Σ_b ψ_b∇W_ib|² + Σ_j |m∇W_ij|²) (m⁵/kg)."""
    t = wp.tid()
    i = nl.order[t]
    xi = x[i]
    gsum = wp.vec3(0.0)
    g2 = float(0.0)
    k = int(0)
    while k < nl.fluid_count[t]:  # (compiles tighter than range())
        j = fluid_neighbor(nl, t, k)
        d = separation(xi, x[j], nl.period)
        g = mass * kernel_grad(d, wp.length(d), H, kind)
        gsum += g
        g2 += wp.dot(g, g)
        k += 1
    k = int(0)
    while k < nl.wall_count[t]:
        b = wall_neighbor(nl, t, k)
        d = separation(xi, xb[b], nl.period)
        gsum += psi[b] * kernel_grad(d, wp.length(d), H, kind)
        k += 1
    den = wp.dot(gsum, gsum) + g2
    a = float(0.0)
    if den > 1.0e-9 * mass * mass / (H * H * H * H * H * H * H * H):
        a = rho[i] / den
    alpha[i] = a


@wp.kernel
def density_rate(
    nl: NeighborList,
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    mass: float,
    xb: wp.array(dtype=wp.vec3),
    vb: wp.array(dtype=wp.vec3),
    psi: wp.array(dtype=float),
    H: float,
    kind: int,
    drho: wp.array(dtype=float),
):
    """Dρ_i/Dt = Σ_j m (v_i − v_j)·∇W_ij + Σ_b ψ_b (v_i − v_b)·∇W_ib (kg/m³/s)."""
    t = wp.tid()
    i = nl.order[t]
    xi = x[i]
    vi = v[i]
    r_ = float(0.0)
    k = int(0)
    while k < nl.fluid_count[t]:
        j = fluid_neighbor(nl, t, k)
        d = separation(xi, x[j], nl.period)
        r_ += mass * wp.dot(vi - v[j], kernel_grad(d, wp.length(d), H, kind))
        k += 1
    k = int(0)
    while k < nl.wall_count[t]:
        b = wall_neighbor(nl, t, k)
        d = separation(xi, xb[b], nl.period)
        r_ += psi[b] * wp.dot(vi - vb[b], kernel_grad(d, wp.length(d), H, kind))
        k += 1
    drho[i] = r_


@wp.kernel
def dfsph_stiffness(
    rho: wp.array(dtype=float),
    drho: wp.array(dtype=float),
    alpha: wp.array(dtype=float),
    rho0: float,
    dt: wp.array(dtype=float),
    mode: int,
    kappa: wp.array(dtype=float),
    err: wp.array(dtype=float),
):
    """Stiffness κ_i (m²/s²) of one Jacobi iteration; err[0] += the compression it corrects (kg/m³).

    mode 0 (constant density): κ = max(ρ_i + dt Dρ_i/Dt − ρ0, 0) α_i / dt²;
    mode 1 (divergence-free): κ = max(Dρ_i/Dt, 0) α_i / dt (error counted as dt·Dρ/Dt)."""
    i = wp.tid()
    h = dt[0]
    e = float(0.0)
    k = float(0.0)
    if mode == 0:
        e = wp.max(rho[i] + h * drho[i] - rho0, 0.0)
        k = e * alpha[i] / (h * h)
    else:
        e = wp.max(drho[i], 0.0) * h
        k = e * alpha[i] / (h * h)
    kappa[i] = k
    wp.atomic_add(err, 0, e)


@wp.kernel
def dfsph_convergence(
    err: wp.array(dtype=float),
    scale: float,
    tolerance: float,
    max_iterations: int,
    iteration: wp.array(dtype=wp.int32),
    correct: wp.array(dtype=wp.int32),
    again: wp.array(dtype=wp.int32),
    record: wp.array(dtype=float),
    slot: int,
):
    """The device-side loop control of one DFSPH projection (launched with dim 1, so the Jacobi
    iterations replay inside a CUDA graph): e = err[0]·scale is the mean relative error of the
    stiffness just computed. Converged (iteration ≥ 1 and e ≤ tolerance) or not finite: stop
    without correcting. Otherwise correct = 1, iteration += 1, and go on while iteration <
    max_iterations. record[slot] = iterations done, record[slot + 1] = e."""
    e = err[0] * scale
    it = iteration[0]
    if (it >= 1 and e <= tolerance) or not wp.isfinite(e):
        correct[0] = 0
        again[0] = 0
    else:
        correct[0] = 1
        it = it + 1
        iteration[0] = it
        again[0] = int(it < max_iterations)
    record[slot] = float(it)
    record[slot + 1] = e


@wp.kernel
def multiply(a: wp.array(dtype=float), b: wp.array(dtype=float), out: wp.array(dtype=float)):
    """out = a · b elementwise."""
    i = wp.tid()
    out[i] = a[i] * b[i]


@wp.kernel
def accumulate(a: wp.array(dtype=float), b: wp.array(dtype=float)):
    """a += b."""
    i = wp.tid()
    a[i] = a[i] + b[i]


@wp.kernel
def dfsph_correct_velocity(
    nl: NeighborList,
    x: wp.array(dtype=wp.vec3),
    rho: wp.array(dtype=float),
    kappa: wp.array(dtype=float),
    mass: float,
    xb: wp.array(dtype=wp.vec3),
    psi: wp.array(dtype=float),
    dt: wp.array(dtype=float),
    H: float,
    kind: int,
    v: wp.array(dtype=wp.vec3),
):
    """v_i −= dt (Σ_j m (κ_i/ρ_i + κ_j/ρ_j) ∇W_ij + Σ_b ψ_b (κ_i/ρ_i) ∇W_ib) (m/s)."""
    t = wp.tid()
    i = nl.order[t]
    xi = x[i]
    ki = kappa[i] / rho[i]
    dv = wp.vec3(0.0)
    k = int(0)
    while k < nl.fluid_count[t]:
        j = fluid_neighbor(nl, t, k)
        d = separation(xi, x[j], nl.period)
        dv += mass * (ki + kappa[j] / rho[j]) * kernel_grad(d, wp.length(d), H, kind)
        k += 1
    if ki > 0.0:
        k = int(0)
        while k < nl.wall_count[t]:
            b = wall_neighbor(nl, t, k)
            d = separation(xi, xb[b], nl.period)
            dv += psi[b] * ki * kernel_grad(d, wp.length(d), H, kind)
            k += 1
    v[i] = v[i] - dt[0] * dv


# DFSPH on the CPU: what the Jacobi iterations of a sub-step share, computed once per sub-step (the
# positions, the walls and ψ do not change during the projections): the kernel gradient of every
# listed fluid pair, gf[s] = ∇_i W(x_i − x_j) at the list's own slot (fluid[s] = j), and of the walls
# only two sums per particle, G_i = Σ_b ψ_b ∇W_ib and c_i = Σ_b ψ_b v_b·∇W_ib, since every wall term
# of the iterations is linear in them: Σ_b ψ_b (v_i − v_b)·∇W_ib = v_i·G_i − c_i and
# Σ_b ψ_b (κ_i/ρ_i) ∇W_ib = (κ_i/ρ_i) G_i. Each iteration then reads one stored vector per fluid
# pair and none per wall pair (SPlisHSPlasH stores its gradients likewise). The fluid sums are the
# same floating-point expressions as in the kernels above; the wall sums are regrouped, so results
# differ from the recomputing kernels by rounding only.
@wp.kernel
def density_rate_stiffness_stored(
    nl: NeighborList,
    gf: wp.array(dtype=wp.vec3),
    wall_grad: wp.array(dtype=wp.vec3),
    wall_rate: wp.array(dtype=float),
    v: wp.array(dtype=wp.vec3),
    mass: float,
    rho: wp.array(dtype=float),
    alpha: wp.array(dtype=float),
    rho0: float,
    dt: wp.array(dtype=float),
    mode: int,
    drho: wp.array(dtype=float),
    kappa: wp.array(dtype=float),
    kappa_rho: wp.array(dtype=float),
    err: wp.array(dtype=float),
):
    """:func:`density_rate` from the stored gradients and sums, and :func:`dfsph_stiffness` of the
    same particle in the same pass (err[0] summed in row order)."""
    t = wp.tid()
    i = nl.order[t]
    vi = v[i]
    r_ = float(0.0)
    k = int(0)
    while k < nl.fluid_count[t]:
        s = t * nl.f_row + k * nl.f_slot
        r_ += mass * wp.dot(vi - v[nl.fluid[s]], gf[s])
        k += 1
    r_ += wp.dot(vi, wall_grad[i]) - wall_rate[i]
    drho[i] = r_
    h = dt[0]
    e = float(0.0)
    kk = float(0.0)
    if mode == 0:
        e = wp.max(rho[i] + h * r_ - rho0, 0.0)
        kk = e * alpha[i] / (h * h)
    else:
        e = wp.max(r_, 0.0) * h
        kk = e * alpha[i] / (h * h)
    kappa[i] = kk
    kappa_rho[i] = kk / rho[i]  # κ_i/ρ_i (1/s²·…): read by every neighbour's correction
    wp.atomic_add(err, 0, e)


@wp.kernel
def dfsph_correct_velocity_stored(
    nl: NeighborList,
    gf: wp.array(dtype=wp.vec3),
    wall_grad: wp.array(dtype=wp.vec3),
    kappa_rho: wp.array(dtype=float),
    kappa: wp.array(dtype=float),
    mass: float,
    dt: wp.array(dtype=float),
    v: wp.array(dtype=wp.vec3),
    kappa_sum: wp.array(dtype=float),
):
    """:func:`dfsph_correct_velocity` from the stored gradients and G_i, with κ_j/ρ_j read from
    kappa_rho (the stiffness pass wrote it: the same quotient), and kappa_sum += κ (:func:`accumulate`)."""
    t = wp.tid()
    i = nl.order[t]
    ki = kappa_rho[i]
    dv = wp.vec3(0.0)
    k = int(0)
    while k < nl.fluid_count[t]:
        s = t * nl.f_row + k * nl.f_slot
        j = nl.fluid[s]
        dv += mass * (ki + kappa_rho[j]) * gf[s]
        k += 1
    if ki > 0.0:
        dv += ki * wall_grad[i]
    v[i] = v[i] - dt[0] * dv
    kappa_sum[i] = kappa_sum[i] + kappa[i]


@wp.kernel
def dfsph_density_gradients_alpha(
    nl: NeighborList,
    x: wp.array(dtype=wp.vec3),
    mass: float,
    xb: wp.array(dtype=wp.vec3),
    vb: wp.array(dtype=wp.vec3),
    psi: wp.array(dtype=float),
    H: float,
    kind: int,
    rho: wp.array(dtype=float),
    gf: wp.array(dtype=wp.vec3),
    wall_grad: wp.array(dtype=wp.vec3),
    wall_rate: wp.array(dtype=float),
    alpha: wp.array(dtype=float),
):
    """``fluid_density`` (ρ_i, kg/m³, the same sums in the same order), and in the same pass over the
    lists (α_i needs only the particle's own ρ_i; each pair's distance is shared): gf = ∇W (1/m⁴) of
    the listed fluid pairs at their slots, wall_grad = G_i (kg/m⁴), wall_rate = c_i (kg/m³/s), and α_i
    of :func:`dfsph_alpha`."""
    t = wp.tid()
    i = nl.order[t]
    xi = x[i]
    r_ = mass * kernel_w(0.0, H, kind)
    gsum = wp.vec3(0.0)
    g2 = float(0.0)
    k = int(0)
    while k < nl.fluid_count[t]:
        s = t * nl.f_row + k * nl.f_slot
        d = separation(xi, x[nl.fluid[s]], nl.period)
        r = wp.length(d)
        r_ += mass * kernel_w(r, H, kind)
        gk = kernel_grad(d, r, H, kind)
        gf[s] = gk
        g = mass * gk
        gsum += g
        g2 += wp.dot(g, g)
        k += 1
    gw = wp.vec3(0.0)
    cw = float(0.0)
    k = int(0)
    while k < nl.wall_count[t]:
        b = wall_neighbor(nl, t, k)
        d = separation(xi, xb[b], nl.period)
        r = wp.length(d)
        r_ += psi[b] * kernel_w(r, H, kind)
        g = psi[b] * kernel_grad(d, r, H, kind)
        gw += g
        cw += wp.dot(vb[b], g)
        k += 1
    rho[i] = r_
    wall_grad[i] = gw
    wall_rate[i] = cw
    gsum += gw
    den = wp.dot(gsum, gsum) + g2
    a = float(0.0)
    if den > 1.0e-9 * mass * mass / (H * H * H * H * H * H * H * H):
        a = r_ / den
    alpha[i] = a
