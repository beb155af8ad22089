"""The coupled system inside a run: fluid + particles advanced by the multiple-time-step
stepper of :mod:`turbagg.coupling.stepper` (paper §2.1, §3; physics.md §3), and the
timeseries, snapshot fields and checkpoint entries that only a coupled run has.

Per-step statistics of the stepper (fraction of particles sub-stepped, drag dissipation, power
to the particles, wall-time split) are averaged over the fluid steps between two timeseries
samples; the running sums are part of the checkpoint so that a resumed run writes the same
samples as an uninterrupted one.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from turbagg.config import ConfigError, RunConfig
from turbagg.coupling.momentum import fluid_momentum
from turbagg.coupling.stepper import TIMING_KEYS
from turbagg.run.part import Part
from turbagg.run.ranks import Ranks

__all__ = ["CoupledPart", "COUPLED_SERIES", "STEP_STATS", "coupling_settings", "coupled_stepper"]

#: Step statistics averaged over each sampling interval (timeseries names): the hand-over counts
#: (free particles that joined the sub-steps, contacts the look-ahead took late) are means per
#: fluid step (turbagg.coupling.stepper, turbagg.particles.handover).
STEP_STATS = ("substepped_fraction", "drag_dissipation", "power_to_particles", "handover_added",
              "late_contacts")
#: The agglomerate measures of the timeseries. mean_n and rgyr_weighted leave box-spanning
#: agglomerates out (turbagg.analysis.analyze_snapshot); mean_n_all and rgyr_weighted_all keep
#: them; n_spanning counts them.
AGGLOMERATE_SERIES = ("n_agglomerates", "n_spanning", "mean_n", "mean_n_all", "rgyr_weighted", "rgyr_weighted_all",
                      "v_par", "v_rel", "penetration")
#: Timeseries a coupled run adds to the fluid and particle ones.
COUPLED_SERIES = STEP_STATS + AGGLOMERATE_SERIES + ("momentum_fluid",)


def coupling_settings(cfg: RunConfig):
    """The :class:`turbagg.coupling.settings.CouplingSettings` of a config's ``[coupling]`` and
    ``[time]`` sections (change a field with ``dataclasses.replace``)."""
    from turbagg.coupling.settings import CouplingSettings

    c, t = cfg.coupling, cfg.time
    return CouplingSettings(mode=c.mode, particle_substeps=t.particle_substeps, collision_substeps=t.collision_substeps,
                            interpolation=c.interpolation, kernel=c.kernel, lift=c.lift, drag_crowding=c.drag_crowding,
                            phi_radius_factor=c.phi_radius, phi_update=c.phi_update)


def coupled_stepper(solver, system, settings):
    """(the particles as stepped, the stepper) of the fluid ``solver``'s backend and the
    particles ``system``: a :class:`turbagg.coupling.stepper.CoupledStepper` of ``system`` in one
    process; on MPI ranks the particles decomposed in the fluid's slabs and a
    :class:`turbagg.backends.mpi_stepper.DecomposedStepper` (:func:`~turbagg.backends.mpi_stepper.decomposed`)."""
    comm = solver.backend.comm
    if comm is None or comm.Get_size() == 1:
        from turbagg.coupling.stepper import CoupledStepper

        return system, CoupledStepper(solver, system, settings)
    from turbagg.backends.mpi_stepper import decomposed

    return decomposed(solver, system, settings)


class CoupledPart(Part):
    """Couples a :class:`turbagg.run.fluid.FluidPart` and a :class:`turbagg.run.particles.DEMPart`
    and drives both: a new run first spins the fluid up without particles, then inserts them."""

    name = "coupling"
    series = COUPLED_SERIES

    def __init__(self, cfg: RunConfig, fluid, particles):
        from turbagg.coupling.stepper import check_particle_size

        check_particle_size(cfg.particles.radius, cfg.fluid.n)
        self.cfg = cfg
        self.fluid = fluid
        self.particles = particles
        self.stepper = None
        self._acc = np.zeros(len(STEP_STATS) + len(TIMING_KEYS))
        self._count = 0
        self.timing_total = dict.fromkeys(TIMING_KEYS, 0.0)
        self._ranks = Ranks(fluid.solver.backend.comm)

    def _build(self) -> None:
        self.particles.system, self.stepper = coupled_stepper(self.fluid.solver, self.particles.system,
                                                              coupling_settings(self.cfg))

    def start(self, progress: bool | None) -> None:
        self.fluid.spin_up(self.fluid.spinup_time(), progress)
        self._build()
        if self.cfg.coupling.initial_velocity == "fluid":
            self.stepper.init_particles_from_fluid(self.fluid.state)
        else:
            self.stepper.init_particles_at_rest()

    def restore(self, arrays: dict[str, np.ndarray], step: int) -> None:
        self._build()
        acc = np.asarray(arrays["coupling/accumulated"], dtype=np.float64).copy()
        if acc.shape != self._acc.shape:
            raise ConfigError(f"the checkpoint holds {acc.size} accumulated step statistics, this version keeps "
                              f"{self._acc.size} ({', '.join(STEP_STATS + TIMING_KEYS)}): it was written by "
                              f"another version of turbagg and cannot be resumed by this one")
        self._acc = acc
        self._count = int(arrays["coupling/accumulated_steps"][()])

    def step(self, step: int) -> None:
        """One fluid step of the coupled system (particle steps, then the fluid)."""
        stats = self.stepper.step(self.fluid.state)
        split = stats.get("timing", {})
        row = [float(stats[k]) for k in STEP_STATS] + [float(split.get(k, 0.0)) for k in TIMING_KEYS]
        self._acc += row
        self._count += 1
        for k in TIMING_KEYS:
            self.timing_total[k] += float(split.get(k, 0.0))

    def sample(self) -> dict[str, Any]:
        """Coupled timeseries row: interval means of the step statistics, agglomerate measures
        (turbagg.analysis; mean_n and rgyr_weighted without, the ``*_all`` forms with the box-spanning
        agglomerates, n_spanning of them), and the fluid's total momentum (2π)³ ρ_f û(k=0)."""
        from turbagg.analysis import analyze_snapshot

        means = self._acc / self._count if self._count else np.zeros_like(self._acc)
        row: dict[str, Any] = {k: means[i] for i, k in enumerate(STEP_STATS)}
        self._acc[:] = 0.0
        self._count = 0
        fields = self.stepper.particle_fields(self.fluid.state)
        system = self.particles.system
        s, bonded = system.state, system.bonded_pairs()  # on MPI ranks on the root alone
        measures = None
        if s is not None:
            res = analyze_snapshot(s.x, s.radius, bonded, s.box, v=s.v, u=fields["u_fluid"])
            measures = {k: np.nan if res.get(k) is None else float(res[k]) for k in AGGLOMERATE_SERIES}
        row.update(self._ranks.agree(measures))
        mean_mode = self.fluid.solver.mean_mode(self.fluid.state)  # k = 0 only
        row["momentum_fluid"] = fluid_momentum(mean_mode.reshape(3, 1, 1, 1))
        return row

    def snapshot(self) -> dict[str, np.ndarray]:
        """Per-particle fluid quantities and agglomerate ids for a snapshot."""
        from turbagg.analysis import agglomerate_labels

        out = dict(self.stepper.particle_fields(self.fluid.state))
        system = self.particles.system
        bonded = system.bonded_pairs()  # on MPI ranks on the root alone
        out["agglomerate_id"] = (None if bonded is None else
                                 agglomerate_labels(system.n_particles, bonded).astype(np.int64))
        return out

    def settle(self) -> None:
        """The particles the stepper holds on the device back into the DEM system
        (:meth:`turbagg.coupling.stepper.CoupledStepper.settle`)."""
        if self.stepper is not None:
            self.stepper.settle()

    def checkpoint(self) -> dict[str, np.ndarray]:
        self.stepper.before_checkpoint()
        return {"coupling/accumulated": self._acc.copy(),
                "coupling/accumulated_steps": np.array(self._count, dtype=np.int64)}
