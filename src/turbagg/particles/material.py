"""Contact material parameters and the derived contact scales (physics.md 2.2).

One material for all particles (the paper's monodisperse runs); pair properties follow from the
two radii and masses. Two constructors:

* :meth:`Material.from_physical` - Young's modulus, Poisson ratio, surface energy gamma *per
  surface* (pull-off F_c = 3 pi gamma R, work of adhesion 2 gamma), friction mu_f, restitution e,
  critical rolling angle theta_crit.
* :meth:`Material.from_dimensionless` - elasticity and adhesion numbers El = E/(rho_p U^2) (E the
  effective modulus of the paper's eq. 25) and Ad = 2 gamma/(rho_p U^2 d) with their velocity
  scale U, particle density and radius.

Units: any consistent set; the code uses the paper's dimensionless units.
"""
import math
from dataclasses import dataclass

import numpy as np

from .contact.normal import SIXTH_ROOT

# Capture: an undamped JKR collision dissipates 0.9355 F_c delta_c (physics.md 2.2).
JKR_LOSS = 0.9355
# Hertz contact duration t = HERTZ_T (m_eff^2 / (R E^2 v))^(1/5) for F = (4/3) E R^1/2 delta^3/2
# (Johnson 1985, eq. 11.24: 2.94 (15 m/(16 E R^1/2))^(2/5) v^(-1/5)).
HERTZ_T = 2.94 * (15.0 / 16.0) ** 0.4
MIN_SUBSTEPS = 20


@dataclass(frozen=True)
class Material:
    """Contact parameters of one particle material (all fields are per particle, not effective).

    young_modulus  E_p;  poisson sigma_p;  surface_energy gamma per surface;  friction mu_f;
    restitution e (Tsuji damping target);  rolling_angle_crit theta_crit (rad).
    """

    young_modulus: float
    poisson: float = 0.3
    surface_energy: float = 0.0
    friction: float = 0.3
    restitution: float = 0.0
    rolling_angle_crit: float = 0.01

    def __post_init__(self):
        checks = {
            "young_modulus": self.young_modulus > 0,
            "poisson": -1.0 < self.poisson < 0.5,
            "surface_energy": self.surface_energy >= 0,
            "friction": self.friction >= 0,
            "restitution": 0.0 <= self.restitution <= 1.0,
            "rolling_angle_crit": self.rolling_angle_crit >= 0,
        }
        for name, ok in checks.items():
            v = getattr(self, name)
            if not (ok and math.isfinite(v)):
                raise ValueError(f"Material.{name} = {v!r} is out of range")

    @classmethod
    def from_physical(cls, young_modulus, poisson=0.3, surface_energy=0.0, friction=0.3,
                      restitution=0.0, rolling_angle_crit=0.01):
        """From the particle Young's modulus E_p and the other physical constants."""
        return cls(float(young_modulus), float(poisson), float(surface_energy), float(friction),
                   float(restitution), float(rolling_angle_crit))

    @classmethod
    def from_dimensionless(cls, el, ad, velocity_scale, density, radius, poisson=0.3,
                           friction=0.3, restitution=0.0, rolling_angle_crit=0.01):
        """From El = E/(rho_p U^2) and Ad = 2 gamma/(rho_p U^2 d), d = 2 radius (physics.md 0).

        E is the *effective* modulus of an identical pair, E = E_p / (2 (1 - sigma^2)).
        """
        q = density * velocity_scale ** 2
        e_eff = el * q
        gamma = 0.5 * ad * q * 2.0 * radius
        return cls(2.0 * (1.0 - poisson ** 2) * e_eff, float(poisson), gamma, float(friction),
                   float(restitution), float(rolling_angle_crit))

    @property
    def shear_modulus(self):
        """G_p = E_p / (2 (1 + sigma_p))."""
        return self.young_modulus / (2.0 * (1.0 + self.poisson))

    @property
    def e_eff(self):
        """Effective modulus of a pair of this material: 1/E = 2 (1 - sigma^2)/E_p."""
        return self.young_modulus / (2.0 * (1.0 - self.poisson ** 2))

    @property
    def g_eff(self):
        """Effective shear modulus: 1/G = 2 (2 - sigma)/G_p."""
        return self.shear_modulus / (2.0 * (2.0 - self.poisson))


def effective_radius(r_i, r_j):
    """1/R = 1/r_i + 1/r_j."""
    return r_i * r_j / (r_i + r_j)


def effective_mass(m_i, m_j):
    """m_eff = m_i m_j / (m_i + m_j)."""
    return m_i * m_j / (m_i + m_j)


def effective_modulus(e_i, sigma_i, e_j, sigma_j):
    """1/E = (1 - sigma_i^2)/E_i + (1 - sigma_j^2)/E_j."""
    return 1.0 / ((1.0 - sigma_i ** 2) / e_i + (1.0 - sigma_j ** 2) / e_j)


