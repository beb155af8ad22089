"""The particle part of a run: config → material, initial particles, contact law, and the
per-run observables, snapshots and checkpoint arrays of the DEM (paper §2.1; physics.md §2.2).

In a run without fluid (``coupling.mode = "none"``) it drives the loop: every outer step Δt_f
advances all particles by ``particle_substeps · collision_substeps`` collision steps Δt_c (there
are no fluid forces, so there is nothing for the particle step level to hold fixed). In a
coupled run the coupling part advances it.
"""
from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path

import numpy as np

from turbagg.config import DEFAULT_SURFACE_ENERGY, DEFAULT_YOUNG_MODULUS, ConfigError, RunConfig
from turbagg.fluid.grid import BOX_LENGTH
from turbagg.run.part import Part

__all__ = ["DEMPart", "DEM_SERIES", "material_from_config", "contact_models", "collision_dt", "dem_system",
           "dem_root_set"]

#: Timeseries of the particles (after ``t``); momentum_particles is T×3.
DEM_SERIES = ("kinetic_energy", "kinetic_energy_rot", "n_contacts", "n_bonded", "momentum_particles")
#: Snapshot fields and checkpoint arrays of the particles.
SNAPSHOT_NAMES = ("x", "v", "omega", "radius", "contacts")
CHECKPOINT_NAMES = ("particles/x", "particles/v", "particles/omega", "particles/radius", "particles/density",
                    "particles/image", "particles/history_keys", "particles/history")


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
    from turbagg.particles.contact.compose import FAMILIES

    return {axis: getattr(cfg.contact, axis) for axis in FAMILIES}


def _system_options(cfg: RunConfig, overlap_tol: float | None) -> dict:
    """The keyword arguments of :class:`turbagg.particles.system.DEMSystem` (after the state and
    the material) that ``cfg`` sets: the models, Δt_c and the contact-resolution check."""
    c = cfg.contact
    return dict(models=contact_models(cfg), jkr_break=c.jkr_break, lever_arm=c.lever_arm, dt=collision_dt(cfg),
                v_impact=c.impact_velocity, overlap_tol=overlap_tol)


@contextmanager
def _as_config_error():
    """A failed check of the particles or of Δt_c (ValueError) as the ConfigError of the config."""
    try:
        yield
    except ValueError as err:
        raise ConfigError(f"time.collision_substeps / contact: {err}") from None


def dem_system(cfg: RunConfig, state, overlap_tol: float | None = None, backend=None):
    """The :class:`turbagg.particles.system.DEMSystem` of ``cfg`` on particle ``state`` (on
    ``backend``, default CPU); the contact-resolution check of Δt_c (``contact.impact_velocity``)
    failing is a ConfigError."""
    from turbagg.particles.system import DEMSystem

    with _as_config_error():
        return DEMSystem(state, material_from_config(cfg), **_system_options(cfg, overlap_tol), backend=backend)


def dem_root_set(cfg: RunConfig, comm, make_state, make_history=None, overlap_tol: float | None = None,
                 backend=None):
    """The :class:`turbagg.backends.mpi_dem.RootSet` of ``cfg`` on the MPI ranks of ``comm``: the
    state ``make_state()`` and the pair history ``make_history()`` (None: none yet), both made
    on the root alone, with the checks of :func:`dem_system` there. A failed check raises the
    same ConfigError on every rank."""
    from turbagg.backends.mpi_dem import RootSet
    from turbagg.particles.contacts import history_rows, list_parameters
    from turbagg.particles.system import checked_law
    from turbagg.run.ranks import Ranks

    material, options = material_from_config(cfg), _system_options(cfg, overlap_tol)

    def made():
        state = make_state()
        with _as_config_error():
            law = checked_law(state, material, **options)
            gap, skin = list_parameters(law, state)
        if make_history is None:
            return state, law, gap, skin, None, None
        try:
            keys, hist = history_rows(make_history())
        except ValueError as err:
            raise ConfigError(f"the checkpoint's particle history: {err}") from None
        return state, law, gap, skin, keys, hist

    ranks = Ranks(comm)
    state, law, gap, skin, keys, hist = ranks.on_root(made) or (None,) * 6
    if law is None:  # the law is built on every rank; the root checked the set against it
        law = checked_law(None, material, **options)
    return RootSet.of_history(comm, law, backend, state, gap, skin, keys, hist)


