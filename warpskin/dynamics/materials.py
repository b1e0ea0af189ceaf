"""FEM materials. Each is a small value object that packs itself into one row of the per-element
material table used by the kernels (``[kind, p0..p6]``, see :mod:`warpskin.kernels.fem`).

All moduli in Pa. Energies per unit reference volume (J/m³):

* :class:`LinearMaterial`: W = μ ε:ε + λ/2 tr(ε)², ε = sym(F) − I (small strain; not rotation invariant).
* :class:`CorotatedLinearMaterial`: W = μ‖F − R‖² + λ/2 tr(S − I)², F = RS (polar); exact tangent.
* :class:`MooneyRivlinMaterial`: W = C10(Ī1−3) + C01(Ī2−3) + C20(Ī1−3)² + C11(Ī1−3)(Ī2−3) + C02(Ī2−3)²
  + κ/2 (J − 1)², with the isochoric invariants Ī1 = J^(−2/3) I1, Ī2 = J^(−4/3) I2; with
  ``bulk="element"`` the bulk term is κ/2 V0 (V/V0 − 1)² per element instead (ArtiSynth's default for hexes).
* :class:`NeoHookeanMaterial`: the Mooney–Rivlin form with C10 = μ/2 only (isochoric neo-Hookean + bulk).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError


def lame_from_young(E: float, nu: float) -> tuple[float, float]:
    """(μ, λ) in Pa from Young's modulus E (Pa) and Poisson's ratio ν."""
    if not (np.isfinite(E) and E > 0):
        raise InputError(f"Young's modulus E must be finite and > 0 Pa, got {E}")
    if not (np.isfinite(nu) and -1.0 < nu < 0.5):
        raise InputError(f"Poisson's ratio nu must be in (-1, 0.5), got {nu}")
    return E / (2 * (1 + nu)), E * nu / ((1 + nu) * (1 - 2 * nu))


@dataclass(frozen=True)
class LinearMaterial:
    E: float
    nu: float
    kind = 0

    def row(self) -> np.ndarray:
        mu, lam = lame_from_young(self.E, self.nu)
        return np.array([self.kind, mu, lam, 0, 0, 0, 0, 0], dtype=np.float64)


@dataclass(frozen=True)
class CorotatedLinearMaterial(LinearMaterial):
    kind = 1


@dataclass(frozen=True)
class MooneyRivlinMaterial:
    C10: float
    C01: float = 0.0
    C20: float = 0.0
    C11: float = 0.0
    C02: float = 0.0
    kappa: float = 0.0
    #: where the bulk term is evaluated: "gauss" κ/2 (J − 1)² at every quadrature point, or "element"
    #: κ/2 V0 (V/V0 − 1)² once per element on its mean dilatation (one pressure p = κ (V/V0 − 1) per
    #: element: ArtiSynth's soft incompressibility, method ELEMENT, which its AUTO picks for hexes)
    bulk: str = "gauss"
    kind = 2

    def __post_init__(self):
        if not np.isfinite([self.C10, self.C01, self.C20, self.C11, self.C02, self.kappa]).all():
            raise InputError(f"Mooney-Rivlin parameters must be finite (got {self})")
        if self.kappa < 0 or self.C10 + self.C01 <= 0:
            raise InputError(f"Mooney-Rivlin needs C10 + C01 > 0 and kappa >= 0 (got {self})")
        if self.bulk not in ("gauss", "element"):
            raise InputError(f"Mooney-Rivlin bulk must be 'gauss' (per quadrature point) or 'element' (mean "
                             f"dilatation, ArtiSynth's soft ELEMENT incompressibility), got {self.bulk!r}")

    def row(self) -> np.ndarray:
        return np.array([self.kind, self.C10, self.C01, self.C20, self.C11, self.C02, self.kappa,
                         1.0 if self.bulk == "element" else 0.0], dtype=np.float64)


def NeoHookeanMaterial(mu: float, kappa: float) -> MooneyRivlinMaterial:
    """Isochoric neo-Hookean W = μ/2 (Ī1 − 3) + κ/2 (J − 1)² (μ, κ in Pa)."""
    if mu <= 0:
        raise InputError(f"neo-Hookean shear modulus mu must be > 0 Pa, got {mu}")
    return MooneyRivlinMaterial(C10=0.5 * mu, kappa=kappa)


def material_row(material) -> np.ndarray:
    if not hasattr(material, "row"):
        raise InputError(f"not a warpskin FEM material: {material!r}")
    row = np.asarray(material.row(), dtype=np.float64)
    if not np.isfinite(row).all():
        raise InputError(f"FEM material {material!r} has a non-finite parameter")
    if row[0] == 2 and row[6] < 0:
        raise InputError(f"FEM material {material!r}: kappa must be >= 0 Pa")
    return row


def small_strain_moduli(material) -> tuple[float, float]:
    """(shear μ, bulk-like λ) of a material at zero strain, for time-step / preconditioner estimates."""
    r = material.row()
    if r[0] == 2:
        mu = 2 * (r[1] + r[2])
        return mu, r[6]
    return r[1], r[2]
