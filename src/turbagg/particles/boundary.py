"""Pairs across the boundary of an advanced subset, and whether a held partner came into reach.

When :func:`turbagg.particles.integrator.advance` moves a subset of the particles through its
sub-steps, the others are held (not moved).  The multiple-time-step loop of the coupling
(:mod:`turbagg.particles.handover`) needs to know, at every sub-step, whether a *boundary pair*
(one endpoint advanced, the other held) is within contact range, either

* at the held partner's stored position, where the pair law sees it (``held``): the law then
  acts on the advanced particle alone, against a frozen obstacle; or
* at the partner's free-flight position ``x + t (v + t a / 2)``, ``a = F_ext / m`` (``flight``):
  where a particle without contacts under a fixed external force really is at time ``t``
  (velocity Verlet integrates a constant acceleration exactly; integrator module), so the
  uniform-step run would have evaluated the contact there.

"Within contact range" is the pair loop's own test for an unbonded pair,
``|x_j - x_i| <= r_i + r_j`` (minimum image; compose.make_pair_loop rejects the pair only when
the distance exceeds it), widened by :data:`WATCH_SLACK`: the pair loop may compute the squared
distance with contracted (fused) arithmetic and the all-particle run reaches the free-flight
position through sub-steps, so either can differ from this test by round-off, and a pair found
in range in error only makes a free particle join the sub-steps (with no contact force, its
sub-steps are its free flight).
"""
import math

import numba
import numpy as np

#: Relative widening of the squared contact range r_i + r_j in the watch (module docstring):
#: far above the round-off of |x_j - x_i|^2 (~1e-15 relative), far below any physical gap.
WATCH_SLACK = 1e-12


@numba.njit(cache=True, error_model="numpy")
def select_pairs(pi, pj, active, n_active, out):
    """Indices of the listed pairs with exactly ``n_active`` (1: the boundary pairs, 2: the
    interior ones) active endpoints into ``out`` ((P,) int64, filled from the front, ascending);
    returns their number.  Serial: one pass over the list."""
    n = 0
    for k in range(pi.shape[0]):
        if (active[pi[k]] != 0) + (active[pj[k]] != 0) == n_active:
            out[n] = k
            n += 1
    return n


@numba.njit(cache=True, inline="always", error_model="numpy")
def _within(x, p, q0, q1, q2, box, rr):
    d0 = q0 - x[p, 0]
    d1 = q1 - x[p, 1]
    d2 = q2 - x[p, 2]
    d0 -= box * math.floor(d0 / box + 0.5)
    d1 -= box * math.floor(d1 / box + 0.5)
    d2 -= box * math.floor(d2 / box + 0.5)
    return d0 * d0 + d1 * d1 + d2 * d2 <= rr * rr * (1.0 + WATCH_SLACK)


@numba.njit(cache=True, inline="always", error_model="numpy")
def partner_hit(i, j, active, x, v, radius, inv_m, f_ext, has_ext, box, t, obstacles):
    """The boundary pair (i, j) at time ``t`` since the start of the advance: returns
    (f, h, g), the held partner f, h = 1 when it is within contact range of the advanced
    particle at its held position (tested only with ``obstacles``, when the pair law sees it)
    and g = 1 when it is at its free-flight position ``x + t (v + t a / 2)``,
    ``a = F_ext / m`` (``f_ext`` not read when ``has_ext`` is False: zero acceleration)."""
    if active[i] != 0:
        p = i
        f = j
    else:
        p = j
        f = i
    rr = radius[i] + radius[j]
    h = 0
    if obstacles and _within(x, p, x[f, 0], x[f, 1], x[f, 2], box, rr):
        h = 1
    a0 = a1 = a2 = 0.0
    if has_ext:
        a0 = f_ext[f, 0] * inv_m[f]
        a1 = f_ext[f, 1] * inv_m[f]
        a2 = f_ext[f, 2] * inv_m[f]
    y0 = x[f, 0] + t * (v[f, 0] + 0.5 * t * a0)
    y1 = x[f, 1] + t * (v[f, 1] + 0.5 * t * a1)
    y2 = x[f, 2] + t * (v[f, 2] + 0.5 * t * a2)
    g = 0
    if _within(x, p, y0, y1, y2, box, rr):
        g = 1
    return f, h, g