class DEMPart(Part):
    """Particles, contact law and history inside a run."""

    name = "particles"
    series = DEM_SERIES

    def __init__(self, cfg: RunConfig, box: float = BOX_LENGTH, backend=None):
        self.cfg = cfg
        self.box = box
        self.backend = backend
        self.dt_c = collision_dt(cfg)
        self.system = None

    # -- set-up -----------------------------------------------------------------------------
    def start(self, progress: bool | None) -> None:
        self.system = self._build(self._initial_state, overlap_tol=5e-3)

    def restore(self, arrays: dict[str, np.ndarray], step: int) -> None:
        from turbagg.particles.state import ParticleState

        def state():
            return ParticleState(arrays["particles/x"], arrays["particles/v"], arrays["particles/omega"],
                                 arrays["particles/radius"], arrays["particles/density"], self.box,
                                 arrays["particles/image"])

        def history():
            return {"keys": arrays["particles/history_keys"], "hist": arrays["particles/history"]}

        self.system = self._build(state, history)

    def _comm(self):
        """The communicator of the ranks when the run is on more than one, else None."""
        comm = getattr(self.backend, "comm", None)
        return comm if comm is not None and comm.Get_size() > 1 else None

    def _build(self, make_state, make_history=None, overlap_tol: float | None = None):
        """The particles of the state ``make_state()`` with the pair history ``make_history()``
        (None: none yet). In one process a DEMSystem. On MPI ranks the root alone makes the
        state, and each rank gets the particles of its slab (:func:`dem_root_set`): a run of
        particles alone decomposes them now (:class:`turbagg.backends.mpi_dem.DistributedDEM`),
        a coupled run in the fluid's slabs when it builds its stepper
        (:func:`turbagg.run.coupled.coupled_stepper`)."""
        comm = self._comm()
        if comm is None:
            system = dem_system(self.cfg, make_state(), overlap_tol=overlap_tol, backend=self.backend)
            if make_history is not None:
                system.set_history(make_history())
            return system
        root_set = dem_root_set(self.cfg, comm, make_state, make_history, overlap_tol, self.backend)
        if self.cfg.kind != "dem":
            return root_set
        from turbagg.backends.mpi_dem import DistributedDEM

        return DistributedDEM(comm, root_set)

    def _initial_state(self):
        from turbagg.particles.initial import lattice, read_particles

        p = self.cfg.particles
        try:
            if p.layout == "lattice":
                return lattice(p.n_per_side, self.box, p.radius, p.density, velocity_std=p.velocity_std, seed=p.seed)
            path = Path(p.init)
            if not path.is_file():
                raise ConfigError(f"particles.init: no such file {p.init!r}")
            return read_particles(path, self.box, radius=p.radius, density=p.density)
        except ValueError as err:
            field = "particles.n_per_side" if p.layout == "lattice" else "particles.init"
            raise ConfigError(f"{field}: {err}") from None

    # -- stepping ---------------------------------------------------------------------------
    def step(self, step: int) -> None:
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
        """x, v, omega, radius and the bonded pairs (on MPI ranks on the root; None on the
        others)."""
        s, bonded = self.system.state, self.system.bonded_pairs()
        if s is None:
            return dict.fromkeys(SNAPSHOT_NAMES)
        return {"x": s.x, "v": s.v, "omega": s.omega, "radius": s.radius,
                "contacts": bonded.astype(np.int64).reshape(-1, 2)}

    def check_state(self, step: int, t: float) -> str | None:
        """A message naming the first particle with a non-finite value, or None (on MPI ranks
        the same on every rank)."""
        bad = self.system.first_nonfinite()
        if bad is None:
            return None
        return f"non-finite particle {bad[0]} (particle {bad[1]}) at step {step}, t = {t:.6g}"

    def checkpoint(self) -> dict[str, np.ndarray]:
        """The particles and their pair history (on MPI ranks on the root; None on the others)."""
        s, h = self.system.state, self.system.get_history()
        if s is None:
            return dict.fromkeys(CHECKPOINT_NAMES)
        return {"particles/x": s.x, "particles/v": s.v, "particles/omega": s.omega, "particles/radius": s.radius,
                "particles/density": s.density, "particles/image": s.image,
                "particles/history_keys": h["keys"], "particles/history": h["hist"]}
