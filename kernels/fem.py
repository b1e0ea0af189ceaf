"""FEM kernels: element forces, tangent stiffness and energy for linear tets and trilinear hexes,
fibre (muscle) stress, nodal gravity, and the sparse/CG kernels of the implicit solver.

Every element kernel is generated for float32 (production) and float64 (finite-difference tests) by
:func:`_make_element_kernels`; all are defined at import time, before the module's first launch.

Element data (built in :mod:`warpskin.dynamics.fem`):

* ``elem`` (m, nn) int32 node indices (nn = 4 tets, 8 hexes);
* ``grad`` (m·nq·nn) vec3: reference shape-function gradients ∂N_a/∂X (1/m) at quadrature point q,
  flat index (e·nq + q)·nn + a;
* ``wdet`` (m·nq): quadrature weight × det(∂X/∂ξ) (m³);
* ``mat`` (m, 8): material ``[kind, p0..p6]``; kind 0 linear (p0 = μ, p1 = λ), 1 corotated linear
  (p0 = μ, p1 = λ), 2 Mooney–Rivlin (p0..p5 = C10, C01, C20, C11, C02, κ, in Pa; p6 ≠ 0: the bulk term κ/2 (J − 1)² is
  not evaluated per quadrature point but once per element on the mean dilatation V/V0, by
  ``element_mean_bulk_force_stiffness``).

Outputs: per-element nodal forces ``f_elem`` (m·nn) vec3 (N), stiffness blocks ``k_elem`` (m·nn·nn)
mat33 (N/m, flat index (e·nn + a)·nn + b, block ∂²E/∂x_a∂x_b), minimum det F per element ``jmin`` (m).
"""

import warp as wp

# no autodiff here (tests use finite differences) and no loop unrolling: keeps the module small
wp.set_module_options({"enable_backward": False, "max_unroll": 1})

MAT_LINEAR = 0
MAT_COROTATED = 1
MAT_MOONEY_RIVLIN = 2


