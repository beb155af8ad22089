"""The DEM's ``advance``, ``free_flight`` and split particle step on the cuda backend: the
collision sub-steps, the hand-over's watch and joins, the rebuilds of the neighbour list
within them and the free flight on the device (:mod:`turbagg.backends.cuda_particles`,
:mod:`turbagg.backends.cuda_neighbors`).

:func:`make_advance` returns a function with the contract of
:func:`turbagg.particles.integrator.advance`, both for held particles as obstacles (every
DEM-only run) and in free flight with a :class:`~turbagg.particles.boundary.BoundaryWatch`
(the exact hand-over of the multiple-time-step loop, :mod:`turbagg.particles.handover`);
:func:`make_free_flight` that of :func:`~turbagg.particles.integrator.free_flight`. The split
step is :func:`turbagg.particles.handover.make_advance_split` of the two.

One call of ``advance``: the list is checked and rebuilt on the host as on the CPU; the
particles, the list and the contact arrays are copied to the device; the opening evaluation
and the ``k`` sub-steps run there in the CPU's order. Per sub-step: the particle pass (closing
kick, opening kick, drift, displacement), the rebuild test on the largest displacement (a
rebuild builds the new list and carries the history and the pair results by key on the
device, :func:`turbagg.backends.cuda_neighbors.rebuild_pairs`: the CPU's list and rows; the
pairs' constants are computed on the host), the watch of the boundary pairs at the held
partners' free-flight positions (their indices selected on the device in ascending order, as
:func:`turbagg.particles.boundary.pairs_with_active` does), the joins of the partners found
(:func:`turbagg.particles.integrator.join_one`), repeated until no new partner is found, and
the pair kernel. A partner not yet sub-stepped is marked only by a hit at its free-flight
position, and every marked partner joins before the sub-step's pair kernel, so a watch with no
such hit (nearly every sub-step) skips the search for new partners and its synchronisation:
the device is read twice per sub-step, for the largest displacement and for the watch's
counts. At the end the state, the history, the pair results and the forces come back to the
host, with the list where it was rebuilt, where outputs, checkpoints and the next call find
them.
So between calls the ContactSet and the ParticleState are the CPU's, and a checkpoint is the
same on both backends.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from turbagg.particles import integrator
from turbagg.particles.contacts import check_scales, update_list
from turbagg.particles.records import bodies, pair_arrays, pair_list

from . import cuda_neighbors, cuda_particles

__all__ = ["make_advance", "make_free_flight"]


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


def make_advance(entry):
    """``advance`` on the arrays of the cuda entry ``entry`` (module docstring)."""
    tr = _Transfer(entry)
    xp = tr.xp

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
        k, n, cs = int(k), state.n, contacts
        if watch is not None and watch.touched.shape != (n,):
            raise ValueError(f"watch must be a BoundaryWatch for {n} particles")
        active = integrator.active_mask(n, subset)
        ld = tr.up(integrator._external_loads(f_ext, m_ext, n))
        rebuilds = int(update_list(cs, state, active))
        check_scales(cs)
        b = tr.up(bodies(state, *integrator._mass_terms(state, masses)))
        act, disp2 = tr.up_array(active), tr.up_array(np.zeros(n))
        touched = None if watch is None else tr.up_array(watch.touched)
        nl, relisted = tr.up(cs.nlist), False
        pl, pa = pair_list(nl), tr.up(pair_arrays(cs))
        law, box = cs.law, state.box
        scales_of = cuda_neighbors.scales_on_host(state.radius, law.params, tr.down_array, tr.up_array)
        found = [0, 0]  # boundary pairs in range at the held and at the free-flight positions

        def evaluate(step_dt):
            cuda_particles.pairs(law, b, box, pl, act, pa, step_dt, obstacles)
            cs.n_evaluations += 1
            cs._since_rebuild += 1

        def look(boundary, t):
            """The watch at sub-step time t; returns the partners' hits at their free-flight
            positions (in flight, each such hit marks a partner not yet sub-stepped)."""
            if not boundary.shape[0]:
                return 0
            h, g = cuda_particles.partner_hits(boundary, pl, act, b, ld, box, t, obstacles, touched, xp)
            found[0] += h
            found[1] += g
            return g

        if not (reuse_forces and cs.current):  # forces at the current state, springs frozen
            evaluate(0.0)
        cs.current = False
        boundary = None if watch is None else _boundary(xp, pl, act)
        for s in range(k):
            m2 = cuda_particles.gather_kick_drift(pl, pa, b, ld, act, dt, box, s > 0, True, disp2)
            due = cs.rebuild_every > 0 and cs._since_rebuild >= cs.rebuild_every
            if m2 > (0.5 * nl.skin) ** 2 or due:  # the skin the list was built with (neighbors.py)
                nl, pl, pa = cuda_neighbors.rebuild_pairs(xp, b.x, b.radius, box, cs.gap, cs.skin, nl, pa,
                                                          scales_of)
                relisted = True
                cs.n_rebuilds += 1
                cs._since_rebuild = 0
                rebuilds += 1
                if watch is not None:
                    boundary = _boundary(xp, pl, act)
            if watch is not None:
                t = (s + 1) * dt  # the drift of sub-step s is done; its pair evaluation is not
                hits = look(boundary, t)
                while hits and not obstacles:  # join the partners found, then watch the pairs they bring
                    new = xp.flatnonzero((touched != 0) & (act == 0))
                    if new.shape[0] == 0:
                        break
                    cuda_particles.join(new, b, ld, t, dt, box)
                    act[new] = 1
                    boundary = _boundary(xp, pl, act)
                    hits = look(boundary, t)
            evaluate(dt)
        cuda_particles.gather_kick_drift(pl, pa, b, ld, act, dt, box, k > 0, False, disp2)
        tr.down_state(state, b)
        tr.down_pairs(cs, nl, pa, relisted)
        if watch is not None:
            watch.touched[...] = tr.down_array(touched)
            watch.held += found[0]
            watch.flight += found[1]
        cs.current = True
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
