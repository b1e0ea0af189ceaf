"""A float64 NumPy implementation of the time-domain tube step, written separately from the kernel.

It is the reference for the Warp kernel in the tests and the benchmark: the same scheme (see
:mod:`.synth`), vectorised over the cells, one Python iteration per sub-step. Inlet flow is
prescribed (no glottis). Areas are constant over a call.
"""

from __future__ import annotations

import numpy as np

from .synth import resample_areas, substeps_for
from .tube import TubeParams


def run_tube_numpy(
    areas, length: float, source, *, fs: float = 44100.0, n_cells: int = 40, params: TubeParams = TubeParams(), cfl=0.95
):
    """Lip flow (n,) m³/s of a static tract driven by an inlet flow ``source`` (n,) m³/s per sample."""
    a = np.maximum(resample_areas(np.asarray(areas, float), n_cells), params.min_area)
    m = n_cells
    sub = substeps_for(length, m, fs, params.c, cfl)
    dt = 1.0 / (fs * sub)
    h = length / m
    rho, c = params.rho, params.c
    rc2 = rho * c * c
    lc = params.loss_coefficient(2 * np.pi * params.loss_frequency) if params.losses != "none" else 0.0
    r_len = lc / a**1.5  # resistance per length of each cell
    # interior faces 1..M-1: two half cells
    mf = 0.5 * rho * h * (1 / a[:-1] + 1 / a[1:])
    rf = 0.5 * h * (r_len[:-1] + r_len[1:])
    alpha = mf / (mf + dt * rf)
    beta = dt / (mf + dt * rf)
    # lip face: half cell + radiation
    me = 0.5 * rho * h / a[-1]
    re = 0.5 * h * r_len[-1]
    if params.radiation:
        lr = 8 * rho / (3 * np.pi * np.sqrt(np.pi * a[-1]))
        rr = 128 * rho * c / (9 * np.pi**2 * a[-1])
        g = rr / (1 + rr * dt / lr)
        gl = dt * g / lr
    else:
        g = gl = 0.0
    ae, be = me / (me + dt * (re + g)), dt / (me + dt * (re + g))
    wa = 1 / (1 + dt * params.wall_damping / params.wall_mass)
    wb = wa * dt / params.wall_mass
    circ = 2 * np.sqrt(np.pi * a)
    p = np.zeros(m)
    u = np.zeros(m + 1)
    w = np.zeros(m)
    y = np.zeros(m)
    ul = 0.0
    src = np.asarray(source, dtype=np.float64)
    out = np.empty(len(src))
    k1 = rc2 * dt / h
    for n, s_in in enumerate(src):
        for _ in range(sub):
            u[0] = s_in
            u_lip = ae * u[m] + be * (p[m - 1] + g * ul)
            ul = ul + gl * (u_lip - ul)
            u[1:m] = alpha * u[1:m] + beta * (p[:-1] - p[1:])
            u[m] = u_lip
            if params.walls:
                w = wa * w + wb * (p - params.wall_stiffness * y)
                y = y + dt * w
            p = p + k1 * (u[:-1] - u[1:] - h * circ * w) / a
        out[n] = u[m]
    return out
