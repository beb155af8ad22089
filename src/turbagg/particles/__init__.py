"""turbagg.particles: adhesive soft-sphere DEM (JKR + Tsuji + sliding/rolling/twisting after
Marshall 2009) in a periodic cube.

Public entry points: ParticleState / validate_state (state), Material / contact_scales /
check_collision_step (material), build_contact_law (contact.compose), advance (integrator),
DEMSystem (system), lattice / read_particles (initial).
"""
from .contact.compose import FAMILIES, build_contact_law
from .initial import lattice, read_particles, simple_cubic_bonded
from .integrator import advance
from .material import Material, check_collision_step, contact_scales
from .state import ParticleState, validate_state
from .system import DEMSystem

__all__ = ["FAMILIES", "DEMSystem", "Material", "ParticleState", "advance",
           "build_contact_law", "check_collision_step", "contact_scales", "lattice",
           "read_particles", "simple_cubic_bonded", "validate_state"]