def _make_material_funcs(S):
    mat33 = wp.types.matrix((3, 3), S)
    vec3 = wp.types.vector(3, S)

    @wp.func
    def polar_rotation(F: mat33):
        U = mat33()
        s = vec3()
        V = mat33()
        wp.svd3(F, U, s, V)
        R = U * wp.transpose(V)
        if wp.determinant(R) < S(0.0):
            D = wp.identity(n=3, dtype=S)
            D[2, 2] = S(-1.0)
            R = U * D * wp.transpose(V)
        return R

    @wp.func
    def mr_energy(F: mat33, c10: S, c01: S, c20: S, c11: S, c02: S, kappa: S):
        J = wp.determinant(F)
        C = wp.transpose(F) * F
        I1 = wp.trace(C)
        I2 = S(0.5) * (I1 * I1 - wp.ddot(C, C))
        j23 = wp.pow(J, S(-2.0) / S(3.0))
        b1 = j23 * I1 - S(3.0)
        b2 = j23 * j23 * I2 - S(3.0)
        return (c10 * b1 + c01 * b2 + c20 * b1 * b1 + c11 * b1 * b2 + c02 * b2 * b2
                + S(0.5) * kappa * (J - S(1.0)) * (J - S(1.0)))

    @wp.func
    def mr_stress(F: mat33, c10: S, c01: S, c20: S, c11: S, c02: S, kappa: S):
        J = wp.determinant(F)
        FiT = wp.transpose(wp.inverse(F))
        C = wp.transpose(F) * F
        I1 = wp.trace(C)
        I2 = S(0.5) * (I1 * I1 - wp.ddot(C, C))
        j23 = wp.pow(J, S(-2.0) / S(3.0))
        b1 = j23 * I1 - S(3.0)
        b2 = j23 * j23 * I2 - S(3.0)
        W1 = c10 + S(2.0) * c20 * b1 + c11 * b2
        W2 = c01 + c11 * b1 + S(2.0) * c02 * b2
        g1 = j23 * (S(2.0) * F - (S(2.0) / S(3.0)) * I1 * FiT)
        g2 = j23 * j23 * (S(2.0) * (I1 * F - F * C) - (S(4.0) / S(3.0)) * I2 * FiT)
        return W1 * g1 + W2 * g2 + kappa * (J - S(1.0)) * J * FiT

    @wp.func
    def mr_dstress(F: mat33, dF: mat33, c10: S, c01: S, c20: S, c11: S, c02: S, kappa: S):
        J = wp.determinant(F)
        Fi = wp.inverse(F)
        FiT = wp.transpose(Fi)
        C = wp.transpose(F) * F
        I1 = wp.trace(C)
        I2 = S(0.5) * (I1 * I1 - wp.ddot(C, C))
        j23 = wp.pow(J, S(-2.0) / S(3.0))
        b1 = j23 * I1 - S(3.0)
        b2 = j23 * j23 * I2 - S(3.0)
        W1 = c10 + S(2.0) * c20 * b1 + c11 * b2
        W2 = c01 + c11 * b1 + S(2.0) * c02 * b2
        g1 = j23 * (S(2.0) * F - (S(2.0) / S(3.0)) * I1 * FiT)
        g2 = j23 * j23 * (S(2.0) * (I1 * F - F * C) - (S(4.0) / S(3.0)) * I2 * FiT)
        # directional derivatives along dF
        trJ = wp.trace(Fi * dF)  # dJ / J
        dFiT = -(FiT * wp.transpose(dF) * FiT)
        dC = wp.transpose(dF) * F + wp.transpose(F) * dF
        dI1 = wp.trace(dC)
        dI2 = I1 * dI1 - wp.ddot(C, dC)
        db1 = wp.ddot(g1, dF)
        db2 = wp.ddot(g2, dF)
        dW1 = S(2.0) * c20 * db1 + c11 * db2
        dW2 = c11 * db1 + S(2.0) * c02 * db2
        dg1 = (S(-2.0) / S(3.0)) * trJ * g1 + j23 * (S(2.0) * dF - (S(2.0) / S(3.0)) * (dI1 * FiT + I1 * dFiT))
        dg2 = (S(-4.0) / S(3.0)) * trJ * g2 + j23 * j23 * (
            S(2.0) * (dI1 * F + I1 * dF - dF * C - F * dC) - (S(4.0) / S(3.0)) * (dI2 * FiT + I2 * dFiT))
        dJ = J * trJ
        dvol = kappa * ((S(2.0) * J - S(1.0)) * dJ * FiT + (J - S(1.0)) * J * dFiT)
        return dW1 * g1 + W1 * dg1 + dW2 * g2 + W2 * dg2 + dvol

    @wp.func
    def energy(F: mat33, kind: int, p0: S, p1: S, p2: S, p3: S, p4: S, p5: S):
        I = wp.identity(n=3, dtype=S)
        if kind == 0:
            e = S(0.5) * (F + wp.transpose(F)) - I
            return p0 * wp.ddot(e, e) + S(0.5) * p1 * wp.trace(e) * wp.trace(e)
        if kind == 1:
            R = polar_rotation(F)
            Sm = wp.transpose(R) * F - I
            t = wp.trace(Sm)
            return p0 * wp.ddot(F - R, F - R) + S(0.5) * p1 * t * t
        return mr_energy(F, p0, p1, p2, p3, p4, p5)

    @wp.func
    def stress(F: mat33, R: mat33, kind: int, p0: S, p1: S, p2: S, p3: S, p4: S, p5: S):
        """First Piola–Kirchhoff stress (Pa); R is the polar rotation of F (used by kind 1)."""
        I = wp.identity(n=3, dtype=S)
        if kind == 0:
            e = S(0.5) * (F + wp.transpose(F)) - I
            return S(2.0) * p0 * e + p1 * wp.trace(e) * I
        if kind == 1:
            t = wp.trace(wp.transpose(R) * F) - S(3.0)
            return S(2.0) * p0 * (F - R) + p1 * t * R
        return mr_stress(F, p0, p1, p2, p3, p4, p5)

    @wp.func
    def dstress(F: mat33, R: mat33, dF: mat33, kind: int, p0: S, p1: S, p2: S, p3: S, p4: S, p5: S):
        """Directional derivative of the first Piola–Kirchhoff stress along dF (exact tangent)."""
        I = wp.identity(n=3, dtype=S)
        if kind == 0:
            return p0 * (dF + wp.transpose(dF)) + p1 * wp.trace(dF) * I
        if kind == 1:
            Sm = wp.transpose(R) * F
            A = wp.transpose(R) * dF - wp.transpose(dF) * R
            a = vec3(A[2, 1], A[0, 2], A[1, 0])
            w = wp.inverse(wp.trace(Sm) * I - Sm) * a
            dR = R * wp.skew(w)
            t = wp.trace(Sm) - S(3.0)
            return S(2.0) * p0 * (dF - dR) + p1 * wp.trace(wp.transpose(R) * dF) * R + p1 * t * dR
        return mr_dstress(F, dF, p0, p1, p2, p3, p4, p5)

    @wp.func
    def fibre_tension(lam: S, act: S, smax: S, p1: S, p2: S, lstar: S):
        """Nominal fibre stress T(λ) (Pa) and dT/dλ: Blemker-style active f_L plus exponential passive."""
        fl = S(0.0)
        dfl = S(0.0)
        if lam > S(0.4) and lam <= S(0.6):
            fl = S(9.0) * (lam - S(0.4)) * (lam - S(0.4))
            dfl = S(18.0) * (lam - S(0.4))
        elif lam > S(0.6) and lam < S(1.4):
            fl = S(1.0) - S(4.0) * (S(1.0) - lam) * (S(1.0) - lam)
            dfl = S(8.0) * (S(1.0) - lam)
        elif lam >= S(1.4) and lam < S(1.6):
            fl = S(9.0) * (lam - S(1.6)) * (lam - S(1.6))
            dfl = S(18.0) * (lam - S(1.6))
        fp = S(0.0)
        dfp = S(0.0)
        if lam > S(1.0):
            if lam < lstar:
                fp = p1 * (wp.exp(p2 * (lam - S(1.0))) - S(1.0))
                dfp = p1 * p2 * wp.exp(p2 * (lam - S(1.0)))
            else:
                e = wp.exp(p2 * (lstar - S(1.0)))
                fp = p1 * (e - S(1.0)) + p1 * p2 * e * (lam - lstar)
                dfp = p1 * p2 * e
        return smax * (act * fl + fp), smax * (act * dfl + dfp)

    return polar_rotation, energy, stress, dstress, fibre_tension


