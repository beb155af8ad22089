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

Scheme: join in flight (``advance(held="flight")``).  The particles outside S are in free flight
over the sub-steps, which is applied to them at the end of the step, and the pair law does not
see them.  At every sub-step, after the drift and before the pair evaluation, every listed pair
with one endpoint in S is checked at the outside particle's free-flight position
``x + t (v + t a / 2)`` (:mod:`.boundary`).  An outside particle found within contact range
joins S there and then, in the state the sub-steps would have given it in free flight
(position, half-step velocity and spin; :func:`~.integrator.join_in_flight`), and its own pairs
are checked in turn, until no outside particle is in range; then the sub-step's pairs are
evaluated.

Why it is exact: until it joins, an outside particle has no contact at its true position (its
pairs with S are checked at every sub-step; pairs between two outside particles cannot come
into range within the step, by the selection margin, :mod:`turbagg.coupling.mts`), so in the
step with every particle sub-stepped it feels no contact force, and velocity Verlet integrates
its constant acceleration exactly: its sub-stepped state at any sub-step is the free-flight
formula, up to round-off.  From the sub-step at which it joins it is sub-stepped with S, every
pair evaluated with both partners where they are.  Every contact force acts on both partners,
so the particles' total momentum changes exactly by the external impulse.  No state is saved,
restored or recomputed: the joining costs one closed-form update per joined particle.

The argument needs the neighbour list to hold every pair that can come into range with the
outside particle at its free-flight position.  The coupled stepper's look-ahead check keeps the
list valid for each particle's free flight over the step (with the kinematic bound itself,
whatever the selection's safety factor), and ``advance`` rebuilds it when a sub-stepped particle
has moved half the skin.
"""
from __future__ import annotations

import numpy as np

from .boundary import BoundaryWatch
from . import integrator

__all__ = ["advance_split", "check_split", "make_advance_split", "HANDOVER"]

#: How the particles outside the sub-stepped set are handed over (numerics as data; the key is
#: the ``handover`` argument of :func:`advance_split` and of the coupled stepper).
HANDOVER = {
    "join": "outside particles in free flight; one reached joins the sub-steps there (exact)",
    "count": "outside particles held as obstacles; events counted (the scheme before the exact "
             "hand-over, for measurements)",
}


def make_advance_split(advance, free_flight):
    """:func:`advance_split` on a backend's ``advance`` and ``free_flight`` (those of
    :mod:`.integrator` on the CPU; :mod:`turbagg.backends.cuda_dem` on the GPU)."""

    def advance_split(state, sub, n_c, dt_p, f_ext, m_ext, contacts, masses=None, reuse_forces=False,
                      handover="join"):
        return _split(advance, free_flight, state, sub, n_c, dt_p, f_ext, m_ext, contacts, masses, reuse_forces,
                      handover)

    advance_split.__doc__ = _split.__doc__
    return advance_split


def check_split(state, sub, handover) -> None:
    """ValueError unless ``sub`` is a boolean mask of the particles and ``handover`` a key of
    :data:`HANDOVER`."""
    if handover not in HANDOVER:
        raise ValueError(f"handover must be one of {sorted(HANDOVER)}, got {handover!r}")
    if sub.dtype != np.bool_ or sub.shape != (state.n,):
        raise ValueError(f"sub must be a boolean mask of shape ({state.n},)")


def _split(advance, free_flight, state, sub, n_c, dt_p, f_ext, m_ext, contacts, masses=None, reuse_forces=False,
           handover="join"):
    """One particle step ``dt_p``: the particles of ``sub`` (bool (N,), grown in place by the
    particles that join) by ``n_c`` sub-steps of ``dt_p / n_c`` with contacts, the others by
    one free-flight step, all under the fixed external loads ``f_ext``, ``m_ext`` ((N, 3) or
    None); module docstring.  ``masses``, ``reuse_forces``: as in
    :func:`~.integrator.advance`.  ``handover``: key of :data:`HANDOVER`.

    Returns a dict of counts: ``rebuilds`` (neighbour-list builds inside the sub-steps),
    ``added`` (particles that joined the sub-steps), ``frozen_contacts`` (with ``"count"``:
    pair evaluations, pairs times sub-steps, in which the law acted against a held partner; 0
    with ``"join"``, where no pair with an outside partner is evaluated) and
    ``missed_contacts`` (with ``"count"``: the same at the held partner's free-flight position,
    contacts the all-particle step has and this one did not take; 0 with ``"join"``, where
    each such finding makes the partner join).
    """
    check_split(state, sub, handover)
    out = {"rebuilds": 0, "added": 0, "frozen_contacts": 0, "missed_contacts": 0}
    if sub.any():
        watch = BoundaryWatch(state.n)
        join = handover == "join"
        out["rebuilds"] = advance(state, sub, n_c, dt_p / n_c, f_ext, m_ext, contacts, masses,
                                  reuse_forces=reuse_forces,
                                  held="flight" if join else "obstacles", watch=watch)
        if join:
            joined = watch.touched.view(np.bool_)
            out["added"] = int(np.count_nonzero(joined))
            sub |= joined
        else:
            out["frozen_contacts"], out["missed_contacts"] = watch.held, watch.flight
    if not sub.all():
        free_flight(state, ~sub, dt_p, f_ext, m_ext, masses)
    return out


#: The split particle step on the CPU.
advance_split = make_advance_split(integrator.advance, integrator.free_flight)
