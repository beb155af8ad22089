"""The coupled multiple-time-step loop on MPI ranks with the particles decomposed in space: each
rank steps the particles whose centres lie in its slab of the grid, against ghost copies of its
neighbours' (:class:`turbagg.backends.mpi_dem.DistributedDEM`), and interpolates and spreads
them on its slab of the fields (:class:`turbagg.backends.mpi_coupling.SlabCoupling`).

:class:`DecomposedStepper` is :class:`turbagg.coupling.stepper.CoupledStepper` (its module
docstring states the step) with the particle arrays of a rank's owned particles. What differs:

- **Fields and fluid forces** of an owned particle are computed by its rank alone, with the
  serial arithmetic: the interpolation sums the same stencil terms in the same order, and the
  forces are point functions. The local volume fraction phi sums the particles within
  ``R_phi`` of an owned one over the rank's owned and ghost particles (the halo covers
  ``R_phi``: :attr:`DistributedDEM.halo`), which are in gid order, on the cell list of the
  whole set (its cells per side): the same terms in the same order as one process. So, given
  the same fields, a particle step is the serial one bit for bit.
- **The particle step** is the distributed DEM's look-ahead check, selection and split step,
  bit for bit the serial step given the same loads.
- **A fluid step's own rows** (the impulse J of each particle, its spreading position, phi
  where it is held over the step, and the loads of the particle step) travel with their
  particles when a rebuild of the decomposition moves them (``DistributedDEM.carried``).
- **The reaction** is spread by the owner of each particle into its slab and ghost planes,
  folded into the neighbours' planes: another order of the same additions as one process, so
  a two-way run agrees with the serial one to round-off, and the two-way momentum identity
  holds as there (each particle is spread once). The order depends on which rank owns a
  particle, which changes at the decomposition's rebuilds; before each checkpoint the
  particles migrate to the owners of their centres (:meth:`DecomposedStepper.before_checkpoint`),
  as a resumed run has them, so a run resumed on as many ranks takes the same steps bit for
  bit (and one that differs only in its checkpoint times differs to round-off).
- **The step statistics** are the ranks' sums, reduced once per fluid step (to round-off of
  the sum order; the counts exactly).

Outputs gather the owned rows of every rank in gid order (:meth:`particle_fields`,
``DistributedDEM.state``), on the root in a run: a run's outputs and checkpoints are those of
one process.
"""
from __future__ import annotations

import time

import numpy as np
from mpi4py import MPI

from turbagg.coupling.stepper import HANDOVER_STATS, CoupledStepper
from turbagg.coupling.volume_fraction import cells_per_side

from .mpi_coupling import SlabCoupling
from .mpi_dem import DistributedDEM
from .mpi_domain import SlabDomain

__all__ = ["DecomposedStepper", "FLUID_STEP_ROWS", "decomposed"]

#: The rows of the owned particles that a fluid step keeps in ``DistributedDEM.carried``.
FLUID_STEP_ROWS = ("impulse", "x_spread", "phi", "force", "moment")


def decomposed(solver, system, settings):
    """(the particles of ``system`` decomposed in the x-slabs of the fluid ``solver``'s grid with
    ghosts out to the ball of phi, their :class:`DecomposedStepper`). ``system``: a
    :class:`~turbagg.backends.mpi_dem.RootSet` (the run's, on the root) or a whole-set DEM
    system the same on every rank (:class:`~turbagg.backends.mpi_dem.DistributedDEM`)."""
    comm = solver.backend.comm
    domain = SlabDomain.planes(comm, comm.allgather(solver.layout.real_shape[0]), solver.n, solver.grid.length)
    reach = settings.phi_radius_factor * system.r_max if settings.drag_crowding else 0.0
    dem = DistributedDEM(comm, system, domain, reach)
    return dem, DecomposedStepper(solver, dem, settings)