def _make_element_kernels(S, nn, nq):
    mat33 = wp.types.matrix((3, 3), S)
    vec3 = wp.types.vector(3, S)
    polar_rotation, energy, stress, dstress, fibre_tension = _make_material_funcs(S)

    @wp.kernel
    def elastic_force_stiffness(
        x: wp.array(dtype=vec3),
        elem: wp.array2d(dtype=wp.int32),
        grad: wp.array(dtype=vec3),
        wdet: wp.array(dtype=S),
        mat: wp.array2d(dtype=S),
        want_k: int,
        f_elem: wp.array(dtype=vec3),
        k_elem: wp.array(dtype=mat33),
        jmin: wp.array(dtype=S),
    ):
        e = wp.tid()
        kind = int(mat[e, 0])
        p0 = mat[e, 1]
        p1 = mat[e, 2]
        p2 = mat[e, 3]
        p3 = mat[e, 4]
        p4 = mat[e, 5]
        p5 = mat[e, 6]
        if kind == 2 and mat[e, 7] != S(0.0):
            p5 = S(0.0)  # element-mean bulk: added by element_mean_bulk_force_stiffness
        for a in range(nn):
            f_elem[e * nn + a] = vec3()
            if want_k != 0:
                for b in range(nn):
                    k_elem[(e * nn + a) * nn + b] = mat33()
        jm = S(1.0e30)
        for q in range(nq):
            g0 = (e * nq + q) * nn
            F = mat33()
            for a in range(nn):
                F += wp.outer(x[elem[e, a]], grad[g0 + a])
            J = wp.determinant(F)
            jm = wp.min(jm, J)
            R = wp.identity(n=3, dtype=S)
            if kind == 1:
                R = polar_rotation(F)
            P = stress(F, R, kind, p0, p1, p2, p3, p4, p5)
            w = wdet[e * nq + q]
            for a in range(nn):
                f_elem[e * nn + a] -= w * (P * grad[g0 + a])
            if want_k != 0:
                # tangent along the 9 basis directions e_k ⊗ e_L, then dP(e_k ⊗ g_b) = Σ_L g_b[L] D_kL
                e0 = vec3(S(1.0), S(0.0), S(0.0))
                e1 = vec3(S(0.0), S(1.0), S(0.0))
                e2 = vec3(S(0.0), S(0.0), S(1.0))
                D00 = dstress(F, R, wp.outer(e0, e0), kind, p0, p1, p2, p3, p4, p5)
                D01 = dstress(F, R, wp.outer(e0, e1), kind, p0, p1, p2, p3, p4, p5)
                D02 = dstress(F, R, wp.outer(e0, e2), kind, p0, p1, p2, p3, p4, p5)
                D10 = dstress(F, R, wp.outer(e1, e0), kind, p0, p1, p2, p3, p4, p5)
                D11 = dstress(F, R, wp.outer(e1, e1), kind, p0, p1, p2, p3, p4, p5)
                D12 = dstress(F, R, wp.outer(e1, e2), kind, p0, p1, p2, p3, p4, p5)
                D20 = dstress(F, R, wp.outer(e2, e0), kind, p0, p1, p2, p3, p4, p5)
                D21 = dstress(F, R, wp.outer(e2, e1), kind, p0, p1, p2, p3, p4, p5)
                D22 = dstress(F, R, wp.outer(e2, e2), kind, p0, p1, p2, p3, p4, p5)
                # the tangent of a hyperelastic stress has major symmetry, ∂P_ij/∂F_kL = ∂P_kL/∂F_ij, so
                # K_ba = K_abᵀ: the blocks a ≤ b are computed and each also gives its transpose
                for b in range(nn):
                    gb = w * grad[g0 + b]
                    dP0 = gb[0] * D00 + gb[1] * D01 + gb[2] * D02
                    dP1 = gb[0] * D10 + gb[1] * D11 + gb[2] * D12
                    dP2 = gb[0] * D20 + gb[1] * D21 + gb[2] * D22
                    for a in range(b + 1):
                        ga = grad[g0 + a]
                        blk = wp.matrix_from_cols(dP0 * ga, dP1 * ga, dP2 * ga)
                        k_elem[(e * nn + a) * nn + b] += blk
                        if a != b:
                            k_elem[(e * nn + b) * nn + a] += wp.transpose(blk)
        jmin[e] = jm

    @wp.kernel
    def elastic_energy(
        x: wp.array(dtype=vec3),
        elem: wp.array2d(dtype=wp.int32),
        grad: wp.array(dtype=vec3),
        wdet: wp.array(dtype=S),
        mat: wp.array2d(dtype=S),
        out: wp.array(dtype=S),
    ):
        e = wp.tid()
        kind = int(mat[e, 0])
        kap = mat[e, 6]
        if kind == 2 and mat[e, 7] != S(0.0):
            kap = S(0.0)  # element-mean bulk energy: added by ElementSet.eval_energy
        total = S(0.0)
        for q in range(nq):
            g0 = (e * nq + q) * nn
            F = mat33()
            for a in range(nn):
                F += wp.outer(x[elem[e, a]], grad[g0 + a])
            total += wdet[e * nq + q] * energy(F, kind, mat[e, 1], mat[e, 2], mat[e, 3], mat[e, 4], mat[e, 5], kap)
        out[e] = total

    @wp.kernel
    def fibre_force_stiffness(
        x: wp.array(dtype=vec3),
        elem: wp.array2d(dtype=wp.int32),
        grad: wp.array(dtype=vec3),
        wdet: wp.array(dtype=S),
        fibre: wp.array(dtype=vec3),
        fibre_par: wp.array2d(dtype=S),
        act: wp.array(dtype=S),
        want_k: int,
        f_elem: wp.array(dtype=vec3),
        k_elem: wp.array(dtype=mat33),
    ):
        """Adds the fibre stress P = T(λ)/λ (F a0) ⊗ a0 of each element to f_elem / k_elem.

        fibre (m) unit reference directions (zero: no fibre); fibre_par (m, 4) = σ_max (Pa), passive
        P1 (fraction of σ_max), P2, λ*; act (m) activation in [0, 1].
        """
        e = wp.tid()
        a0 = fibre[e]
        if wp.length_sq(a0) == S(0.0):
            return
        smax = fibre_par[e, 0]
        for q in range(nq):
            g0 = (e * nq + q) * nn
            F = mat33()
            for a in range(nn):
                F += wp.outer(x[elem[e, a]], grad[g0 + a])
            fa = F * a0
            lam = wp.length(fa)
            T, dT = fibre_tension(lam, act[e], smax, fibre_par[e, 1], fibre_par[e, 2], fibre_par[e, 3])
            P = (T / lam) * wp.outer(fa, a0)
            w = wdet[e * nq + q]
            for a in range(nn):
                f_elem[e * nn + a] -= w * (P * grad[g0 + a])
            if want_k != 0:
                c1 = (dT / lam - T / (lam * lam)) / lam
                for b in range(nn):
                    gb = grad[g0 + b]
                    sb = wp.dot(a0, gb)
                    for a in range(nn):
                        sa = wp.dot(a0, grad[g0 + a])
                        # dP g_a along e_k ⊗ g_b, all k at once: c1 (fa·e_k) sb fa sa + T/λ sb sa e_k
                        blk = (c1 * sa * sb) * wp.outer(fa, fa) + (T / lam * sa * sb) * wp.identity(n=3, dtype=S)
                        k_elem[(e * nn + a) * nn + b] += w * blk

    return elastic_force_stiffness, elastic_energy, fibre_force_stiffness


