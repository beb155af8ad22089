"""Kernels of the multiple-time-step loop (:mod:`.stepper`): which particles take collision
sub-steps, whether the neighbour list still covers the look-ahead, and the grid fields the fluid
forces need.  Each numba kernel has a NumPy twin of the same expressions here (``*_reference``)
and a test that they agree (tests/unit/test_coupling_stepper.py).

Sub-step selection (physics.md section 3, after Marshall 2009)
----------------------------------------------------------------
Over one particle step ``dt_p`` the fluid force ``F_F`` of each particle is held fixed, so a
particle without contacts moves exactly ``x + v dt_p + a dt_p^2 / 2`` (``a = F_F / m``; velocity
Verlet integrates a constant acceleration exactly, whatever the number of sub-steps).  A listed
pair (i, j) is *active* for the step when it is bonded (a JKR contact, including the necking
range of negative overlap down to separation) or when its surface gap
``h_ij = |x_j - x_i| - r_i - r_j`` (minimum image) could close within the step::

    h_ij < c_s (|v_i - v_j| + |a_i - a_j| dt_p / 2) dt_p + delta_sep          (margin m_ij)

``delta_sep`` is the law's JKR separation gap (0 without adhesion) and ``c_s`` a safety factor
(default 2) on the kinematic bound: for two free particles ``c_s = 1`` is already an exact bound,
the factor covers a particle of a cluster whose velocity the contacts change within the step.
The particles taking ``n_c`` collision sub-steps are the endpoints of active pairs.  That set is
closed: it is the union of the connected components of the active-pair graph, i.e. every
particle of a contact cluster together with anything about to hit it on the motion at the start
of the step.  The others have no contact and none can start among them within the step: they
take one step of ``dt_p``.  What the look-ahead cannot foresee, a contact force inside the
sub-steps driving a member of the set into a free particle, is left to the exact hand-over of
``turbagg.particles.handover``, in which a free particle reached by a member joins the sub-steps.

Only listed pairs are examined, so the list must hold every pair that could meet the criterion.
A pair missing from the list had a gap of at least ``gap + skin`` when the list was built; after
displacements ``d_i`` since then and look-ahead reaches ``s_i = c_s (|v_i| + |a_i| dt_p / 2)
dt_p`` (``|v_i - v_j| <= |v_i| + |v_j|``), it cannot meet the criterion if

    max_i (d_i + s_i) < (gap + skin - delta_sep) / 2                            (list check)

The DEM checks this and rebuilds the list when it fails
(:func:`turbagg.particles.contacts.cover_flight`, with :func:`turbagg.particles.neighbors.lookahead`
for both maxima).  The stepper asks it with ``max(c_s, 1)``: the exact hand-over (``turbagg.particles.handover``) watches the pairs
between sub-stepped and free particles at the free particles' free-flight positions, so the list
must cover that flight even when the selection's margin is set below the kinematic bound.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from turbagg.particles.neighbors import separation


# --- sub-step selection --------------------------------------------------------------------------
@njit(cache=True, inline="always")
def pair_selection(i, j, bonded_k, x, v, accel, radius, box, dt_p, delta_sep, safety):
    """(active, late) of the listed pair (i, j) with history flag ``bonded_k``: active when
    bonded or when its gap h_ij is below the margin m_ij (module docstring); late when it is
    unbonded and already overlapping (h_ij < 0). The point function of every lowering of
    :func:`substep_mask`."""
    if bonded_k != 0.0:
        return True, False
    d0, d1, d2 = separation(x, i, x, j, box)
    gap = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2) - radius[i] - radius[j]
    w0 = v[i, 0] - v[j, 0]
    w1 = v[i, 1] - v[j, 1]
    w2 = v[i, 2] - v[j, 2]
    b0 = accel[i, 0] - accel[j, 0]
    b1 = accel[i, 1] - accel[j, 1]
    b2 = accel[i, 2] - accel[j, 2]
    vr = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    ar = math.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
    margin = safety * (vr + 0.5 * ar * dt_p) * dt_p + delta_sep
    return gap < margin, gap < 0.0


@njit(cache=True)
def substep_mask(pi, pj, bonded, x, v, accel, radius, box, dt_p, delta_sep, safety, mask):
    """mask[p] = 1 for the endpoints of active pairs, 0 otherwise (module docstring).

    pi, pj (P,) int64 listed pairs;  bonded (P,) float64 history flag (nonzero = bonded);
    x, v, accel (N, 3);  radius (N,);  mask (N,) uint8, overwritten.  Returns (the number of
    active pairs, the number of *late* contacts: unbonded pairs already overlapping, h_ij < 0,
    which the criterion should have taken one particle step earlier; see
    ``CoupledStepper.step``).  Serial: a few ns per pair, and no two writes can race.
    """
    for p in range(mask.shape[0]):
        mask[p] = 0
    n_active = 0
    n_late = 0
    for k in range(pi.shape[0]):
        i = pi[k]
        j = pj[k]
        active, late = pair_selection(i, j, bonded[k], x, v, accel, radius, box, dt_p, delta_sep, safety)
        if late:
            n_late += 1
        if active:
            mask[i] = 1
            mask[j] = 1
            n_active += 1
    return n_active, n_late


def substep_mask_reference(pi, pj, bonded, x, v, accel, radius, box, dt_p, delta_sep, safety):
    """NumPy twin of :func:`substep_mask`: returns (mask (N,) uint8, number of active pairs,
    number of late contacts)."""
    d = x[pj] - x[pi]
    d -= box * np.floor(d / box + 0.5)
    gap = np.sqrt((d * d).sum(axis=1)) - radius[pi] - radius[pj]
    vr = np.sqrt(((v[pi] - v[pj]) ** 2).sum(axis=1))
    ar = np.sqrt(((accel[pi] - accel[pj]) ** 2).sum(axis=1))
    margin = safety * (vr + 0.5 * ar * dt_p) * dt_p + delta_sep
    active = (bonded != 0.0) | (gap < margin)
    mask = np.zeros(x.shape[0], dtype=np.uint8)
    mask[pi[active]] = 1
    mask[pj[active]] = 1
    return mask, int(active.sum()), int(((bonded == 0.0) & (gap < 0.0)).sum())


# --- grid fields for the fluid forces -------------------------------------------------------------
@njit(cache=True, parallel=True)
def store_pair(phys_a, phys_b, fields_nm, comp):
    """fields_nm[..., comp] = phys_a and fields_nm[..., comp + 1] = phys_b in one pass (two
    neighbouring entries of each node share a cache line: half the write traffic of one
    component at a time)."""
    n0, n1, n2 = phys_a.shape
    for i in prange(n0):
        for j in range(n1):
            for l in range(n2):
                fields_nm[i, j, l, comp] = phys_a[i, j, l]
                fields_nm[i, j, l, comp + 1] = phys_b[i, j, l]