class DecomposedStepper(CoupledStepper):
    """Advance a fluid state on slabs and a :class:`~turbagg.backends.mpi_dem.DistributedDEM`
    together by fluid steps (module docstring); the interface of
    :class:`~turbagg.coupling.stepper.CoupledStepper`. The hand-over is the exact one
    (``"join"``)."""

    def __init__(self, solver, dem, settings):
        from turbagg.backends import cpu

        if settings.handover != "join":
            raise ValueError(f"handover = {settings.handover!r}: the particles decomposed on MPI ranks take the "
                             "exact hand-over (\"join\") only")
        self.comm = dem.comm
        self._sc = SlabCoupling(dem.comm)
        self._base = cpu.coupling()  # the point functions, on the owned particles
        super().__init__(solver, dem, settings)
        # phi's cell list as one process has it for the whole set: the same bits (module docstring)
        self._phi_cells = cells_per_side(self.phi_radius_factor * dem.r_max, dem.n_particles, dem.box)

    def _spreading(self):
        return self._sc.spread_add

    def before_checkpoint(self) -> None:
        """Migrate the particles to the owners of their centres, as a run resumed from the
        checkpoint has them: which rank spreads a particle sets the order of the reaction's
        sums, so the run and its resumption then take the same steps, bit for bit."""
        self.dem.redistribute()

    def _alloc_particles(self, m):
        """The owned particles change at every rebuild: their arrays are made per step."""

    def _check_fluid(self, fluid_state):
        self._check_shape(fluid_state)

    def _build_fields(self, fluid_state):
        super()._build_fields(fluid_state)
        self._sc.written(self._fields_nm)

    def _owned(self):
        """x, v, Omega and radius of the owned particles (copies)."""
        s, own = self.dem.local, self.dem.own_idx
        return s.x[own], s.v[own], s.omega[own], s.radius[own]

    # ------------------------------------------------------------------ public
    def init_particles_from_fluid(self, fluid_state) -> None:
        self._check_fluid(fluid_state)
        self._build_fields(fluid_state)
        dem = self.dem
        x = self._owned()[0]
        flow = self._sc.interpolate(self._fields, x, self.interpolation)
        own = dem.own_idx
        dem.local.v[own] = flow[:, :3]
        dem.local.omega[own] = 0.5 * flow[:, 3:]
        dem.refresh_ghosts()

    def init_particles_at_rest(self) -> None:
        s = self.dem.local  # the owned particles and their ghosts
        s.v[...] = 0.0
        s.omega[...] = 0.0

    def particle_fields(self, fluid_state) -> dict:
        """:meth:`CoupledStepper.particle_fields` of every particle, in gid order, gathered as
        the particles' state is (``DistributedDEM.gather_root``: None on the other ranks)."""
        self._check_fluid(fluid_state)
        x, v = self._owned()[:2]
        flow = self._sc.flow_at_particles(fluid_state.u_hat, x, self.interpolation, self._backward)
        u, w, strain, v = self.dem.in_gid_order(flow.u, flow.omega, flow.s, v)
        return {"u_fluid": u, "vorticity_fluid": w, "strain_rate": strain, "slip": None if u is None else v - u}

    def step(self, fluid_state) -> dict:
        """Advance fluid and particles by one fluid step dt_f; returns the step statistics of
        :meth:`CoupledStepper.step`, over all ranks."""
        timing = self._opening(fluid_state)
        dem = self.dem
        clock = time.perf_counter
        carried = dem.carried
        carried["impulse"] = np.zeros((dem.own_idx.size, 3))
        sums = np.zeros(2)  # drag dissipation, power to the particles
        n_sub = rebuilds = late = 0
        counts = dict.fromkeys(HANDOVER_STATS, 0)
        mid, held = self.n_p // 2, self.phi_update == "fluid_step"
        try:
            for k in range(self.n_p):
                t0 = clock()
                x, v, omega, radius = self._owned()
                if self.two_way and k == mid:
                    carried["x_spread"] = x
                flow = self._sc.interpolate(self._fields, x, self.interpolation)
                u, w = np.ascontiguousarray(flow[:, :3]), np.ascontiguousarray(flow[:, 3:])
                t1 = clock()
                phi = self._phi(k, held)
                force, moment = self._base.fluid_forces(self.params, u, w, v, omega, 2.0 * radius, phi)
                sums += (np.einsum("ij,ij->", force, u - v), np.einsum("ij,ij->", force, v))
                carried["impulse"] += force * self.dt_p
                carried["force"], carried["moment"] = force, moment
                t2 = clock()
                sub, forced, n_late = self._select()
                rebuilds += forced
                late += n_late
                res = dem.advance_split(sub, self.n_c, self.dt_p, carried["force"], carried["moment"],
                                        reuse_forces=k > 0)
                counts["handover_added"] += res["added"]
                n_sub += int(np.count_nonzero(res["sub"]))
                t3 = clock()
                timing["interpolation"] += t1 - t0
                timing["fluid_forces"] += t2 - t1
                timing["collisions"] += t3 - t2

            impulse = carried["impulse"].sum(axis=0)
            f_p_hat = None
            if self.two_way:
                t0 = clock()
                f_p_hat = self._reaction.force_hat(carried["x_spread"], carried["impulse"])
                timing["spreading"] += clock() - t0
        finally:
            for key in FLUID_STEP_ROWS:
                carried.pop(key, None)
        self._closing(fluid_state, f_p_hat, timing)
        totals = np.concatenate([sums, impulse, [n_sub]])
        self.comm.Allreduce(MPI.IN_PLACE, totals, op=MPI.SUM)
        m = dem.n_particles
        frac = float(totals[5]) / (self.n_p * m) if m else 0.0
        return self._statistics(frac, float(totals[0]), float(totals[1]), totals[2:5].copy(), rebuilds, late,
                                counts, timing)

    # ------------------------------------------------------------------ pieces of a step
    def _phi(self, k: int, held: bool):
        """phi of the owned particles at particle step ``k`` (None without crowding): from the
        owned and ghost particles, or the value held since the fluid step's start."""
        if not self.drag_crowding:
            return None
        carried = self.dem.carried
        if held and k > 0:
            return carried["phi"]
        dem = self.dem
        dem.refresh_ghosts()  # where their owners' last free flight left them
        s = dem.local
        phi = self._base.local_volume_fraction(s.x, s.radius, self.phi_radius_factor,
                                               cells=self._phi_cells)[dem.own_idx]
        if held:
            carried["phi"] = phi
        return phi

    def _select(self):
        """The owned particles to sub-step (bool), the look-ahead's forced rebuilds and the
        late contacts (:meth:`CoupledStepper._select` on the ranks)."""
        dem = self.dem
        n_own = dem.own_idx.size
        if self.substepping == "all":
            return np.ones(n_own, dtype=bool), 0, 0
        c_s, dt_p = self.margin_safety, self.dt_p
        carried = dem.carried
        accel = carried["force"] / dem.masses[0][dem.own_idx][:, None]
        rebuilt, widened = dem.cover_flight(accel, dt_p, max(c_s, 1.0), self.delta_sep)
        self.skin_widenings += int(widened)
        if rebuilt:  # the owned particles changed: their loads came with them
            accel = carried["force"] / dem.masses[0][dem.own_idx][:, None]
        sub, late = dem.substep_mask(accel, dt_p, self.delta_sep, c_s)
        if not self._pk.evaluated(dem.cs):  # a fresh system: its overlapping pairs were never evaluated
            late = 0
        return sub, int(rebuilt), int(late)