def _make_volume_kernel(S, nn, nq):
    mat33 = wp.types.matrix((3, 3), S)
    vec3 = wp.types.vector(3, S)

    @wp.kernel
    def element_volume_gradient(
        x: wp.array(dtype=vec3),
        elem: wp.array2d(dtype=wp.int32),
        grad: wp.array(dtype=vec3),
        wdet: wp.array(dtype=S),
        vol: wp.array(dtype=S),
        dvol: wp.array(dtype=vec3),
    ):
        """Deformed element volume V_e = Σ_q w_q det(∂X/∂ξ) det F_q (m³) and its exact gradient
        ∂V_e/∂x_a = Σ_q w_q det(∂X/∂ξ) det F_q F_q⁻ᵀ ∂N_a/∂X (m², flat index e·nn + a): the rows of
        the hard-incompressibility constraints (ArtiSynth's ∫ H ∇N_a dv with one pressure, H = 1)."""
        e = wp.tid()
        v = S(0.0)
        for a in range(nn):
            dvol[e * nn + a] = vec3()
        for q in range(nq):
            g0 = (e * nq + q) * nn
            F = mat33()
            for a in range(nn):
                F += wp.outer(x[elem[e, a]], grad[g0 + a])
            J = wp.determinant(F)
            w = wdet[e * nq + q]
            v += w * J
            # J F⁻ᵀ = cofactor matrix of F (no division: stays finite for a degenerate F)
            f0 = vec3(F[0, 0], F[1, 0], F[2, 0])
            f1 = vec3(F[0, 1], F[1, 1], F[2, 1])
            f2 = vec3(F[0, 2], F[1, 2], F[2, 2])
            cof = wp.matrix_from_cols(wp.cross(f1, f2), wp.cross(f2, f0), wp.cross(f0, f1))
            for a in range(nn):
                dvol[e * nn + a] += w * (cof * grad[g0 + a])
        vol[e] = v

    @wp.kernel
    def element_mean_bulk_force_stiffness(
        x: wp.array(dtype=vec3),
        elem: wp.array2d(dtype=wp.int32),
        grad: wp.array(dtype=vec3),
        wdet: wp.array(dtype=S),
        mat: wp.array2d(dtype=S),
        vol: wp.array(dtype=S),
        dvol: wp.array(dtype=vec3),
        want_k: int,
        f_elem: wp.array(dtype=vec3),
        k_elem: wp.array(dtype=mat33),
    ):
        """Adds the element-mean (mixed, one pressure per element) bulk term of Mooney–Rivlin elements
        flagged ``mat[e, 7] != 0``: U_e = κ/2 V0 (V/V0 − 1)² with V = ``vol[e]`` and V0 = Σ_q wdet, i.e.
        the pressure p = κ (V/V0 − 1) (Pa) of ArtiSynth's soft ELEMENT incompressibility (its
        ``computePressuresAndRinv`` with one pressure value). Force f_a = −p ∂V/∂x_a (``dvol`` from
        :func:`element_volume_gradient` at the same x); stiffness κ/V0 ∂V/∂x_a ⊗ ∂V/∂x_b (ArtiSynth's
        Rinv term) + p ∂²V/∂x_a∂x_b, with ∂²V/∂x_a∂x_b = Σ_q w_q J (A Bᵀ − B Aᵀ), A = F⁻ᵀ ∂N_a/∂X,
        B = F⁻ᵀ ∂N_b/∂X (ArtiSynth's pressure stiffness)."""
        e = wp.tid()
        if int(mat[e, 0]) != 2 or mat[e, 7] == S(0.0):
            return
        kap = mat[e, 6]
        v0 = S(0.0)
        for q in range(nq):
            v0 += wdet[e * nq + q]
        p = kap * (vol[e] / v0 - S(1.0))
        for a in range(nn):
            f_elem[e * nn + a] -= p * dvol[e * nn + a]
        if want_k == 0:
            return
        for a in range(nn):
            for b in range(nn):
                k_elem[(e * nn + a) * nn + b] += (kap / v0) * wp.outer(dvol[e * nn + a], dvol[e * nn + b])
        for q in range(nq):
            g0 = (e * nq + q) * nn
            F = mat33()
            for a in range(nn):
                F += wp.outer(x[elem[e, a]], grad[g0 + a])
            J = wp.determinant(F)
            FiT = wp.transpose(wp.inverse(F))
            c = p * wdet[e * nq + q] * J
            for a in range(nn):
                A = FiT * grad[g0 + a]
                for b in range(nn):
                    B = FiT * grad[g0 + b]
                    k_elem[(e * nn + a) * nn + b] += c * (wp.outer(A, B) - wp.outer(B, A))

    return element_volume_gradient, element_mean_bulk_force_stiffness


