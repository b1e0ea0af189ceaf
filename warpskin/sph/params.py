"""Physical and numerical parameters of an SPH liquid, and the time-step limits they imply."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError

#: kernel names → the integer ``kind`` the Warp kernels take
KERNELS = {"cubic": 0, "wendland": 1}

#: dynamic viscosities (Pa·s) of the liquids the swallowing literature uses (NDD 2002 classes)
LIQUIDS = {"water": 1.0e-3, "thin": 1.0e-3, "nectar": 0.15, "honey": 1.0}


def kernel_values(r, H: float, kernel: str = "cubic"):
    """Float64 NumPy twin of the Warp kernel W(r) (1/m³), support radius H (m)."""
    q = np.asarray(r, dtype=np.float64) / H
    if kernel == "wendland":
        a = np.clip(1.0 - q, 0.0, None)
        return 21.0 / (2.0 * math.pi * H**3) * a**4 * (1.0 + 4.0 * q)
    k = 8.0 / (math.pi * H**3)
    b = np.clip(1.0 - q, 0.0, None)
    return np.where(q <= 0.5, k * (6.0 * q**3 - 6.0 * q**2 + 1.0), k * 2.0 * b**3)


def lattice_kernel_sum(dx: float, H: float, kernel: str = "cubic") -> float:
    """Σ_j W(x_0 − x_j) (1/m³) over an infinite cubic lattice of spacing dx (m), origin included."""
    n = int(math.ceil(H / dx)) + 1
    g = np.arange(-n, n + 1) * dx
    X, Y, Z = np.meshgrid(g, g, g, indexing="ij")
    r = np.sqrt(X**2 + Y**2 + Z**2)
    return float(kernel_values(r[r < H], H, kernel).sum())


def wall_density_scale(dx: float, H: float, kernel: str = "cubic") -> float:
    """Factor γ for the boundary masses ψ_b = γ ρ0 / Σ_k W_bk (dimensionless).

    With γ = 1 (Akinci 2012) a fluid particle one spacing dx from a flat, densely sampled wall sees
    ≈ 1.06 ρ0 (a single boundary layer stands for the whole wall half-space); γ is chosen so that a
    cubic fluid lattice whose first layer is dx from the wall has exactly ρ0 there: γ = (density the
    missing half-lattice would give) / (density of the wall layer at distance dx). It does not
    depend on the wall sampling (≈ 0.70 for the cubic spline, ≈ 0.72 for Wendland at H = 2dx)."""
    s = 0.25 * dx
    n = int(math.ceil(H / s)) + 1
    g = np.arange(-n, n + 1) * s
    X, Y = np.meshgrid(g, g, indexing="ij")
    wall_self = kernel_values(np.sqrt(X**2 + Y**2), H, kernel).sum()
    wall_at_dx = kernel_values(np.sqrt(X**2 + Y**2 + dx**2), H, kernel).sum()
    m = int(math.ceil(H / dx)) + 1
    gf = np.arange(-m, m + 1) * dx
    A, B, C = np.meshgrid(gf, gf, np.arange(-m, 1) * dx, indexing="ij")
    missing = kernel_values(np.sqrt(A**2 + B**2 + (C - dx) ** 2), H, kernel).sum() / lattice_kernel_sum(dx, H, kernel)
    return float(missing / (wall_at_dx / wall_self))


@dataclass
class FluidParams:
    """An SPH liquid.

    dx: particle spacing (m). rho0: rest density (kg/m³). viscosity: dynamic viscosity μ (Pa·s).
    max_speed: the expected largest flow speed (m/s), which sets the speed of sound
    c0 = 10·max_speed unless ``sound_speed`` (m/s) is given (density fluctuations ≈ (U/c0)² ≈ 1 %).
    gamma: Tait exponent. support: kernel support radius H in units of dx (2 → ≈33 neighbours).
    kernel: "cubic" or "wendland". xsph: XSPH coefficient ε (0 = off). gravity: (3,) m/s².
    cfl: acoustic Courant number, dt ≤ cfl·h/(c0 + U) with h = H/2. clamp_pressure: no negative
    pressure (free surfaces). wall_viscosity: dynamic viscosity used between fluid and walls (Pa·s);
    None = the liquid's own (no-slip), 0 = free slip.
    """

    dx: float
    rho0: float = 1000.0
    viscosity: float = 1.0e-3
    max_speed: float = 1.0
    sound_speed: float | None = None
    gamma: float = 7.0
    support: float = 2.0
    kernel: str = "cubic"
    xsph: float = 0.0
    gravity: tuple = (0.0, -9.81, 0.0)
    cfl: float = 0.25
    clamp_pressure: bool = True
    wall_viscosity: float | None = None

    def __post_init__(self):
        for name in ("dx", "rho0", "max_speed", "gamma", "support", "cfl"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(f"FluidParams.{name} must be a positive number (got {v!r})")
        if not (math.isfinite(self.viscosity) and self.viscosity >= 0):
            raise InputError(f"FluidParams.viscosity must be ≥ 0 Pa·s (got {self.viscosity!r})")
        if self.sound_speed is not None and not (self.sound_speed > 0):
            raise InputError(f"FluidParams.sound_speed must be positive (got {self.sound_speed!r})")
        if self.kernel not in KERNELS:
            raise InputError(f"FluidParams.kernel must be one of {sorted(KERNELS)} (got {self.kernel!r})")
        if self.support < 1.0:
            raise InputError(f"FluidParams.support must be ≥ 1 particle spacing (got {self.support})")
        if not 0.0 <= self.xsph <= 1.0:
            raise InputError(f"FluidParams.xsph must be in [0, 1] (got {self.xsph})")
        g = np.asarray(self.gravity, dtype=np.float64)
        if g.shape != (3,) or not np.isfinite(g).all():
            raise InputError(f"FluidParams.gravity must be 3 finite numbers (got {self.gravity!r})")
        if self.wall_viscosity is not None and not self.wall_viscosity >= 0:
            raise InputError(f"FluidParams.wall_viscosity must be ≥ 0 (got {self.wall_viscosity!r})")

    # ----- derived quantities ---------------------------------------------------------------------
    @property
    def H(self) -> float:
        """Kernel support radius (m)."""
        return self.support * self.dx

    @property
    def h(self) -> float:
        """Smoothing length h = H/2 (m), the length in the time-step limits."""
        return 0.5 * self.H

    @property
    def c0(self) -> float:
        """Speed of sound (m/s)."""
        return float(self.sound_speed) if self.sound_speed is not None else 10.0 * self.max_speed

    @property
    def stiffness(self) -> float:
        """Tait stiffness B = c0²ρ0/γ (Pa)."""
        return self.c0**2 * self.rho0 / self.gamma

    @property
    def kind(self) -> int:
        return KERNELS[self.kernel]

    @property
    def mass(self) -> float:
        """Particle mass (kg): the mass for which a cubic lattice of spacing dx has SPH density ρ0.

        (It differs from ρ0·dx³ by the lattice-sum error of the kernel, ≈ 1–3 %; seeding at ρ0 avoids
        a start-up pressure jolt.)"""
        return self.rho0 / lattice_kernel_sum(self.dx, self.H, self.kernel)

    @property
    def wall_scale(self) -> float:
        """Boundary mass factor γ (see :func:`wall_density_scale`)."""
        if not hasattr(self, "_wall_scale"):
            self._wall_scale = wall_density_scale(self.dx, self.H, self.kernel)
        return self._wall_scale

    @property
    def wall_kappa(self) -> float:
        """Boundary pressure-force factor κ = 1: Akinci et al.'s term −Σ_b ψ_b (p_i/ρ_i²) ∇W_ib, the
        gradient of the same energy as the density sum, so fluid + walls conserve energy. (Mirroring
        the pressure, κ = 2, balances a uniform pressure beside a flat wall but is not variational:
        a compressed liquid at rest in a closed box gained kinetic energy until it blew up.)"""
        return 1.0

    @property
    def mu_wall(self) -> float:
        return self.viscosity if self.wall_viscosity is None else float(self.wall_viscosity)

    def dt_limit(self, speed: float = 0.0, *, incompressible: bool = False) -> float:
        """Largest stable time step (s) for particle/wall speeds up to ``speed`` (m/s).

        Weakly compressible: min of cfl·h/(c0 + U) (cfl = 0.25 is Morris et al. 1997's), 0.125·h²/ν
        and 0.25·√(h/|g|). Incompressible (DFSPH): the acoustic term is replaced by 0.2·dx/U
        (SPlisHSPlasH's 0.4·cfl·2r with cfl = 0.5)."""
        h = self.h
        if incompressible:
            dt = 0.2 * self.dx / speed if speed > 0 else math.inf
        else:
            dt = self.cfl * h / (self.c0 + max(speed, 0.0))
        nu = self.viscosity / self.rho0
        if nu > 0:
            dt = min(dt, 0.125 * h * h / nu)
        g = float(np.linalg.norm(self.gravity))
        if g > 0:
            dt = min(dt, 0.25 * math.sqrt(h / g))
        return dt
