"""The DEM on the cuda backend: the particles held on the device by the coupled stepper
(:class:`DeviceSet`), and ``advance``, ``free_flight`` and the split particle step for every
other caller. The collision sub-steps, the hand-over's watch and joins, the rebuilds of the
neighbour list and the free flight run on the device (:mod:`turbagg.backends.cuda_particles`,
:mod:`turbagg.backends.cuda_neighbors`).

:class:`DeviceSet` is the cuda backend's :class:`turbagg.particles.held.HeldSet` (``hold`` of
the entry's particle kernels): made, it copies the state, the list and the contact arrays to
the device; its look-ahead (:func:`turbagg.particles.contacts.cover_flight`, each particle's
:func:`~turbagg.particles.neighbors.flight_reach` on the device and the two maxima read
back), its list check at a call's start (:func:`~turbagg.particles.contacts.update_list`, the
displacements on the device), its listed pairs and its split step work on those arrays; and
:meth:`DeviceSet.settle` copies the state, the history, the pair results and the forces back
to the host, with the list where it was rebuilt. The contact set's counters (evaluations,
rebuilds, the skin) stay on the host. So once settled (before every output and checkpoint of
a run) the ContactSet and the ParticleState are the CPU's, and a checkpoint is the same on
both backends.
:func:`make_advance` returns a function with the contract of
:func:`turbagg.particles.integrator.advance`, both for held particles as obstacles (every
DEM-only run) and in free flight with a :class:`~turbagg.particles.boundary.BoundaryWatch`:
the list check on the host, then one hold, the sub-steps and one settle.
:func:`make_free_flight` has the contract of :func:`~turbagg.particles.integrator.free_flight`;
the split step of those two is :func:`turbagg.particles.handover.make_advance_split`.

The sub-steps (:func:`_substeps`), in the CPU's order: the opening evaluation, then per
sub-step the particle pass (closing kick, opening kick, drift, displacement), the rebuild test
on the largest displacement (a rebuild builds the new list and carries the history and the
pair results by key on the device, :func:`turbagg.backends.cuda_neighbors.rebuild_pairs`: the
CPU's list and rows; the pairs' constants are computed on the host), the watch of the boundary
pairs at the held partners' free-flight positions (their indices selected on the device in
ascending order, as :func:`turbagg.particles.boundary.pairs_with_active` does), the joins of
the partners found (:func:`turbagg.particles.integrator.join_one`), repeated until no new
partner is found, and the pair kernel. A partner not yet sub-stepped is marked only by a hit at
its free-flight position, and every marked partner joins before the sub-step's pair kernel, so
a watch with no such hit (nearly every sub-step) skips the search for new partners and its
synchronisation: the device is read twice per sub-step, for the largest displacement and for
the watch's counts.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from turbagg.particles import integrator
from turbagg.particles.contact.compose import H_BONDED
from turbagg.particles.contacts import check_scales, cover, scheduled_rebuild, update_list
from turbagg.particles.handover import HANDOVER
from turbagg.particles.held import HeldSet
from turbagg.particles.records import Loads, bodies, pair_arrays, pair_list

from . import cuda_neighbors, cuda_particles

__all__ = ["DeviceSet", "make_advance", "make_free_flight"]


class _Transfer:
    """Records and state between the host and the entry's device arrays."""

    def __init__(self, entry):
        self.xp, self.up_array, self.down_array = entry.xp(), entry.to_device, entry.to_host

    def up(self, rec):
        """A copy of the record or the NeighborList ``rec`` with its arrays on the device."""
        if dataclasses.is_dataclass(rec):
            return dataclasses.replace(rec, **self._arrays(rec, self.up_array))
        return type(rec)(*(self.up_array(a) if isinstance(a, np.ndarray) else a for a in rec))

    @staticmethod
    def _arrays(nl, copy):
        return {f.name: copy(getattr(nl, f.name)) for f in dataclasses.fields(nl)
                if not isinstance(getattr(nl, f.name), (int, float))}

    def down_state(self, state, b):
        for name in ("x", "v", "omega", "image"):
            getattr(state, name)[...] = self.down_array(getattr(b, name))

    def down_pairs(self, cs, nl, pa, relisted):
        """The contact set's arrays from the device ``pa``; where the list was rebuilt on the
        device (``relisted``), its list ``nl`` and the arrays on it replace the host's."""
        names = ("hist", "scales", "f_pair", "ti_pair", "tj_pair")
        if relisted:
            cs.nlist = dataclasses.replace(nl, **self._arrays(nl, self.down_array))
            for name in names:
                setattr(cs, name, self.down_array(getattr(pa, name)))
        else:
            for name in names[:1] + names[2:]:
                getattr(cs, name)[...] = self.down_array(getattr(pa, name))
        cs.force[...] = self.down_array(pa.force)
        cs.torque[...] = self.down_array(pa.torque)


