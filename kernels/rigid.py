"""Rigid-body and point-to-point kernels: axial springs, Hill-type muscles and body gravity.

Tension laws return, per element, the tension T (N, positive pulls the ends together), its derivative
with respect to length dT/dl (N/m) and the damping coefficient along the line c (N s/m).
"""

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.kernel
def spring_tension(
    xa: wp.array(dtype=wp.vec3d), xb: wp.array(dtype=wp.vec3d), stiffness: wp.array(dtype=wp.float64),
    rest: wp.array(dtype=wp.float64), damping: wp.array(dtype=wp.float64),
    tension: wp.array(dtype=wp.float64), dtension: wp.array(dtype=wp.float64), cdamp: wp.array(dtype=wp.float64),
):
    """Linear axial spring: T = k (l − l0); dT/dl = k; damping c (handled implicitly by the solver)."""
    i = wp.tid()
    l = wp.length(xb[i] - xa[i])
    tension[i] = stiffness[i] * (l - rest[i])
    dtension[i] = stiffness[i]
    cdamp[i] = damping[i]


@wp.kernel
def hill_muscle_tension(
    xa: wp.array(dtype=wp.vec3d), xb: wp.array(dtype=wp.vec3d), fmax: wp.array(dtype=wp.float64),
    lopt: wp.array(dtype=wp.float64), damping: wp.array(dtype=wp.float64), act: wp.array(dtype=wp.float64),
    law: wp.array(dtype=wp.int32), tension: wp.array(dtype=wp.float64), dtension: wp.array(dtype=wp.float64), cdamp: wp.array(dtype=wp.float64),
):
    """Hill-type muscle: T = F_max (a f_L(l̃) + f_P(l̃)), l̃ = l / l_opt, with the Gaussian active
    force–length f_L = exp(−((l̃−1)/0.45)²) and the exponential passive f_P = (exp(4(l̃−1)/0.6) − 1)/(e⁴ − 1)
    for l̃ > 1 (0 otherwise). Activation a clamped to [0, 1]. ``law`` 1: constant-force muscle
    T = F_max a (ArtiSynth's ConstantAxialMuscle, no length dependence)."""
    i = wp.tid()
    l = wp.length(xb[i] - xa[i])
    if law[i] == 1:
        tension[i] = fmax[i] * wp.clamp(act[i], wp.float64(0.0), wp.float64(1.0))
        dtension[i] = wp.float64(0.0)
        cdamp[i] = damping[i]
        return
    lt = l / lopt[i]
    a = wp.clamp(act[i], wp.float64(0.0), wp.float64(1.0))
    w = wp.float64(0.45)
    u = (lt - wp.float64(1.0)) / w
    fl = wp.exp(-u * u)
    dfl = wp.float64(-2.0) * u / w * fl
    fp = wp.float64(0.0)
    dfp = wp.float64(0.0)
    if lt > wp.float64(1.0):
        k = wp.float64(4.0) / wp.float64(0.6)
        den = wp.exp(wp.float64(4.0)) - wp.float64(1.0)
        fp = (wp.exp(k * (lt - wp.float64(1.0))) - wp.float64(1.0)) / den
        dfp = k * wp.exp(k * (lt - wp.float64(1.0))) / den
    tension[i] = fmax[i] * (a * fl + fp)
    dtension[i] = fmax[i] * (a * dfl + dfp) / lopt[i]
    cdamp[i] = damping[i]


@wp.kernel
def body_gravity_wrench(mass: wp.array(dtype=wp.float64), g: wp.vec3d, f: wp.array(dtype=wp.vec3d)):
    """Gravity force m g (N) at each body's centre of mass (the frame origin): no torque."""
    i = wp.tid()
    f[i] = mass[i] * g