#: kernels[(scalar, "tet"|"hex")] = (elastic_force_stiffness, elastic_energy, fibre_force_stiffness)
ELEMENT_KERNELS = {}
for _S, _name in ((wp.float32, "float32"), (wp.float64, "float64")):
    ELEMENT_KERNELS[(_name, "tet")] = _make_element_kernels(_S, 4, 1)
    ELEMENT_KERNELS[(_name, "hex")] = _make_element_kernels(_S, 8, 8)

#: VOLUME_KERNELS[(scalar, "tet"|"hex")] = element_volume_gradient; BULK_KERNELS[...] =
#: element_mean_bulk_force_stiffness (the element-mean bulk term, which needs V_e and ∂V_e/∂x)
VOLUME_KERNELS = {}
BULK_KERNELS = {}
for _S, _name in ((wp.float32, "float32"), (wp.float64, "float64")):
    for _kind, _nn, _nq in (("tet", 4, 1), ("hex", 8, 8)):
        VOLUME_KERNELS[(_name, _kind)], BULK_KERNELS[(_name, _kind)] = _make_volume_kernel(_S, _nn, _nq)


@wp.kernel
def nodal_gravity(mass: wp.array(dtype=float), g: wp.vec3, f: wp.array(dtype=wp.vec3)):
    """f_i = m_i g (N): gravity on lumped nodal masses (kg)."""
    i = wp.tid()
    f[i] = mass[i] * g