@numba.njit(cache=True, parallel=True, error_model="numpy")
def held_partner_hits(boundary, pl, active, b, ld, box, t, obstacles, touched):
    """For every boundary pair ``k = boundary[q]`` of the PairList ``pl`` at time ``t`` since
    the start of the advance: is the held partner within contact range of the advanced particle
    at its held position, or at its free-flight position (:func:`partner_hit`; module
    docstring)?  ``b`` and ``ld`` are the Bodies and Loads of :mod:`.records`.  Returns the
    numbers of pairs found (held, flight).  Sets ``touched[partner] = 1`` (uint8 (N,);
    concurrent writes store the same value) for each partner found at its free-flight position,
    and, when the pair law sees the held partners (``obstacles``, as in the pair loop), also for
    each found at its held one; without obstacles the held position is not tested (held = 0:
    the law does not see it)."""
    x, v, radius, inv_m, f_ext, has_ext = b.x, b.v, b.radius, b.inv_m, ld.f_ext, ld.has_ext
    pi, pj = pl.pi, pl.pj  # unpacked outside the parallel loop (see compose.make_pair_loop)
    n_held = 0
    n_flight = 0
    for q in numba.prange(boundary.shape[0]):
        k = boundary[q]
        f, h, g = partner_hit(pi[k], pj[k], active, x, v, radius, inv_m, f_ext, has_ext, box, t, obstacles)
        if g > 0 or (obstacles and h > 0):
            touched[f] = 1
        n_held += h
        n_flight += g
    return n_held, n_flight


def held_partner_hits_reference(boundary, pl, active, b, ld, box, t, obstacles):
    """NumPy twin of :func:`held_partner_hits`: returns (touched (N,) uint8, held, flight)."""
    x, v, radius = b.x, b.v, b.radius
    k = np.asarray(boundary, dtype=np.int64)
    i, j = pl.pi[k], pl.pj[k]
    adv = active[i] != 0
    p = np.where(adv, i, j)
    f = np.where(adv, j, i)
    rr = radius[i] + radius[j]
    a = ld.f_ext[f] * b.inv_m[f][:, None] if ld.has_ext else np.zeros((f.shape[0], 3))

    def within(y):
        d = y - x[p]
        d -= box * np.floor(d / box + 0.5)
        return (d * d).sum(axis=1) <= rr * rr * (1.0 + WATCH_SLACK)

    h = within(x[f]) & obstacles
    g = within(x[f] + t * (v[f] + 0.5 * t * a))
    touched = np.zeros(x.shape[0], dtype=np.uint8)
    touched[f[h | g]] = 1
    return touched, int(h.sum()), int(g.sum())


class BoundaryWatch:
    """What :func:`turbagg.particles.integrator.advance` found on the boundary of its subset
    (its ``watch=`` argument, updated in place).

    touched  uint8 (N,): 1 for each held particle found within contact range of an advanced
             one at some sub-step (module docstring; with held particles in free flight, those
             that joined the advanced set)
    held     boundary pairs, summed over the sub-steps, found in range at the held position:
             with the frozen particles as obstacles, pair evaluations in which the law acted
             against a frozen partner
    flight   the same at the partner's free-flight position: contacts the all-particle advance
             has; with obstacles the split advance does not see them, with held particles in
             flight each makes its partner join
    """

    def __init__(self, n):
        self.touched = np.zeros(n, dtype=np.uint8)
        self.held = 0
        self.flight = 0


def pairs_with_active(nlist, active, n_active):
    """(P_k,) int64 indices of the pairs of ``nlist`` with exactly ``n_active`` (1 or 2) active
    endpoints (uint8 mask ``active``)."""
    out = np.empty(nlist.n_pairs, dtype=np.int64)
    return out[:select_pairs(nlist.pi, nlist.pj, active, n_active, out)]
