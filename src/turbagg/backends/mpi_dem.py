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

**The particle step of the multiple-time-step loop** (:meth:`DistributedDEM.cover_flight`,
:meth:`DistributedDEM.substep_mask`, :meth:`DistributedDEM.advance_split`): the look-ahead
check of the list (the maxima reduced over the ranks; a widened skin widens the ghosts' halo
with it), the selection of the set to sub-step, and the collision sub-steps of that set with the exact
hand-over (:mod:`turbagg.particles.handover`) and the free flight of the others, under fixed
external loads, bit for bit the serial step: the members of the set and the loads of the
ghosts come from their owners, a pair of two members across a rank boundary is evaluated on
both sides, and a free particle reached by a member joins on every rank that holds it in the
same sub-step. The rows of a call (the set, the loads) travel with their particles when a
rebuild inside the sub-steps moves them (``carried``). The coupled stepper on ranks
(:mod:`turbagg.backends.mpi_stepper`) runs its particle steps so, and carries its own rows of a
fluid step (the impulse, the spreading positions) the same way.

**Start, observables and outputs.** A run holds the whole particle set on the root rank only,
and only while it starts or writes: the root builds it or reads it from a checkpoint
(:class:`RootSet`), and sends each rank its slab's particles and the rows of their pairs; the
outputs gather them there, in gid order, so a checkpoint is the serial one and resumes on any
number of ranks. The observables reduce over the ranks: counts exactly, energies and momenta
to round-off of the sum order. Built from a system that every rank holds, the decomposition
gathers the whole set on every rank instead (:attr:`DistributedDEM.gather_root`).
"""
from __future__ import annotations

import numpy as np
from mpi4py import MPI

from turbagg.coupling.mts import substep_mask
from turbagg.particles import integrator
from turbagg.particles.boundary import held_partner_hits, pairs_with_active
from turbagg.particles.contact.compose import H_BONDED
from turbagg.particles.contacts import ContactSet, adopt_list, check_scales, cover, scheduled_rebuild
from turbagg.particles.history import carry_rows, empty_history, match_keys, merge_history
from turbagg.particles.neighbors import build_neighbor_list, lookahead, needs_rebuild
from turbagg.particles.records import Loads, bodies, pair_arrays, pair_list
from turbagg.particles.state import ParticleState

from .mpi_domain import SlabDomain

__all__ = ["DistributedDEM", "HALO_FACTOR", "RootSet"]

#: The ghosts' halo in units of the neighbour list's cutoff (the largest listed separation at a
#: build): the margin above 1 only adds ghosts, and keeps a pair at the cutoff to round-off.
HALO_FACTOR = 1.01
#: Particle rows that travel with a particle, and those a ghost needs between rebuilds.
PARTICLE_ROWS = ("x", "v", "omega", "image", "radius", "density")
MOVING_ROWS = ("x", "v", "omega")
#: Pair rows that travel with a pair.
PAIR_ROWS = ("hist", "f_pair", "ti_pair", "tj_pair")


def _nonzero(pair_rows: dict, n_pairs: int) -> np.ndarray:
    """Mask of the pairs with a nonzero entry in any of their ``pair_rows`` (the pairs that
    travel: a pair without one starts from zero rows wherever it is listed)."""
    keep = np.zeros(n_pairs, dtype=bool)
    for a in pair_rows.values():
        keep |= np.any(a != 0.0, axis=1)
    return keep


class _Call:
    """What one :meth:`DistributedDEM.advance_split` call holds on the local particles, rebuilt
    after a rebuild moves them: the members (uint8), those of them owned (advanced here), the
    loads, the pairs of a member and a free particle (the hand-over's watch), and whether any
    rank has such a pair (else the watch is skipped)."""

    def __init__(self, dem):
        c = dem.carried
        self.dem = dem
        self.members = dem.local_rows(c["sub"])
        loads = dem.local_rows(np.concatenate([c["f_ext"], c["m_ext"]], axis=1))  # one exchange for both
        self.ld = Loads(np.ascontiguousarray(loads[:, :3]), np.ascontiguousarray(loads[:, 3:]), True)
        self._derive()

    def _derive(self):
        self.advanced = self.members & self.dem.active
        self.boundary = pairs_with_active(self.dem.cs.nlist, self.members, 1)
        self.watched = bool(self.dem.comm.allreduce(self.boundary.size, op=MPI.MAX))

    def grow(self, idx) -> None:
        """The particles ``idx`` (local) joined."""
        self.members[idx] = 1
        self._derive()


class RootSet:
    """A particle set held whole on the root rank only, as a run starts or resumes on ranks
    (the root built it, or read it from a checkpoint): :class:`DistributedDEM` sends each rank
    the particles of its slab and the rows of their pairs, so that no other rank ever holds the
    whole set.

    On every rank: the contact ``law`` and its ``backend``, the list's ``rebuild_every``, and,
    from the root, the box, the number of particles, the largest radius and the list's ``gap``
    and ``skin``. On the root: ``state`` (a :class:`~turbagg.particles.state.ParticleState`),
    ``pairs`` ((P, 2) gids i < j, sorted) and their ``pair_rows`` ({name: (P, ...)} of
    :data:`PAIR_ROWS`; a row left out is zero); None on the other ranks, where ``gap`` and
    ``skin`` are not read either. ``time`` and ``n_steps`` go on from the set's."""

    def __init__(self, comm, law, backend, state=None, gap=None, skin=None, rebuild_every: int = 0, pairs=None,
                 pair_rows=None, time: float = 0.0, n_steps: int = 0):
        self.law, self.backend, self.rebuild_every = law, backend, int(rebuild_every)
        self.time, self.n_steps = time, n_steps
        self.root = comm.Get_rank() == 0
        facts = None
        if self.root:
            self.rows = {k: getattr(state, k) for k in PARTICLE_ROWS}
            pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
            self.pairs = pairs
            self.pair_rows = {k: np.asarray(pair_rows[k]) if k in pair_rows else np.zeros((pairs.shape[0], 3))
                              for k in PAIR_ROWS}
            empty = {k: a[:0] for k, a in self.rows.items()}, {k: a[:0] for k, a in self.pair_rows.items()}
            facts = (state.box, state.n, float(state.radius.max(initial=0.0)), float(gap), float(skin), empty)
        self.box, self.n_particles, self.r_max, self.gap, self.skin, empty = comm.bcast(facts, root=0)
        if not self.root:  # rows of the shapes and types of the root's, and none of them
            self.rows, self.pair_rows = empty
            self.pairs = np.zeros((0, 2), dtype=np.int64)

    @classmethod
    def of_system(cls, comm, system) -> "RootSet":
        """The set of a :class:`~turbagg.particles.system.DEMSystem` that every rank holds the
        same: its state, list parameters, history and last pair results (rank 0's copy is
        sent)."""
        cs = system.contacts
        pairs = np.column_stack([cs.nlist.pi, cs.nlist.pj])
        return cls(comm, system.law, system.backend, system.state, cs.gap, cs.skin, cs.rebuild_every, pairs,
                   {k: getattr(cs, k) for k in PAIR_ROWS}, system.time, system.n_steps)

    @classmethod
    def of_history(cls, comm, law, backend, state=None, gap=None, skin=None, keys=None, hist=None) -> "RootSet":
        """The set of ``state`` with the pair history ``keys`` (i N + j, strictly increasing,
        as :func:`~turbagg.particles.contacts.history_rows` checks them) and ``hist``, all on
        the root, as a checkpoint holds them (None: no history yet)."""
        pairs, rows = None, None
        if comm.Get_rank() == 0:
            keys = np.zeros(0, dtype=np.int64) if keys is None else keys
            hist = empty_history(0) if hist is None else hist
            pairs, rows = np.column_stack([keys // max(state.n, 1), keys % max(state.n, 1)]), {"hist": hist}
        return cls(comm, law, backend, state, gap, skin, 0, pairs, rows)

    def scatter(self, domain):
        """(gid, rows, pairs, pair_rows) on each rank of ``domain``: its owned particles (those
        whose centres its slab holds, sorted by gid) with their rows, and the pairs with one of
        them (sorted) with theirs, sent from the root. A pair whose rows are all zero stays
        behind: a pair listed without rows starts from zero rows, as it would with them."""
        rows, pairs, pair_rows = self.rows, self.pairs, self.pair_rows
        keep = _nonzero(pair_rows, pairs.shape[0])
        pairs, pair_rows = pairs[keep], {k: a[keep] for k, a in pair_rows.items()}
        x = rows["x"]
        pairs, pair_rows = domain.send_pairs(pairs, pair_rows, domain.owner(x[pairs[:, 0]]),
                                             domain.owner(x[pairs[:, 1]]))
        gid, rows = domain.migrate(np.arange(x.shape[0], dtype=np.int64), x, rows)
        return gid, rows, pairs, pair_rows


class DistributedDEM:
    """The particles of ``source`` decomposed in the slabs of ``domain`` along x (default: equal
    slabs), with its law, skin, rebuild schedule and history (module docstring). ``source``: a
    :class:`RootSet`, whose particles the root holds, or a
    :class:`~turbagg.particles.system.DEMSystem` of the whole set that every rank holds the
    same. The whole set is gathered where it came from (:attr:`gather_root`): on the root
    alone for a :class:`RootSet` (a run, whose root writes the outputs), on every rank for a
    system. ``reach``: a distance within which each owned particle must see every other
    particle besides its contacts (the ball of the local volume fraction in a coupled run); the
    ghosts' halo covers it."""

    def __init__(self, comm, source, domain=None, reach: float = 0.0):
        #: whether :attr:`state`, :meth:`bonded_pairs`, :meth:`get_history` and
        #: :meth:`in_gid_order` gather the whole set on the root alone (None on the other ranks)
        self.gather_root = isinstance(source, RootSet)
        src = source if self.gather_root else RootSet.of_system(comm, source)
        self.comm, self.law, self.backend = comm, src.law, src.backend
        self.gap, self.skin, self.rebuild_every = src.gap, src.skin, src.rebuild_every
        self.box, self.n_particles, self.r_max = src.box, src.n_particles, src.r_max
        self.domain = domain or SlabDomain.equal(comm, self.box)
        self.reach = float(reach)
        self.time, self.n_steps = src.time, src.n_steps
        self._no_loads = integrator._external_loads(None, None, 0)
        self.cs = None
        #: rows of the owned particles (in their order, ``gid[own_idx]``) that travel with them
        #: when they change rank: the per-call rows of :meth:`advance_split`
        self.carried: dict[str, np.ndarray] = {}
        self._install(*src.scatter(self.domain))

    @property
    def halo(self) -> float:
        """The ghosts' reach: :data:`HALO_FACTOR` times the list's cutoff 2 r_max + gap + skin, or
        times ``reach`` + skin where that is larger (a particle within ``reach`` of an owned one
        between two rebuilds was within ``reach`` + skin of the slab at the last: each moved at
        most half the skin)."""
        return HALO_FACTOR * (max(2.0 * self.r_max + self.gap, self.reach) + self.skin)

    @property
    def contacts(self) -> ContactSet:
        """The contact set of the local particles (as :attr:`DEMSystem.contacts`)."""
        return self.cs

    # -- the local particles ----------------------------------------------------------------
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
        self.own_row = np.full(order.size, -1, dtype=np.int64)  # local index -> owned row (-1: a ghost)
        self.own_row[self.own_idx] = np.arange(gid.size)
        self._sent = self.own_idx[self.ghosts.send_idx]  # the local rows that are ghosts elsewhere
        self.active = np.zeros(order.size, dtype=np.uint8)
        self.active[self.own_idx] = 1
        local = {k: np.concatenate([rows[k], ghost_rows[k]])[order] for k in PARTICLE_ROWS}
        self.local = ParticleState(local["x"], local["v"], local["omega"], local["radius"], local["density"],
                                   self.box, local["image"])
        self.masses = integrator.mass_terms(self.local)
        new = build_neighbor_list(self.local.x, self.local.radius, self.box, self.gap, self.skin)
        old_keys = pairs[:, 0] * self.n_particles + pairs[:, 1]
        new_keys = self.gid[new.pi] * self.n_particles + self.gid[new.pj]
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
        if self.cs is not None:  # the counts go on across the rebuilds, which change no result
            cs.n_rebuilds, cs.n_evaluations = self.cs.n_rebuilds, self.cs.n_evaluations
            cs.current = self.cs.current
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

    def refresh_ghosts(self) -> None:
        """The ghosts' x, v and Omega from their owners (after the owned ones were changed or
        moved outside a step: a free flight, the start's velocities)."""
        self._forward()

    def redistribute(self) -> None:
        """Rebuild now (:meth:`_redistribute`), every rank together: a rebuild changes no
        result of the particles."""
        self._redistribute()

    def _redistribute(self) -> None:
        """The rebuild of the module docstring."""
        self._forward()
        s, cs, d = self.local, self.cs, self.domain
        nl = cs.nlist
        rows = {k: getattr(cs, k) for k in PAIR_ROWS}
        send = np.flatnonzero(self._owned_pairs() & _nonzero(rows, nl.n_pairs))
        pi, pj = nl.pi[send], nl.pj[send]
        pairs, pair_rows = d.send_pairs(np.column_stack([self.gid[pi], self.gid[pj]]),
                                        {k: a[send] for k, a in rows.items()}, d.owner(s.x[pi]), d.owner(s.x[pj]))
        own = self.own_idx
        rows = {k: getattr(s, k)[own] for k in PARTICLE_ROWS}
        rows.update({("carried", k): a for k, a in self.carried.items()})
        gid, moved = d.migrate(self.gid[own], s.x[own], rows)
        for k in self.carried:  # in place: a caller may hold the dict
            self.carried[k] = moved.pop(("carried", k))
        self._install(gid, moved, pairs, pair_rows)

    # -- stepping ---------------------------------------------------------------------------
    def _rebuild_due(self, d2_max=None, mask=None) -> bool:
        """The serial rebuild rule, decided together: the schedule, or an owned particle (of
        ``mask``, default all) that moved more than half the skin (``d2_max``: the largest
        squared displacement after a drift, else measured here)."""
        cs = self.cs
        if scheduled_rebuild(cs):
            return True
        if d2_max is None:
            moved = needs_rebuild(cs.nlist, self.local.x, self.box, self.active if mask is None else mask)
        else:
            moved = d2_max > (0.5 * cs.nlist.skin) ** 2
        return bool(self.comm.allreduce(bool(moved), op=MPI.LOR))

    def _records(self):
        return bodies(self.local, *self.masses), pair_list(self.cs.nlist), pair_arrays(self.cs)

    def _pair_eval(self, dt: float, members=None) -> None:
        """The pair loop: every pair with an owned particle, the ghosts as obstacles; or, given
        ``members`` (uint8, local), the pairs of two members, the others absent."""
        b, pl, pa = self._records()
        check_scales(self.cs)
        if members is None:
            self.law.pair_loop_cached(b, self.box, pl, self.active, pa, dt, True)
        else:
            self.law.pair_loop_cached(b, self.box, pl, members, pa, dt, False)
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

    # -- the split particle step of the multiple-time-step loop ------------------------------
    def local_rows(self, owned: np.ndarray) -> np.ndarray:
        """Rows (n_local, ...) of every local particle from rows of the owned ones (in their
        order): the owned rows, and the ghosts' from their owners."""
        owned = np.ascontiguousarray(owned)
        out = np.empty((self.gid.size,) + owned.shape[1:], dtype=owned.dtype)
        out[self.own_idx] = owned
        out[self.ghost_idx] = self.ghosts.forward(owned)[0]
        return out

    def cover_flight(self, accel, dt_p: float, safety: float, margin: float):
        """:func:`turbagg.particles.contacts.cover_flight` on the ranks, the same decision and
        skin as the serial one (the maxima of the look-ahead reduced over the ranks): rebuild,
        widening the skin first where the flight needs it, when a pair missing from the lists
        could come within ``margin`` of contact over ``dt_p``. ``accel``: the owned particles'
        accelerations. Returns (rebuilt, widened)."""
        s, own = self.local, self.own_idx
        total, reach = lookahead(s.x[own], self.cs.nlist.x_ref[own], s.v[own], np.asarray(accel, dtype=np.float64),
                                 self.box, dt_p, safety)
        both = np.array([total, reach])
        self.comm.Allreduce(MPI.IN_PLACE, both, op=MPI.MAX)
        return cover(self, float(both[0]), float(both[1]), margin, self._redistribute)

    def substep_mask(self, accel, dt_p: float, delta_sep: float, safety: float):
        """:func:`turbagg.coupling.mts.substep_mask` on the ranks: the owned particles (bool,
        in their order) that take the collision sub-steps, and the late contacts, over all
        ranks. ``accel``: the owned particles' fluid accelerations. Each owned particle's flag
        is the serial one: its listed pairs are all in the local list, evaluated from the same
        bits (the ghosts' states and accelerations from their owners)."""
        s, cs = self.local, self.cs
        self._forward()  # the ghosts as their owners left them after the last step
        a = self.local_rows(np.asarray(accel, dtype=np.float64))
        pi, pj, bonded = cs.nlist.pi, cs.nlist.pj, cs.hist[:, H_BONDED]
        first, second = self._owned_pairs(), self.active[pj] != 0
        # the pairs this rank speaks for (their late contacts are counted once over the ranks),
        # then the other pairs of an owned particle; pairs of two ghosts are left out
        def select(take):
            mask = np.empty(s.n, dtype=np.uint8)
            _, late = substep_mask(pi[take], pj[take], bonded[take], s.x, s.v, a, s.radius, s.box, dt_p, delta_sep,
                                   safety, mask)
            return mask[self.own_idx] != 0, late

        spoken, late = select(first)
        rest, _ = select(second & ~first)
        return spoken | rest, int(self._sum(late))

    def advance_split(self, sub, n_c: int, dt_p: float, f_ext=None, m_ext=None, reuse_forces=False) -> dict:
        """:func:`turbagg.particles.handover.advance_split` (the exact hand-over, ``"join"``)
        on the ranks, bit for bit the serial step of the whole set: the owned particles of
        ``sub`` (bool, in their order) take ``n_c`` sub-steps of ``dt_p / n_c`` with contacts
        and the others one free-flight step of ``dt_p``, under the owned particles' fixed loads
        ``f_ext``, ``m_ext`` ((N_own, 3) or None).

        The ghosts' membership and loads come from their owners. Each sub-step drifts the
        owned members, refreshes the ghosts, and checks every listed pair of a member and a
        free particle at the free one's flight position, on every rank that lists it (the same
        bits on each). A free particle found in range joins wherever it is held: its owner
        finds it (every pair of an owned particle is in its owner's list) and tells every copy,
        and the ranks check again until none finds another (:meth:`_join`; a join found only
        through a particle that joined on another rank needs that round). The pairs of two members
        are then evaluated, on both sides of a rank boundary. A rebuild moves the per-call rows
        with their particles (``carried``).

        Returns the counts of :func:`~turbagg.particles.handover.advance_split` over all ranks
        (``rebuilds``, ``added``; the hand-over counts of ``"count"`` are 0), and ``sub``: the
        grown mask of the owned particles after the step (a rebuild may change which particles
        a rank owns: read ``own_idx`` and ``carried`` afterwards)."""
        n_c = int(n_c)
        dt = dt_p / n_c
        integrator._check_dt(dt)
        n_own = self.own_idx.size
        sub = np.asarray(sub)
        if sub.dtype != np.bool_ or sub.shape != (n_own,):
            raise ValueError(f"sub must be a boolean mask of the {n_own} owned particles")
        self.carried.update(sub=sub.astype(np.uint8), joined=np.zeros(n_own, dtype=np.uint8),
                            f_ext=integrator._load(f_ext, n_own, "f_ext"), m_ext=integrator._load(m_ext, n_own, "m_ext"))
        try:
            rebuilds = self._split(n_c, dt_p, reuse_forces)
            out = {"rebuilds": rebuilds, "added": int(self._sum(int(np.count_nonzero(self.carried["joined"])))),
                   "frozen_contacts": 0, "missed_contacts": 0, "sub": self.carried["sub"] != 0}
        finally:
            for k in ("sub", "joined", "f_ext", "m_ext"):
                self.carried.pop(k, None)
        return out

    def _split(self, n_c: int, dt_p: float, reuse_forces: bool) -> int:
        """The sub-steps of :meth:`advance_split` (``integrator.advance`` with held particles
        in flight, then the free flight); returns the rebuilds."""
        dt = dt_p / n_c
        rebuilds = 0
        if not self._sum(int(np.count_nonzero(self.carried["sub"]))):  # free flight alone
            c, own = self.carried, self.own_idx  # the owned particles' loads; the ghosts' are not read
            f, m = np.zeros((self.gid.size, 3)), np.zeros((self.gid.size, 3))
            f[own], m[own] = c["f_ext"], c["m_ext"]
            b, _, _ = self._records()
            integrator.free_flight_kernel(b, Loads(f, m, True), self.active, dt_p, self.box)
            return rebuilds
        call = _Call(self)
        if self._rebuild_due(mask=call.advanced):  # the opening list check of advance
            self._redistribute()
            rebuilds += 1
            call = _Call(self)
        else:
            self._forward()
        if not (reuse_forces and self.cs.current):
            self._pair_eval(0.0, call.members)  # forces at the current state, springs frozen
        self.cs.current = False
        for s in range(n_c):
            b, pl, pa = self._records()
            d2 = integrator.gather_kick_drift(pl, pa, b, call.ld, call.advanced, dt, self.box, s > 0, True)
            if self._rebuild_due(self.comm.allreduce(d2, op=MPI.MAX)):
                self._redistribute()
                rebuilds += 1
                call = _Call(self)
            else:
                self._forward()
            if call.watched:
                self._join(call, (s + 1) * dt, dt)
            self._pair_eval(dt, call.members)
        b, pl, pa = self._records()
        integrator.gather_kick_drift(pl, pa, b, call.ld, call.advanced, dt, self.box, n_c > 0, False)
        free = ((call.members == 0) & (self.active != 0)).astype(np.uint8)
        integrator.free_flight_kernel(b, call.ld, free, dt_p, self.box)
        self.cs.current = True
        return rebuilds

    def _join(self, call, t: float, dt: float) -> None:
        """The hand-over at time ``t`` of the call (module docstring of
        :mod:`turbagg.particles.handover`): free particles within contact range of a member at
        their flight position join, in their flight state, and their own pairs are checked in
        turn, until no rank finds another. ``call`` and the carried ``sub`` and ``joined`` rows
        are updated in place."""
        while True:
            b, pl, _ = self._records()
            members = call.members
            touched = np.zeros(members.size, dtype=np.uint8)
            if call.boundary.size:
                held_partner_hits(call.boundary, pl, members, b, call.ld, self.box, t, False, touched)
            touched &= members == 0
            if not self._sum(int(np.count_nonzero(touched))):
                return
            # the owners decide (every pair of an owned particle is in its owner's list, with the
            # ghosts' states and membership as their owners have them) and tell every copy
            new = self.local_rows(touched[self.own_idx])
            idx = np.flatnonzero(new)
            integrator.join_in_flight(idx, b, call.ld, t, dt, self.box)
            rows = self.own_row[idx]
            rows = rows[rows >= 0]
            self.carried["sub"][rows] = 1
            self.carried["joined"][rows] = 1
            call.grow(idx)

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

    def first_nonfinite(self):
        """(name, gid) of the first of x, v, Omega with a non-finite value and its first such
        particle, over all ranks (as :meth:`DEMSystem.first_nonfinite`); None when all are
        finite."""
        s, own = self.local, self.own_idx
        for name in ("x", "v", "omega"):
            bad = ~np.isfinite(getattr(s, name)[own]).all(axis=1)
            first = int(self.gid[own][np.argmax(bad)]) if bad.any() else self.n_particles
            first = self.comm.allreduce(first, op=MPI.MIN)
            if first < self.n_particles:
                return name, first
        return None

    def n_contacts(self) -> int:
        """Pairs with positive overlap, over all ranks."""
        s, nl = self.local, self.cs.nlist
        mine = self._owned_pairs()
        d = s.x[nl.pj[mine]] - s.x[nl.pi[mine]]
        d -= s.box * np.floor(d / s.box + 0.5)
        gap = s.radius[nl.pi[mine]] + s.radius[nl.pj[mine]] - np.sqrt(np.sum(d * d, axis=1))
        return int(self._sum(int(np.count_nonzero(gap > 0))))

    # -- the whole set, gathered ------------------------------------------------------------
    def _gathered(self, *arrays):
        """Each array's rows of every rank, concatenated (rank order), on every rank; on the
        root alone where :attr:`gather_root` (None for each on the others)."""
        if not self.gather_root:
            return [np.concatenate(self.comm.allgather(np.ascontiguousarray(a))) for a in arrays]
        got = [self.comm.gather(np.ascontiguousarray(a), root=0) for a in arrays]  # one at a time
        return [None if g is None else np.concatenate(g) for g in got]

    def in_gid_order(self, *owned):
        """Rows of the owned particles (each array in their order) of every rank, gathered in
        gid order: the whole set's rows (on every rank, or on the root: :attr:`gather_root`)."""
        gid, *rows = self._gathered(self.gid[self.own_idx], *owned)
        if gid is None:
            return rows
        order = np.argsort(gid, kind="stable")
        return [a[order] for a in rows]

    @property
    def state(self) -> ParticleState | None:
        """All particles, in gid order (a copy gathered on every rank, or on the root:
        :attr:`gather_root`; the ranks' own particles and ghosts are ``local``)."""
        own = self.own_idx
        x, v, omega, image, radius, density = self.in_gid_order(*(getattr(self.local, k)[own] for k in PARTICLE_ROWS))
        return None if x is None else ParticleState(x, v, omega, radius, density, self.box, image)

    def _my_pairs(self):
        mine = self._owned_pairs()
        nl = self.cs.nlist
        return self.gid[nl.pi[mine]], self.gid[nl.pj[mine]], self.cs.hist[mine]

    def bonded_pairs(self) -> np.ndarray | None:
        """(M, 2) int64 bonded pairs i < j of all particles (gids), sorted (gathered as
        :attr:`state`)."""
        gi, gj, hist = self._my_pairs()
        b = hist[:, H_BONDED] != 0.0
        gi, gj = self._gathered(gi[b], gj[b])
        if gi is None:
            return None
        order = np.lexsort((gj, gi))
        return np.stack([gi[order], gj[order]], axis=1)

    def get_history(self) -> dict | None:
        """The history of the whole set's list, as :meth:`DEMSystem.get_history` gives it
        (gathered as :attr:`state`)."""
        gi, gj, hist = self._my_pairs()
        keys, hist = self._gathered(gi * self.n_particles + gj, hist)
        if keys is None:
            return None
        order = np.argsort(keys, kind="stable")
        return {"keys": keys[order], "hist": hist[order]}