@wp.kernel
def scatter_element_forces(
    elem: wp.array2d(dtype=wp.int32), f_elem: wp.array(dtype=wp.vec3), nn: int, f: wp.array(dtype=wp.vec3)
):
    """f[node] += f_elem[e, a] over all element nodes (atomic scatter)."""
    e, a = wp.tid()
    wp.atomic_add(f, elem[e, a], f_elem[e * nn + a])


# ---- sparse matrix / preconditioned CG (device-side scalars, capture-friendly) ----


@wp.kernel
def csr_mv(
    indptr: wp.array(dtype=wp.int32), indices: wp.array(dtype=wp.int32), data: wp.array(dtype=float),
    x: wp.array(dtype=float), y: wp.array(dtype=float),
):
    """y = A x for a CSR matrix A (one row per thread)."""
    i = wp.tid()
    s = float(0.0)
    for k in range(indptr[i], indptr[i + 1]):
        s += data[k] * x[indices[k]]
    y[i] = s


@wp.kernel
def block_jacobi_apply(inv_blocks: wp.array(dtype=wp.mat33), r: wp.array(dtype=float), z: wp.array(dtype=float)):
    """z_i = D_i⁻¹ r_i with the inverted 3×3 diagonal blocks D_i of A (dofs 3i..3i+2)."""
    i = wp.tid()
    v = inv_blocks[i] * wp.vec3(r[3 * i], r[3 * i + 1], r[3 * i + 2])
    z[3 * i] = v[0]
    z[3 * i + 1] = v[1]
    z[3 * i + 2] = v[2]


@wp.kernel
def residual(b: wp.array(dtype=float), ax: wp.array(dtype=float), r: wp.array(dtype=float)):
    """r = b − A x."""
    i = wp.tid()
    r[i] = b[i] - ax[i]