def effective_shear_modulus(e_i, sigma_i, e_j, sigma_j):
    """1/G = (2 - sigma_i)/G_i + (2 - sigma_j)/G_j, G = E/(2 (1 + sigma))."""
    g_i = e_i / (2.0 * (1.0 + sigma_i))
    g_j = e_j / (2.0 * (1.0 + sigma_j))
    return 1.0 / ((2.0 - sigma_i) / g_i + (2.0 - sigma_j) / g_j)


@dataclass(frozen=True)
class ContactScales:
    """Derived numbers of one pair (physics.md 2.2). Lengths, forces, times in input units."""

    r_eff: float
    m_eff: float
    e_eff: float
    g_eff: float
    f_c: float
    a0: float
    delta_c: float
    a0_over_r: float
    delta_c_over_r: float
    v_capture: float
    t_oscillation: float

    def t_hertz(self, v_impact):
        """Hertz collision duration at impact speed v (with the actual effective modulus):
        t = 2.87 (m_eff^2 / (R E^2 v))^(1/5)."""
        return HERTZ_T * (self.m_eff ** 2 / (self.r_eff * self.e_eff ** 2 * v_impact)) ** 0.2

    def t_contact(self, v_impact):
        """Shortest resolved time of the contact: the Hertz duration at ``v_impact``; for an
        adhesive contact also the half-period pi (m_eff/k_eq)^(1/2) of small oscillations about
        the JKR equilibrium, k_eq = dF/ddelta at a = a0 = (9/(5 6^(1/3))) F_c/delta_c."""
        t = self.t_hertz(v_impact)
        if self.t_oscillation > 0.0:
            t = min(t, self.t_oscillation)
        return t


def contact_scales(material, r_i, r_j, m_i, m_j):
    """ContactScales for a pair of radii r_i, r_j and masses m_i, m_j of ``material``."""
    r = effective_radius(r_i, r_j)
    m = effective_mass(m_i, m_j)
    e = material.e_eff
    gamma = material.surface_energy
    if gamma > 0:
        f_c = 3.0 * math.pi * gamma * r
        a0 = (9.0 * math.pi * gamma * r * r / e) ** (1.0 / 3.0)
        delta_c = a0 * a0 / (2.0 * SIXTH_ROOT * r)
        v_c = math.sqrt(2.0 * JKR_LOSS * f_c * delta_c / m)
        k_eq = 9.0 / (5.0 * SIXTH_ROOT) * f_c / delta_c
        t_osc = math.pi * math.sqrt(m / k_eq)
    else:
        f_c = a0 = delta_c = v_c = t_osc = 0.0
    r_min = min(r_i, r_j)
    return ContactScales(r, m, e, material.g_eff, f_c, a0, delta_c, a0 / r_min, delta_c / r_min,
                         v_c, t_osc)


def stiffest_pair_scales(material, radius, density):
    """Scales of the stiffest pair: the two smallest particles (largest a0/r, shortest contact
    time for one material); also reports the largest delta_c (the biggest pair) via
    :func:`largest_separation_distance`."""
    radius = np.asarray(radius, float)
    density = np.asarray(density, float)
    mass = (4.0 / 3.0) * math.pi * density * radius ** 3
    k = int(np.argmin(mass))
    return contact_scales(material, radius[k], radius[k], mass[k], mass[k])


def largest_separation_distance(material, radius):
    """Largest JKR separation gap delta_c over pairs (grows with R): the biggest pair."""
    r = float(np.max(radius))
    m = 1.0  # delta_c does not depend on mass
    return contact_scales(material, r, r, m, m).delta_c


def check_collision_step(dt_c, scales, v_impact, min_substeps=MIN_SUBSTEPS):
    """Raise ValueError unless dt_c resolves the contact: t_contact(v_impact) / dt_c >=
    ``min_substeps`` (default 20; physics.md 2.2: about 100 at E = 1e6 with dt_c = 1.25e-5, about
    20 at E = 1e7, the practical limit). Returns the number of sub-steps per contact."""
    if not (dt_c > 0 and math.isfinite(dt_c)):
        raise ValueError(f"collision time step must be positive and finite, got {dt_c}")
    t = scales.t_contact(v_impact)
    n = t / dt_c
    if n < min_substeps:
        raise ValueError(
            f"collision step dt_c = {dt_c:.3g} does not resolve the contact: contact time "
            f"{t:.3g} (Hertz at v = {v_impact:.3g}, JKR oscillation {scales.t_oscillation:.3g}) "
            f"gives {n:.1f} sub-steps < {min_substeps}; reduce dt_c below {t / min_substeps:.3g}")
    return n
