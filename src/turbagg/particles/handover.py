"""One particle step of a split particle set with an exact hand-over (physics.md section 3
[fix]): a subset S takes ``n_c`` contact sub-steps of ``dt_c = dt_p / n_c``, every other particle
one free-flight step of ``dt_p`` under its fixed external load, and the result is the step in
which every particle took the ``n_c`` sub-steps (up to round-off).

The caller (the multiple-time-step loop of :mod:`turbagg.coupling.stepper`) chooses S: the
particles in contact, or whose gap could close within ``dt_p``, with their whole contact
clusters (:mod:`turbagg.coupling.mts`).  That choice looks ahead with the particles' motion at
the start of the step; it cannot foresee a contact force inside the sub-steps driving a member
of S into a particle left out (a Newton's cradle: A hits B, which is pushed into C).  Advancing
S alone with C held at its start position as an obstacle, the pair law acts on B against a
frozen C, and C, given no reaction, later flies through B: momentum is lost.  The same holds
for a free particle merely *ahead* of a sub-stepped one in a common flow: the sub-stepped one
catches up with the partner's held position, where the partner no longer is.

Scheme: redo until closed.
1. Mark what the advance can change (:class:`Mark`): the positions, velocities, spins and
   image counters of S, the history rows of the listed pairs with both endpoints in S (the only
   pairs it evaluates), their pair results when the advance reuses them (``reuse_forces``), the
   pair-list objects (an advance may rebuild the list) and the list's counters.
2. Advance S by ``n_c`` sub-steps with the particles outside S held and absent for S: the pair
   law never evaluates a pair with a held partner (``advance(obstacles=False)``).  Watch every
   listed pair with one endpoint in S (:class:`.boundary.BoundaryWatch`): at each sub-step, is
   the partner within contact range at its free-flight position ``x + t (v + t a / 2)``,
   where it really is?
3. If a partner was found: restore the mark, add the partners found to S, and go to 2.  Each
   pass adds at least one particle, so the loop ends (at worst with every particle in S).
4. Move the particles outside S by one free-flight step of ``dt_p``.

Why the accepted pass is exact: no pair with one endpoint outside S came within contact range
at any sub-step at the partner's true position.  Such a pair contributed nothing to the forces
of S (it was not evaluated), and in the all-particle step it would have contributed exact
zeros too: the particles outside S feel no contact force there, and a particle
without contact under a fixed force moves exactly as the one-step free flight moves it
(velocity Verlet integrates a constant acceleration exactly).  Pairs of two particles outside S
cannot come into range within the step: the selection margin bounds their approach
(:mod:`turbagg.coupling.mts`).  Every contact force acts on both partners, so the particles'
total momentum changes exactly by the external impulse.

The argument needs the neighbour list to hold every pair that can come into range, whether
the held partner is at its held or its free-flight position.  The coupled stepper's look-ahead
check keeps the list valid for each particle's free flight over the step (with the kinematic
bound itself, whatever the selection's safety factor), and ``advance`` rebuilds it when a
sub-stepped particle has moved half the skin.

Why a redo is the step with the grown S chosen at the start: the mark restores every array the
advance read and wrote for S.  The pair results of the other pairs are zero before the step
(when reused they describe the present positions, and a pair in contact there is bonded or
overlapping, hence selected into S) and the advance leaves them zero (it skips them), so they
need no copy.  The list's statistics (``n_rebuilds``, ``n_evaluations``) count the discarded
passes too: they count work, not the trajectory.
"""
from __future__ import annotations

import time

import numpy as np

from .boundary import BoundaryWatch, pairs_with_active
from .integrator import advance, free_flight

__all__ = ["Mark", "advance_split", "HANDOVER"]

#: What a split step does when a held partner came into reach (numerics as data; the key is
#: the ``handover`` argument of :func:`advance_split` and of the coupled stepper).
HANDOVER = {
    "redo": "held particles absent; one reached in free flight: restore, add it, redo (exact)",
    "count": "held particles are obstacles; events counted, step kept (the scheme before the "
             "fix, for measurements)",
}