@wp.kernel
def copy_scalar(src: wp.array(dtype=float), dst: wp.array(dtype=float)):
    i = wp.tid()
    dst[i] = src[i]


@wp.kernel
def dot_accumulate(
    a: wp.array(dtype=float), b: wp.array(dtype=float), out: wp.array(dtype=float), slot: int, n: int, stride: int
):
    """out[slot] += a·b: thread t sums a[i] b[i] for i = t, t + stride, … (coalesced), one atomic per thread."""
    t = wp.tid()
    s = float(0.0)
    for i in range(t, n, stride):
        s += a[i] * b[i]
    wp.atomic_add(out, slot, s)


@wp.kernel
def cg_update_xr(
    scal: wp.array(dtype=float), p: wp.array(dtype=float), ap: wp.array(dtype=float),
    x: wp.array(dtype=float), r: wp.array(dtype=float),
):
    """α = (r·z)/(p·Ap) from scal[0], scal[1]; x += α p; r −= α Ap."""
    i = wp.tid()
    den = scal[1]
    alpha = float(0.0)
    if den != 0.0:
        alpha = scal[0] / den
    x[i] = x[i] + alpha * p[i]
    r[i] = r[i] - alpha * ap[i]


@wp.kernel
def cg_update_p(scal: wp.array(dtype=float), z: wp.array(dtype=float), p: wp.array(dtype=float)):
    """β = (r·z)_new / (r·z)_old from scal[2], scal[0]; p = z + β p."""
    i = wp.tid()
    old = scal[0]
    beta = float(0.0)
    if old != 0.0:
        beta = scal[2] / old
    p[i] = z[i] + beta * p[i]


@wp.kernel
def cg_shift_scalars(scal: wp.array(dtype=float)):
    """Start the next iteration: scal[0] = new r·z, clear the accumulators; scal[3] += 1 (count)."""
    scal[0] = scal[2]
    scal[1] = 0.0
    scal[2] = 0.0
    scal[3] = scal[3] + 1.0


# ---- device-side assembly of the reduced system (FEM nodes, world-fixed attachments only) ----


@wp.kernel
def scatter_stiffness_csr(
    k_elem: wp.array(dtype=wp.mat33), trip_map: wp.array(dtype=wp.int32), coef: wp.array(dtype=float),
    nblk: int, data: wp.array(dtype=float),
):
    """data[trip_map[9t + 3i + j]] += coef[e] K_t[i, j] for every element block t (e = t // nblk);
    map entries < 0 (fixed dofs) are skipped."""
    t = wp.tid()
    K = k_elem[t]
    c = coef[t // nblk]
    for i in range(3):
        for j in range(3):
            idx = trip_map[9 * t + 3 * i + j]
            if idx >= 0:
                wp.atomic_add(data, idx, c * K[i, j])


@wp.kernel
def reduced_rhs(
    free_dofs: wp.array(dtype=wp.int32), mass: wp.array(dtype=float), u_n: wp.array(dtype=float),
    f_nodes: wp.array(dtype=wp.vec3), g: wp.vec3, h: float, rhs: wp.array(dtype=float),
):
    """rhs_r = m_d u_d + h (f_d + m_d g_d) for reduced dof r = free dof d (lumped mass, kg)."""
    r = wp.tid()
    d = free_dofs[r]
    fd = f_nodes[d // 3]
    rhs[r] = mass[d] * u_n[d] + h * (fd[d % 3] + mass[d] * g[d % 3])


@wp.kernel
def scatter_reduced(free_dofs: wp.array(dtype=wp.int32), ured: wp.array(dtype=float), u: wp.array(dtype=float)):
    """u[free_dofs[r]] = ured[r] (u zeroed before: fixed dofs stay 0)."""
    r = wp.tid()
    u[free_dofs[r]] = ured[r]


@wp.kernel
def diag_block_inverse(
    indptr: wp.array(dtype=wp.int32), indices: wp.array(dtype=wp.int32), data: wp.array(dtype=float),
    out: wp.array(dtype=wp.mat33),
):
    """Inverse of the 3×3 diagonal block i (rows/cols 3i..3i+2) of a CSR matrix."""
    i = wp.tid()
    B = wp.mat33()
    for a in range(3):
        row = 3 * i + a
        for k in range(indptr[row], indptr[row + 1]):
            c = indices[k]
            if c >= 3 * i and c < 3 * i + 3:
                B[a, c - 3 * i] = data[k]
    out[i] = wp.inverse(B)