def _boundary(xp, pl, act):
    """Indices (ascending) of the listed pairs with exactly one active endpoint."""
    return xp.flatnonzero((act[pl.pi] != 0) != (act[pl.pj] != 0))


class DeviceSet(HeldSet):
    """The particles ``state`` and their ``contacts`` on the device of the cuda entry
    ``entry``, with the mass terms ``masses`` (:class:`turbagg.particles.held.HeldSet`, whose
    methods these are on the device; module docstring).

    Made, it copies the state (as :class:`~turbagg.particles.records.Bodies`), the list and the
    contact arrays up; :meth:`settle` copies the state, the history, the pair results and the
    forces back, with the list where it was rebuilt. In between the host's arrays are stale;
    the contact set's counters (evaluations, rebuilds, the skin) stay on the host and are
    current."""

    def __init__(self, entry, state, contacts, masses):
        super().__init__(None, None, state, contacts, masses)
        tr = self._tr = _Transfer(entry)
        self.xp = tr.xp
        check_scales(contacts)
        self.b = tr.up(bodies(state, *masses))
        self.nl, self.relisted = tr.up(contacts.nlist), False
        self.pl, self.pa = pair_list(self.nl), tr.up(pair_arrays(contacts))
        self._disp2 = self.xp.zeros(state.n)
        self._reach = self.xp.zeros((state.n, 2))
        self._scales_of = cuda_neighbors.scales_on_host(state.radius, contacts.law.params, tr.down_array,
                                                        tr.up_array)

    x = property(lambda self: self.b.x)
    v = property(lambda self: self.b.v)
    omega = property(lambda self: self.b.omega)
    radius = property(lambda self: self.b.radius)
    mass = property(lambda self: self.b.mass)

    # -- the list -------------------------------------------------------------------------
    def relist(self) -> None:
        """Rebuild the list on the device with the contact set's gap and skin, carrying the
        history and the pair results (:func:`turbagg.particles.contacts.rebuild`)."""
        cs = self.contacts
        self.nl, self.pl, self.pa = cuda_neighbors.rebuild_pairs(self.xp, self.b.x, self.b.radius, self.state.box,
                                                                 cs.gap, cs.skin, self.nl, self.pa, self._scales_of)
        self.relisted = True
        cs.n_rebuilds += 1
        cs._since_rebuild = 0

    def update_list(self, act) -> bool:
        """:func:`turbagg.particles.contacts.update_list` for the active mask ``act``."""
        half_skin = 0.5 * self.nl.skin
        if scheduled_rebuild(self.contacts) or cuda_particles.max_displacement(
                self.b.x, self.pl.x_ref, self.state.box, act, self._disp2) > half_skin:
            self.relist()
            return True
        return False

    def cover_flight(self, accel, dt_p: float, safety: float, margin: float) -> tuple[bool, bool]:
        total, reach = cuda_particles.lookahead(self.b.x, self.pl.x_ref, self.b.v, accel, self.state.box, dt_p,
                                                safety, self._reach)
        return cover(self.contacts, total, reach, margin, self.relist)

    def listed_pairs(self):
        return self.nl.pi, self.nl.pj, self.xp.ascontiguousarray(self.pa.hist[:, H_BONDED])

    # -- the steps ------------------------------------------------------------------------
    def advance_all(self, n_c: int, dt_c: float, f_ext, m_ext, reuse_forces: bool = False) -> None:
        act = self.xp.ones(self.state.n, dtype=np.uint8)
        self.update_list(act)
        _substeps(self, act, Loads(f_ext, m_ext, True), n_c, dt_c, True, None, reuse_forces, [0, 0])

    def advance_split(self, sub, n_c: int, dt_p: float, f_ext, m_ext, reuse_forces: bool = False,
                      handover: str = "join") -> dict:
        if handover not in HANDOVER:
            raise ValueError(f"handover must be one of {sorted(HANDOVER)}, got {handover!r}")
        xp, n = self.xp, self.state.n
        ld = Loads(f_ext, m_ext, True)
        out = {"rebuilds": 0, "added": 0, "frozen_contacts": 0, "missed_contacts": 0}
        n_sub = int(xp.count_nonzero(sub))
        if n_sub:
            join = handover == "join"
            act, touched, found = sub.copy(), xp.zeros(n, dtype=np.uint8), [0, 0]
            rebuilds = int(self.update_list(act))
            out["rebuilds"] = rebuilds + _substeps(self, act, ld, n_c, dt_p / n_c, not join, touched, reuse_forces,
                                                   found)
            if join:
                out["added"] = int(xp.count_nonzero(touched))
                sub |= touched
                n_sub += out["added"]
            else:
                out["frozen_contacts"], out["missed_contacts"] = found
        if n_sub < n:
            cuda_particles.free_flight(self.b, ld, (sub == 0).astype(np.uint8), dt_p, self.state.box)
        out["substepped"] = n_sub
        return out

    def settle(self) -> None:
        """Copy the state and the contact set back to the host (see the class)."""
        self._tr.down_state(self.state, self.b)
        self._tr.down_pairs(self.contacts, self.nl, self.pa, self.relisted)


