"""The options of the coupled stepper (:class:`turbagg.coupling.stepper.CoupledStepper`), one
record, checked when made. The config's ``[coupling]`` and ``[time]`` sections map onto it
(:func:`turbagg.run.coupled.coupling_settings`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from turbagg.particles.handover import HANDOVER

from .interpolation import get_scheme
from .spreading import get_kernel

__all__ = ["CouplingSettings", "MODES", "PHI_UPDATE", "SUBSTEPPING", "MARGIN_SAFETY"]

MODES = ("one-way", "two-way")
#: When the local volume fraction phi of the crowding factor is recomputed (key =
#: ``coupling.phi_update``; module docstring, step 2).
PHI_UPDATE = {
    "particle_step": "at every particle step, with the fluid forces",
    "fluid_step": "once per fluid step, at its start, then held (like the frozen fluid field)",
}
#: Which particles take collision sub-steps (numerics as data; key = ``substepping``).
SUBSTEPPING = {
    "adaptive": "contacts, pairs whose gap could close within dt_p, and their clusters (MTS)",
    "all": "every particle, every particle step (uniform dt_c; the reference for MTS)",
}
#: Default safety factor c_s on the kinematic closing distance (see .mts).
MARGIN_SAFETY = 2.0


def _positive_int(value, name):
    if isinstance(value, bool) or int(value) != value or int(value) < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class CouplingSettings:
    """How the fluid and the particles are coupled and stepped.

    mode : ``"one-way"`` or ``"two-way"`` (config ``coupling.mode``).
    particle_substeps, collision_substeps : n_p and n_c (config ``time.*``).
    interpolation : scheme of :mod:`.interpolation` (``"lagrange4"``, ``"trilinear"``).
    kernel : spreading kernel of :mod:`.spreading` (``"roma"``, ``"uniform"``; two-way only).
    lift : Saffman and Magnus lift on.   drag_crowding : Di Felice crowding factor on.
    phi_radius_factor : R_phi / r_p of the local volume fraction (:mod:`.volume_fraction`).
    phi_update : key of :data:`PHI_UPDATE` (config ``coupling.phi_update``).
    rho_f : fluid density (mu = rho_f nu; the solver's equations are per unit mass).
    substepping : key of :data:`SUBSTEPPING`; ``"all"`` is the uniform-dt_c reference.
    margin_safety : the factor c_s of the closing criterion (.mts); below 1 contacts between
        free particles can be missed (kept for tests that show the criterion matters).
    handover : key of ``turbagg.particles.handover.HANDOVER``: ``"join"`` (exact, the
        default) or ``"count"`` (the scheme before the exact hand-over, which only counts the
        pairs it evaluates against a frozen partner; for measurements and tests).
    """

    mode: str
    particle_substeps: int = 10
    collision_substeps: int = 40
    interpolation: str = "lagrange4"
    kernel: str = "roma"
    lift: bool = True
    drag_crowding: bool = True
    phi_radius_factor: float = 4.0
    rho_f: float = 1.0
    substepping: str = "adaptive"
    margin_safety: float = MARGIN_SAFETY
    phi_update: str = "particle_step"
    handover: str = "join"

    def __post_init__(self):
        if self.mode not in MODES:
            raise ValueError(f"coupling mode must be one of {MODES}, got {self.mode!r}")
        if self.phi_update not in PHI_UPDATE:
            raise ValueError(f"phi_update must be one of {sorted(PHI_UPDATE)}, got {self.phi_update!r}")
        if self.substepping not in SUBSTEPPING:
            raise ValueError(f"substepping must be one of {sorted(SUBSTEPPING)}, got {self.substepping!r}")
        if self.handover not in HANDOVER:
            raise ValueError(f"handover must be one of {sorted(HANDOVER)}, got {self.handover!r}")
        _positive_int(self.particle_substeps, "particle_substeps")
        _positive_int(self.collision_substeps, "collision_substeps")
        get_scheme(self.interpolation)
        get_kernel(self.kernel)
        if not (self.rho_f > 0.0 and math.isfinite(self.rho_f)):
            raise ValueError(f"rho_f must be finite and > 0, got {self.rho_f}")
        if not (self.margin_safety >= 0.0 and math.isfinite(self.margin_safety)):
            raise ValueError(f"margin_safety must be finite and >= 0, got {self.margin_safety}")
        if not self.phi_radius_factor > 0.0:
            raise ValueError(f"phi_radius_factor = {self.phi_radius_factor} must be > 0")
