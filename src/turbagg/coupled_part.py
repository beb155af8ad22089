"""The coupled system inside a run: fluid + particles advanced by the multiple-time-step
stepper of :mod:`turbagg.coupling.stepper` (paper §2.1, §3; physics.md §3), and the
timeseries, snapshot fields and checkpoint entries that only a coupled run has.

Per-step statistics of the stepper (fraction of particles sub-stepped, drag dissipation, power
to the particles, wall-time split) are averaged over the fluid steps between two timeseries
samples; the running sums are part of the checkpoint so that a resumed run writes the same
samples as an uninterrupted one.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from turbagg.config import ConfigError, RunConfig
from turbagg.coupling.stepper import TIMING_KEYS  # wall-time split of a fluid step (bench coupled)

__all__ = ["CoupledPart", "COUPLED_SERIES", "STEP_STATS", "TIMING_KEYS"]

#: Step statistics averaged over each sampling interval (timeseries names): the hand-over counts
#: (free particles that joined the sub-steps, contacts the look-ahead took late) are means per
#: fluid step (turbagg.coupling.stepper, turbagg.particles.handover).
STEP_STATS = ("substepped_fraction", "drag_dissipation", "power_to_particles", "handover_added",
              "late_contacts")
#: Timeseries a coupled run adds to the fluid and particle ones. mean_n and rgyr_weighted leave
#: box-spanning agglomerates out (turbagg.analysis.analyze_snapshot); mean_n_all and
#: rgyr_weighted_all keep them; n_spanning counts them.
COUPLED_SERIES = STEP_STATS + ("n_agglomerates", "n_spanning", "mean_n", "mean_n_all", "rgyr_weighted",
                               "rgyr_weighted_all", "v_par", "v_rel", "penetration", "momentum_fluid")

BOX_VOLUME = (2 * math.pi) ** 3


class CoupledPart:
    """Couples a :class:`turbagg.simulation.FluidPart` and a :class:`turbagg.dem_part.DEMPart`."""

    def __init__(self, cfg: RunConfig, fluid, particles, fluid_state, checkpoint: dict | None = None):
        from turbagg.coupling.stepper import CoupledStepper, check_particle_size

        c = cfg.coupling
        self.cfg = cfg
        check_particle_size(cfg.particles.radius, cfg.fluid.n)
        self.stepper = CoupledStepper(
            fluid.solver, particles.system, mode=c.mode, particle_substeps=cfg.time.particle_substeps,
            collision_substeps=cfg.time.collision_substeps, interpolation=c.interpolation, kernel=c.kernel,
            lift=c.lift, drag_crowding=c.drag_crowding, phi_radius_factor=c.phi_radius,
            phi_update=c.phi_update,
        )
        self.particles = particles
        self.fluid = fluid
        n_acc = len(STEP_STATS) + len(TIMING_KEYS)
        if checkpoint is None:
            self.stepper.init_particles_from_fluid(fluid_state)
            self._acc = np.zeros(n_acc)
            self._count = 0
        else:
            self._acc = np.asarray(checkpoint["coupling/accumulated"], dtype=np.float64).copy()
            self._count = int(checkpoint["coupling/accumulated_steps"][()])
            if self._acc.shape != (n_acc,):
                raise ConfigError(f"the checkpoint holds {self._acc.size} accumulated step statistics, this "
                                  f"version keeps {n_acc} ({', '.join(STEP_STATS + TIMING_KEYS)}): it was "
                                  f"written by another version of turbagg and cannot be resumed by this one")
        self.timing_total = dict.fromkeys(TIMING_KEYS, 0.0)

    def step(self, fluid_state) -> None:
        """One fluid step of the coupled system (particle steps, then the fluid)."""
        stats = self.stepper.step(fluid_state)
        split = stats.get("timing", {})
        row = [float(stats[k]) for k in STEP_STATS] + [float(split.get(k, 0.0)) for k in TIMING_KEYS]
        self._acc += row
        self._count += 1
        for k in TIMING_KEYS:
            self.timing_total[k] += float(split.get(k, 0.0))

    def sample(self, fluid_state) -> dict[str, Any]:
        """Coupled timeseries row: interval means of the step statistics, agglomerate measures
        (turbagg.analysis; mean_n and rgyr_weighted without, the ``*_all`` forms with the box-spanning
        agglomerates, n_spanning of them), and the fluid's total momentum (2π)³ ρ_f û(k=0)."""
        from turbagg.analysis import analyze_snapshot

        means = self._acc / self._count if self._count else np.zeros_like(self._acc)
        row: dict[str, Any] = {k: means[i] for i, k in enumerate(STEP_STATS)}
        self._acc[:] = 0.0
        self._count = 0
        fields = self.stepper.particle_fields(fluid_state)
        s = self.particles.system.state
        res = analyze_snapshot(s.x, s.radius, self.particles.system.bonded_pairs(), s.box, v=s.v,
                               u=fields["u_fluid"])
        for k in ("n_agglomerates", "n_spanning", "mean_n", "mean_n_all", "rgyr_weighted", "rgyr_weighted_all",
                  "v_par", "v_rel", "penetration"):
            v = res.get(k)
            row[k] = np.nan if v is None else float(v)
        row["momentum_fluid"] = BOX_VOLUME * fluid_state.u_hat[:, 0, 0, 0].real.astype(np.float64)
        return row

    def snapshot(self, fluid_state) -> dict[str, np.ndarray]:
        """Per-particle fluid quantities and agglomerate ids for a snapshot."""
        from turbagg.analysis import agglomerate_labels

        out = dict(self.stepper.particle_fields(fluid_state))
        sys = self.particles.system
        out["agglomerate_id"] = agglomerate_labels(sys.state.n, sys.bonded_pairs()).astype(np.int64)
        return out

    def checkpoint_arrays(self) -> dict[str, np.ndarray]:
        return {"coupling/accumulated": self._acc.copy(),
                "coupling/accumulated_steps": np.array(self._count, dtype=np.int64)}
