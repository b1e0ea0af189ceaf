"""SPH smoothing kernels W(r) and their gradients, in support-radius form (r, H in m): ``kind`` 0 =
cubic spline (Monaghan; W = 8/(πH³)·{6q³−6q²+1, 2(1−q)³}), 1 = Wendland C2
(W = 21/(2πH³)·(1−q)⁴(1+4q)), q = r/H."""

import warp as wp

PI = wp.constant(3.14159265358979)


# --------------------------------------------------------------------------------------------------
# smoothing kernels
# --------------------------------------------------------------------------------------------------
@wp.func
def kernel_w(r: float, H: float, kind: int):
    """Kernel value W(r) (1/m³) for support radius H (m)."""
    q = r / H
    if q >= 1.0:
        return 0.0
    if kind == 1:
        a = 1.0 - q
        return 21.0 / (2.0 * PI * H * H * H) * a * a * a * a * (1.0 + 4.0 * q)
    k = 8.0 / (PI * H * H * H)
    if q <= 0.5:
        return k * (6.0 * q * q * q - 6.0 * q * q + 1.0)
    b = 1.0 - q
    return k * 2.0 * b * b * b


@wp.func
def kernel_dw(r: float, H: float, kind: int):
    """Radial derivative dW/dr (1/m⁴) for support radius H (m); ≤ 0."""
    q = r / H
    if q >= 1.0:
        return 0.0
    if kind == 1:
        a = 1.0 - q
        return 21.0 / (2.0 * PI * H * H * H) * (-20.0 * q * a * a * a) / H
    k = 8.0 / (PI * H * H * H)
    if q <= 0.5:
        return k * (18.0 * q * q - 12.0 * q) / H
    b = 1.0 - q
    return k * (-6.0 * b * b) / H


@wp.func
def kernel_grad(d: wp.vec3, r: float, H: float, kind: int):
    """∇_i W(|d|) with d = x_i − x_j, r = |d| (1/m⁴)."""
    if r < 1.0e-12 * H:
        return wp.vec3(0.0)
    return d * (kernel_dw(r, H, kind) / r)