class Mark:
    """The start of a particle step: everything :func:`~.integrator.advance` of the subset
    ``sub`` may change (module docstring, step 1).  :meth:`restore` puts it back."""

    def __init__(self, state, cs, sub, reuse_forces):
        self.idx = np.flatnonzero(sub)
        self.x, self.v = state.x[self.idx], state.v[self.idx]
        self.omega, self.image = state.omega[self.idx], state.image[self.idx]
        self.pairs = pairs_with_active(cs.nlist, sub.view(np.uint8), 2)
        self.hist = cs.hist[self.pairs]
        self.results = ((cs.f_pair[self.pairs], cs.ti_pair[self.pairs], cs.tj_pair[self.pairs])
                        if reuse_forces and cs.current else None)
        self.objects = (cs.nlist, cs.hist, cs.f_pair, cs.ti_pair, cs.tj_pair, cs.scales)
        self.counters = (cs._since_rebuild, cs.current)

    def restore(self, state, cs):
        idx = self.idx
        state.x[idx], state.v[idx] = self.x, self.v
        state.omega[idx], state.image[idx] = self.omega, self.image
        cs.nlist, cs.hist, cs.f_pair, cs.ti_pair, cs.tj_pair, cs.scales = self.objects
        cs.hist[self.pairs] = self.hist
        if self.results is not None:
            cs.f_pair[self.pairs], cs.ti_pair[self.pairs], cs.tj_pair[self.pairs] = self.results
        cs._since_rebuild, cs.current = self.counters


def advance_split(state, sub, n_c, dt_p, f_ext, m_ext, contacts, masses=None,
                  reuse_forces=False, handover="redo"):
    """One particle step ``dt_p``: the particles of ``sub`` (bool (N,), grown in place by the
    redos) by ``n_c`` sub-steps of ``dt_p / n_c`` with contacts, the others by one free-flight
    step, all under the fixed external loads ``f_ext``, ``m_ext`` ((N, 3) or None); module
    docstring.  ``masses``, ``reuse_forces``: as in :func:`~.integrator.advance`.
    ``handover``: key of :data:`HANDOVER`.

    Returns a dict of counts: ``rebuilds`` (neighbour-list builds of the accepted pass),
    ``redos`` (passes discarded), ``added`` (particles the redos added to ``sub``),
    ``frozen_contacts`` and ``missed_contacts`` (boundary pairs, summed over the sub-steps of the
    accepted pass, found in range at the held and at the free-flight position; 0 with
    ``"redo"``, where no pair with a held partner is evaluated at all; the events themselves
    with ``"count"``), and ``redo_s``, the wall seconds spent marking the start, restoring it,
    and in the discarded passes (the cost of exactness beyond the watch of the boundary pairs).
    """
    if handover not in HANDOVER:
        raise ValueError(f"handover must be one of {sorted(HANDOVER)}, got {handover!r}")
    if sub.dtype != np.bool_ or sub.shape != (state.n,):
        raise ValueError(f"sub must be a boolean mask of shape ({state.n},)")
    out = {"rebuilds": 0, "redos": 0, "added": 0, "frozen_contacts": 0, "missed_contacts": 0,
           "redo_s": 0.0}
    dt_c = dt_p / n_c
    clock = time.perf_counter
    if sub.any():
        watch = BoundaryWatch(state.n)
        redo = handover == "redo"
        while True:
            t0 = clock()
            mark = Mark(state, contacts, sub, reuse_forces) if redo else None
            t1 = clock()
            out["redo_s"] += t1 - t0
            out["rebuilds"] = advance(state, sub, n_c, dt_c, f_ext, m_ext, contacts, masses,
                                      reuse_forces=reuse_forces, obstacles=not redo,
                                      watch=watch)
            if not (redo and watch.touched.any()):
                break
            mark.restore(state, contacts)
            out["redo_s"] += clock() - t1
            grown = watch.touched.view(np.bool_)
            out["redos"] += 1
            out["added"] += int(np.count_nonzero(grown & ~sub))
            sub |= grown
            watch.clear()
        out["frozen_contacts"] = 0 if redo else watch.held
        out["missed_contacts"] = watch.flight
    if not sub.all():
        free_flight(state, ~sub, dt_p, f_ext, m_ext, masses)
    return out
