"""A run of particles alone on MPI ranks, with the particles decomposed in space: each rank
advances the particles of its slab (:mod:`turbagg.backends.mpi_domain`), against ghost copies
of its neighbours', and the run is the serial run bit for bit.

:class:`DistributedDEM` has the interface of :class:`turbagg.particles.system.DEMSystem` that a
run of particles alone uses (``step``, the observables, ``state``, the history), so
:class:`turbagg.run.particles.DEMPart` drives it as it drives the serial system.

**The step** is :func:`turbagg.particles.integrator.advance` (all particles, held ones as
obstacles, no external loads) taken apart at the points where a rank needs its neighbours:
the same kernels (the CPU's: the particle pass :func:`~turbagg.particles.integrator.gather_kick_drift`
and the contact law's pair loop) in the same order, on the local particles (owned and ghosts,
in gid order), with only the owned ones active. Before every pair evaluation the ghosts'
positions, velocities and spins are refreshed from their owners (one ``MPI_Alltoallv``). A pair
with one owned and one ghost particle is evaluated on both ranks (the ghost as an obstacle,
whose reaction is dropped there and computed by its owner), from the same bits in the same
orientation (local order is gid order), so both copies of its history stay equal; a pair of
two ghosts is skipped. Each owned particle then sums the same pair results in the same order as
in one process (its partners in gid order; the list also holds pairs out of range, whose
results are exact zeros), so its state after each sub-step has the serial bits.

**Rebuilds.** The ranks rebuild together when any owned particle moved more than half the
skin since the last build, or on the list's schedule (the serial rule: the largest displacement
is reduced over the ranks). A rebuild migrates the particles to the owners of their centres,
sends each listed pair whose rows are not all zero (its history and last results) from the
owner of its first particle to the new owners of both, takes the ghosts within the halo
(:data:`HALO_FACTOR` times the list's cutoff 2 r_max + gap + skin) and builds the local list,
whose pairs take their rows by gid key as a serial rebuild carries them by index key. A bonded
pair missing from the new list raises (the halo would not have covered it).

**Observables and outputs** reduce over the ranks: counts exactly, energies and momenta to
round-off of the sum order. ``state``, ``bonded_pairs`` and ``get_history`` gather everything
on every rank, in gid order: a checkpoint is the serial one, and resumes on any number of
ranks. Start and restore hand every rank the whole particle set (the run builds it, or rank 0
reads it), from which each keeps its slab's.
"""
from __future__ import annotations

import numpy as np
from mpi4py import MPI

from turbagg.particles import integrator
from turbagg.particles.contact.compose import H_BONDED
from turbagg.particles.contacts import ContactSet, adopt_list, check_scales
from turbagg.particles.history import carry_rows, match_keys, merge_history
from turbagg.particles.neighbors import build_neighbor_list, needs_rebuild
from turbagg.particles.records import bodies, pair_arrays, pair_list
from turbagg.particles.state import ParticleState

from .mpi_domain import SlabDomain

__all__ = ["DistributedDEM", "HALO_FACTOR"]

#: The ghosts' halo in units of the neighbour list's cutoff (the largest listed separation at a
#: build): the margin above 1 only adds ghosts, and keeps a pair at the cutoff to round-off.
HALO_FACTOR = 1.01
#: Particle rows that travel with a particle, and those a ghost needs between rebuilds.
PARTICLE_ROWS = ("x", "v", "omega", "image", "radius", "density")
MOVING_ROWS = ("x", "v", "omega")
#: Pair rows that travel with a pair.
PAIR_ROWS = ("hist", "f_pair", "ti_pair", "tj_pair")