def _substeps(d, act, ld, k, dt, obstacles, touched, reuse_forces, found) -> int:
    """``k`` sub-steps of ``dt`` of the active particles ``act`` of the DeviceSet ``d`` under the
    loads ``ld`` (device arrays; module docstring), the held particles as obstacles or, with
    ``touched`` (uint8 (N,), on the device), in flight and watched; ``found`` += the boundary
    pairs in range at the held and at the free-flight positions. Returns the rebuilds."""
    xp, cs, box = d.xp, d.contacts, d.state.box
    law, rebuilds = cs.law, 0

    def evaluate(step_dt):
        cuda_particles.pairs(law, d.b, box, d.pl, act, d.pa, step_dt, obstacles)
        cs.n_evaluations += 1
        cs._since_rebuild += 1

    def look(boundary, t):
        """The watch at sub-step time t; returns the partners' hits at their free-flight
        positions (in flight, each such hit marks a partner not yet sub-stepped)."""
        if not boundary.shape[0]:
            return 0
        h, g = cuda_particles.partner_hits(boundary, d.pl, act, d.b, ld, box, t, obstacles, touched, xp)
        found[0] += h
        found[1] += g
        return g

    if not (reuse_forces and cs.current):  # forces at the current state, springs frozen
        evaluate(0.0)
    cs.current = False
    watch = touched is not None
    boundary = _boundary(xp, d.pl, act) if watch else None
    for s in range(k):
        m2 = cuda_particles.gather_kick_drift(d.pl, d.pa, d.b, ld, act, dt, box, s > 0, True, d._disp2)
        if m2 > (0.5 * d.nl.skin) ** 2 or scheduled_rebuild(cs):  # the skin the list was built with (neighbors.py)
            d.relist()
            rebuilds += 1
            if watch:
                boundary = _boundary(xp, d.pl, act)
        if watch:
            t = (s + 1) * dt  # the drift of sub-step s is done; its pair evaluation is not
            hits = look(boundary, t)
            while hits and not obstacles:  # join the partners found, then watch the pairs they bring
                new = xp.flatnonzero((touched != 0) & (act == 0))
                if new.shape[0] == 0:
                    break
                cuda_particles.join(new, d.b, ld, t, dt, box)
                act[new] = 1
                boundary = _boundary(xp, d.pl, act)
                hits = look(boundary, t)
        evaluate(dt)
    cuda_particles.gather_kick_drift(d.pl, d.pa, d.b, ld, act, dt, box, k > 0, False, d._disp2)
    cs.current = True
    return rebuilds


def make_advance(entry):
    """``advance`` on the arrays of the cuda entry ``entry`` (module docstring)."""

    def advance(state, subset, k, dt, f_ext, m_ext, contacts, masses=None, reuse_forces=False, held="obstacles",
                watch=None):
        """:func:`turbagg.particles.integrator.advance` with its sub-steps on the device
        (module docstring)."""
        if k < 0 or int(k) != k:
            raise ValueError(f"k must be a non-negative integer, got {k}")
        integrator._check_dt(dt)
        if held not in integrator.HELD:
            raise ValueError(f"held must be one of {sorted(integrator.HELD)}, got {held!r}")
        obstacles = held == "obstacles"
        if not obstacles and watch is None:
            raise ValueError('held="flight" needs a watch (BoundaryWatch) to report the particles that joined')
        n, cs = state.n, contacts
        if watch is not None and watch.touched.shape != (n,):
            raise ValueError(f"watch must be a BoundaryWatch for {n} particles")
        active = integrator.active_mask(n, subset)
        loads = integrator._external_loads(f_ext, m_ext, n)
        rebuilds = int(update_list(cs, state, active))
        d = DeviceSet(entry, state, cs, integrator._mass_terms(state, masses))
        up = d._tr.up_array
        touched, found = None if watch is None else up(watch.touched), [0, 0]
        rebuilds += _substeps(d, up(active), d._tr.up(loads), int(k), dt, obstacles, touched, reuse_forces, found)
        d.settle()
        if watch is not None:
            watch.touched[...] = d._tr.down_array(touched)
            watch.held += found[0]
            watch.flight += found[1]
        return rebuilds

    return advance


def make_free_flight(entry):
    """``free_flight`` on the arrays of the cuda entry ``entry``
    (:func:`turbagg.particles.integrator.free_flight`)."""
    tr = _Transfer(entry)

    def free_flight(state, subset, dt, f_ext, m_ext, masses=None):
        n = state.n
        integrator._check_dt(dt)
        active = integrator.active_mask(n, subset)
        ld = tr.up(integrator._external_loads(f_ext, m_ext, n))
        b = tr.up(bodies(state, *integrator._mass_terms(state, masses)))
        cuda_particles.free_flight(b, ld, tr.up_array(active), dt, state.box)
        tr.down_state(state, b)

    return free_flight
