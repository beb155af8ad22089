"""The particle part of a run: config → material, initial particles, contact law, and the
per-run observables, snapshots and checkpoint arrays of the DEM (paper §2.1; physics.md §2.2).

Used by :mod:`turbagg.simulation` for runs with a ``[particles]`` section. In a run without
fluid (``coupling.mode = "none"``) every outer step Δt_f advances all particles by
``particle_substeps · collision_substeps`` collision steps Δt_c (there are no fluid forces, so
there is nothing for the particle step level to hold fixed).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from turbagg.config import ConfigError, RunConfig

__all__ = ["DEMPart", "material_from_config", "dem_derived", "collision_dt", "BOX_LENGTH",
           "DEFAULT_YOUNG_MODULUS", "DEFAULT_SURFACE_ENERGY"]

#: Side of the periodic box (paper §2.2: 2π, shared with the fluid).
BOX_LENGTH = 2 * math.pi
#: Particle Young's modulus giving an effective modulus E = E_p/(2(1−σ²)) ≈ 1e6 at σ = 0.3
#: (physics.md §2.2 [choice]: El ≈ 1.2e6 for the paper's cases).
DEFAULT_YOUNG_MODULUS = 1.82e6
#: Surface energy of case 2 (physics.md §0).
DEFAULT_SURFACE_ENERGY = 0.2


def collision_dt(cfg: RunConfig) -> float:
    """Δt_c = Δt_f / (n_p · n_c)."""
    return cfg.fluid.dt / (cfg.time.particle_substeps * cfg.time.collision_substeps)


def material_from_config(cfg: RunConfig):
    """:class:`turbagg.particles.material.Material` from ``[contact]`` (physical or
    dimensionless form) and ``[particles]``."""
    from turbagg.particles.material import Material

    c, p = cfg.contact, cfg.particles
    common = dict(poisson=c.poisson, friction=c.friction, restitution=c.restitution,
                  rolling_angle_crit=c.rolling_angle_crit)
    if c.el is not None:
        return Material.from_dimensionless(c.el, c.ad, c.velocity_scale, p.density, p.radius, **common)
    return Material.from_physical(
        c.young_modulus if c.young_modulus is not None else DEFAULT_YOUNG_MODULUS,
        surface_energy=c.surface_energy if c.surface_energy is not None else DEFAULT_SURFACE_ENERGY,
        **common,
    )


def contact_models(cfg: RunConfig) -> dict[str, str]:
    """The sub-model name per contact axis (design rule 2: the config keyword is the table key)."""
    c = cfg.contact
    return {"normal": c.normal, "damping": c.damping, "sliding": c.sliding, "rolling": c.rolling,
            "twisting": c.twisting}


def dem_derived(cfg: RunConfig) -> dict[str, float | int | None]:
    """Material in both forms and the contact scales of the stiffest pair (``turbagg show``).

    El and Ad use the velocity scale of the dimensionless input if given, else u0 of Table 1
    (0.285) so that they compare with the paper's Ad_0.
    """
    from turbagg.particles.material import stiffest_pair_scales

    mat = material_from_config(cfg)
    p = cfg.particles
    sc = stiffest_pair_scales(mat, np.array([p.radius]), np.array([p.density]))
    U = cfg.contact.velocity_scale or 0.285
    q = p.density * U * U
    dt_c = collision_dt(cfg)
    t_c = sc.t_contact(cfg.contact.impact_velocity)
    n = p.n_per_side ** 3 if p.layout == "lattice" else None
    return {
        "young_modulus": mat.young_modulus,
        "e_eff": mat.e_eff,
        "surface_energy": mat.surface_energy,
        "velocity_scale": U,
        "el": mat.e_eff / q,
        "ad": 2 * mat.surface_energy / (q * 2 * p.radius),
        "f_c": sc.f_c,
        "a0_over_r": sc.a0_over_r,
        "delta_c_over_r": sc.delta_c_over_r,
        "v_capture": sc.v_capture,
        "t_contact": t_c,
        "dt_c": dt_c,
        "substeps_per_contact": t_c / dt_c,
        "n_particles": n,
        "phi_bar": n * (4 / 3) * math.pi * p.radius**3 / BOX_LENGTH**3 if n else None,
    }


class DEMPart:
    """Particles, contact law and history inside a run."""

    def __init__(self, cfg: RunConfig, checkpoint: dict[str, np.ndarray] | None = None):
        from turbagg.particles.system import DEMSystem

        self.cfg = cfg
        self.dt_c = collision_dt(cfg)
        material = material_from_config(cfg)
        state = self._restore_state(checkpoint) if checkpoint is not None else self._initial_state()
        try:
            self.system = DEMSystem(
                state, material, models=contact_models(cfg), jkr_break=cfg.contact.jkr_break,
                lever_arm=cfg.contact.lever_arm, dt=self.dt_c,
                v_impact=cfg.contact.impact_velocity, overlap_tol=None if checkpoint is not None else 5e-3,
            )
        except ValueError as err:
            raise ConfigError(f"time.collision_substeps / contact: {err}") from None
        if checkpoint is not None:
            self.system.set_history({"keys": checkpoint["particles/history_keys"],
                                     "hist": checkpoint["particles/history"]})

    # -- set-up -----------------------------------------------------------------------------
    def _initial_state(self):
        from turbagg.particles.initial import lattice, read_particles

        p = self.cfg.particles
        try:
            if p.layout == "lattice":
                return lattice(p.n_per_side, BOX_LENGTH, p.radius, p.density, velocity_std=p.velocity_std,
                               seed=p.seed)
            path = Path(p.init)
            if not path.is_file():
                raise ConfigError(f"particles.init: no such file {p.init!r}")
            return read_particles(path, BOX_LENGTH, radius=p.radius, density=p.density)
        except ValueError as err:
            field = "particles.n_per_side" if p.layout == "lattice" else "particles.init"
            raise ConfigError(f"{field}: {err}") from None

    def _restore_state(self, ck: dict[str, np.ndarray]):
        from turbagg.particles.state import ParticleState

        return ParticleState(ck["particles/x"], ck["particles/v"], ck["particles/omega"], ck["particles/radius"],
                             ck["particles/density"], BOX_LENGTH, ck["particles/image"])

    # -- stepping ---------------------------------------------------------------------------
    def advance_without_fluid(self) -> None:
        """One outer step of a run without fluid: n_p · n_c collision steps."""
        t = self.cfg.time
        self.system.step(self.dt_c, n=t.particle_substeps * t.collision_substeps)

    # -- outputs ----------------------------------------------------------------------------
    def sample(self) -> dict[str, float | np.ndarray]:
        et, er = self.system.kinetic_energy()
        return {
            "kinetic_energy": et + er,
            "kinetic_energy_rot": er,
            "n_contacts": float(self.system.n_contacts()),
            "n_bonded": float(self.system.n_bonded()),
            "momentum_particles": self.system.linear_momentum(),
        }

    def snapshot(self) -> dict[str, np.ndarray]:
        s = self.system.state
        return {"x": s.x, "v": s.v, "omega": s.omega, "radius": s.radius,
                "contacts": self.system.bonded_pairs().astype(np.int64).reshape(-1, 2)}

    def check_finite(self, step: int, t: float) -> str | None:
        """A message naming the first particle with a non-finite value, or None."""
        s = self.system.state
        for name in ("x", "v", "omega"):
            bad = ~np.isfinite(getattr(s, name)).all(axis=1)
            if bad.any():
                return f"non-finite particle {name} (particle {int(np.argmax(bad))}) at step {step}, t = {t:.6g}"
        return None

    def checkpoint_arrays(self) -> dict[str, np.ndarray]:
        s = self.system.state
        h = self.system.get_history()
        return {"particles/x": s.x, "particles/v": s.v, "particles/omega": s.omega, "particles/radius": s.radius,
                "particles/density": s.density, "particles/image": s.image,
                "particles/history_keys": h["keys"], "particles/history": h["hist"]}


#: Timeseries of the particles (after ``t``); momentum_particles is T×3.
DEM_SERIES = ("kinetic_energy", "kinetic_energy_rot", "n_contacts", "n_bonded", "momentum_particles")