class DistributedDEM:
    """The particles of ``system`` (a :class:`~turbagg.particles.system.DEMSystem` of the whole
    set, the same on every rank of ``comm``) decomposed in equal slabs along x, with its law,
    skin, rebuild schedule and history (module docstring)."""

    def __init__(self, comm, system):
        self.comm = comm
        self.law = system.law
        cs = system.contacts
        self.gap, self.skin, self.rebuild_every = cs.gap, cs.skin, cs.rebuild_every
        g = system.state
        self.box, self.n_global = g.box, g.n
        self.domain = SlabDomain.equal(comm, g.box)
        self.halo = HALO_FACTOR * (2.0 * float(g.radius.max(initial=0.0)) + self.gap + self.skin)
        self.time, self.n_steps = system.time, system.n_steps
        self._no_loads = integrator._external_loads(None, None, 0)
        self.cs = None
        mine = np.flatnonzero(self.domain.owner(g.x) == self.domain.rank)
        self._install(mine, {k: getattr(g, k)[mine] for k in PARTICLE_ROWS}, *self._pairs_of(system, mine))

    # -- the local particles ----------------------------------------------------------------
    def _pairs_of(self, system, mine):
        """The pairs (gids) of a whole-set system's list with a particle in ``mine``, and their
        rows."""
        nl, cs = system.contacts.nlist, system.contacts
        owned = np.zeros(system.state.n, dtype=bool)
        owned[mine] = True
        keep = owned[nl.pi] | owned[nl.pj]
        rows = {"hist": cs.hist[keep], "f_pair": cs.f_pair[keep], "ti_pair": cs.ti_pair[keep],
                "tj_pair": cs.tj_pair[keep]}
        return np.column_stack([nl.pi[keep], nl.pj[keep]]), rows

    def _install(self, gid, rows, pairs, pair_rows):
        """Make the owned particles ``gid`` (sorted, ``rows``), their ghosts and the local list,
        whose pairs take their rows from ``pairs`` (gids, sorted) where listed."""
        d = self.domain
        self.ghosts = d.ghosts(gid, rows["x"], self.halo)
        ghost_rows = dict(zip(PARTICLE_ROWS, self.ghosts.forward(*(rows[k] for k in PARTICLE_ROWS))))
        lgid = np.concatenate([gid, self.ghosts.gid])
        order = np.argsort(lgid, kind="stable")
        where = np.empty_like(order)
        where[order] = np.arange(order.size)
        self.gid = lgid[order]
        self.own_idx, self.ghost_idx = where[:gid.size], where[gid.size:]
        self._sent = self.own_idx[self.ghosts.send_idx]  # the local rows that are ghosts elsewhere
        self.active = np.zeros(order.size, dtype=np.uint8)
        self.active[self.own_idx] = 1
        local = {k: np.concatenate([rows[k], ghost_rows[k]])[order] for k in PARTICLE_ROWS}
        self.local = ParticleState(local["x"], local["v"], local["omega"], local["radius"], local["density"],
                                   self.box, local["image"])
        self.masses = integrator.mass_terms(self.local)
        new = build_neighbor_list(self.local.x, self.local.radius, self.box, self.gap, self.skin)
        old_keys = pairs[:, 0] * self.n_global + pairs[:, 1]
        new_keys = self.gid[new.pi] * self.n_global + self.gid[new.pj]
        pos, found = match_keys(old_keys, new_keys)
        results = [carry_rows(pair_rows[k], pos, found, new.n_pairs) for k in PAIR_ROWS[1:]]
        try:
            hist, failed = merge_history(old_keys, pair_rows["hist"], new_keys), None
        except ValueError as err:  # a bonded pair outside the halo: every rank stops, with the message
            hist, failed = None, f"rank {d.rank}: {err}"
        failed = [m for m in self.comm.allgather(failed) if m]
        if failed:
            raise ValueError("; ".join(failed))
        cs = ContactSet(self.law, self.gap, self.skin, self.rebuild_every)
        cs.force, cs.torque = np.zeros((order.size, 3)), np.zeros((order.size, 3))
        adopt_list(cs, self.local, new, hist, results)
        if self.cs is not None:  # the counts go on across the rebuilds
            cs.n_rebuilds, cs.n_evaluations = self.cs.n_rebuilds, self.cs.n_evaluations
        cs.n_rebuilds += 1
        self.cs = cs

    def _forward(self) -> None:
        """The ghosts' x, v and Omega from their owners (one exchange of the three, packed)."""
        s = self.local
        got = self.ghosts.send_rows(np.concatenate([getattr(s, k)[self._sent] for k in MOVING_ROWS], axis=1))
        for c, k in enumerate(MOVING_ROWS):
            getattr(s, k)[self.ghost_idx] = got[:, 3 * c:3 * c + 3]

    def _owned_pairs(self):
        """Mask of the local list's pairs that this rank speaks for: its first particle owned
        (each pair of the whole set on exactly one rank)."""
        return self.active[self.cs.nlist.pi] != 0

    def _redistribute(self) -> None:
        """The rebuild of the module docstring."""
        self._forward()
        s, cs, d = self.local, self.cs, self.domain
        nl = cs.nlist
        rows = {k: getattr(cs, k) for k in PAIR_ROWS}
        nonzero = np.zeros(nl.n_pairs, dtype=bool)
        for a in rows.values():
            nonzero |= np.any(a != 0.0, axis=1)
        send = np.flatnonzero(self._owned_pairs() & nonzero)
        pi, pj = nl.pi[send], nl.pj[send]
        pairs, pair_rows = d.send_pairs(np.column_stack([self.gid[pi], self.gid[pj]]),
                                        {k: a[send] for k, a in rows.items()}, d.owner(s.x[pi]), d.owner(s.x[pj]))
        own = self.own_idx
        gid, moved = d.migrate(self.gid[own], s.x[own], {k: getattr(s, k)[own] for k in PARTICLE_ROWS})
        self._install(gid, moved, pairs, pair_rows)

    # -- stepping ---------------------------------------------------------------------------
    def _rebuild_due(self, d2_max=None) -> bool:
        """The serial rebuild rule, decided together: the schedule, or an owned particle that
        moved more than half the skin (``d2_max``: the largest squared displacement after a
        drift, else measured here)."""
        cs = self.cs
        if cs.rebuild_every > 0 and cs._since_rebuild >= cs.rebuild_every:
            return True
        if d2_max is None:
            moved = needs_rebuild(cs.nlist, self.local.x, self.box, self.active)
        else:
            moved = d2_max > (0.5 * cs.nlist.skin) ** 2
        return bool(self.comm.allreduce(bool(moved), op=MPI.LOR))

    def _records(self):
        return bodies(self.local, *self.masses), pair_list(self.cs.nlist), pair_arrays(self.cs)

    def _pair_eval(self, dt: float) -> None:
        b, pl, pa = self._records()
        check_scales(self.cs)
        self.law.pair_loop_cached(b, self.box, pl, self.active, pa, dt, True)
        self.cs.n_evaluations += 1
        self.cs._since_rebuild += 1

    def step(self, dt: float, n: int = 1, f_ext=None, m_ext=None, subset=None) -> None:
        """Advance ``n`` velocity-Verlet steps of ``dt``: :meth:`DEMSystem.step` of every
        particle, without external loads."""
        if f_ext is not None or m_ext is not None or subset is not None:
            raise ValueError("the distributed DEM advances every particle without external loads")
        integrator._check_dt(dt)
        if self._rebuild_due():
            self._redistribute()
        self._forward()
        self._pair_eval(0.0)  # forces at the current state, springs frozen (advance's opening)
        for s in range(int(n)):
            b, pl, pa = self._records()
            d2 = integrator.gather_kick_drift(pl, pa, b, self._no_loads, self.active, dt, self.box, s > 0, True)
            if self._rebuild_due(self.comm.allreduce(d2, op=MPI.MAX)):
                self._redistribute()
            else:
                self._forward()
            self._pair_eval(dt)
        b, pl, pa = self._records()
        integrator.gather_kick_drift(pl, pa, b, self._no_loads, self.active, dt, self.box, n > 0, False)
        self.cs.current = True
        self.time += n * dt
        self.n_steps += n

    # -- observables ------------------------------------------------------------------------
    def _sum(self, value):
        return self.comm.allreduce(value, op=MPI.SUM)

    def kinetic_energy(self):
        """(translational, rotational) kinetic energy of all particles, summed over the ranks."""
        s, own = self.local, self.own_idx
        et = 0.5 * float(np.sum(s.mass[own] * np.sum(s.v[own] * s.v[own], axis=1)))
        er = 0.5 * float(np.sum(s.inertia[own] * np.sum(s.omega[own] * s.omega[own], axis=1)))
        return self._sum(et), self._sum(er)

    def linear_momentum(self):
        """Total Σ m v, shape (3,), summed over the ranks."""
        s, own = self.local, self.own_idx
        return self._sum((s.mass[own, None] * s.v[own]).sum(axis=0))

    def n_bonded(self) -> int:
        """Pairs in mechanical contact, over all ranks."""
        return int(self._sum(int(np.count_nonzero(self._owned_pairs() & (self.cs.hist[:, H_BONDED] != 0.0)))))

    def n_contacts(self) -> int:
        """Pairs with positive overlap, over all ranks."""
        s, nl = self.local, self.cs.nlist
        mine = self._owned_pairs()
        d = s.x[nl.pj[mine]] - s.x[nl.pi[mine]]
        d -= s.box * np.floor(d / s.box + 0.5)
        gap = s.radius[nl.pi[mine]] + s.radius[nl.pj[mine]] - np.sqrt(np.sum(d * d, axis=1))
        return int(self._sum(int(np.count_nonzero(gap > 0))))

    # -- the whole set, gathered on every rank ----------------------------------------------
    def _gathered(self, *arrays):
        """Each array's rows of every rank, concatenated (rank order)."""
        return [np.concatenate(self.comm.allgather(np.ascontiguousarray(a))) for a in arrays]

    @property
    def state(self) -> ParticleState:
        """All particles, in gid order (a copy gathered on every rank; the ranks' own particles
        and ghosts are ``local``)."""
        own = self.own_idx
        gid, *rows = self._gathered(self.gid[own], *(getattr(self.local, k)[own] for k in PARTICLE_ROWS))
        order = np.argsort(gid, kind="stable")
        x, v, omega, image, radius, density = (a[order] for a in rows)
        return ParticleState(x, v, omega, radius, density, self.box, image)

    def _my_pairs(self):
        mine = self._owned_pairs()
        nl = self.cs.nlist
        return self.gid[nl.pi[mine]], self.gid[nl.pj[mine]], self.cs.hist[mine]

    def bonded_pairs(self) -> np.ndarray:
        """(M, 2) int64 bonded pairs i < j of all particles (gids), sorted."""
        gi, gj, hist = self._my_pairs()
        b = hist[:, H_BONDED] != 0.0
        gi, gj = self._gathered(gi[b], gj[b])
        order = np.lexsort((gj, gi))
        return np.stack([gi[order], gj[order]], axis=1)

    def get_history(self) -> dict:
        """The history of the whole set's list, as :meth:`DEMSystem.get_history` gives it."""
        gi, gj, hist = self._my_pairs()
        keys, hist = self._gathered(gi * self.n_global + gj, hist)
        order = np.argsort(keys, kind="stable")
        return {"keys": keys[order], "hist": hist[order]}
