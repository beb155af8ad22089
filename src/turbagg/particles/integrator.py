"""Time integration of particle translation and rotation under contact and fixed external loads.

Scheme: velocity Verlet (kick-drift-kick), second order and symplectic for conservative contact
forces, so the energy error of an undamped Hertz run stays bounded (no drift) and O(dt^2):

    v += dt/2 (F + F_ext)/m,  Omega += dt/2 (T + M_ext)/I          (spheres: no gyroscopic term)
    x += dt v   (then wrapped into [0, L), box crossings counted in ``image``)
    F, T = contact(x, v, Omega; history integrated with the half-step velocities)
    v += dt/2 (F + F_ext)/m,  Omega += dt/2 (T + M_ext)/I

Velocity-dependent parts (dashpots, spring increments xi += v_S dt) use the half-step
velocities, as is usual in DEM. At the start of each :func:`advance` call the contact forces are
re-evaluated at the current state with the spring increments switched off (dt = 0), because the
external loads and the particle subset change between calls; so one call of k sub-steps and k
calls of one sub-step agree to O(dt) in the dashpot forces, not bit for bit.
"""
import math

import numba
import numpy as np

from .contacts import evaluate, update_list


@numba.njit(cache=True, parallel=True, error_model="numpy")
def kick_drift(x, v, omega, image, force, torque, f_ext, m_ext, inv_m, inv_i, active, dt, box):
    h = 0.5 * dt
    for p in numba.prange(x.shape[0]):
        if active[p] == 0:
            continue
        for c in range(3):
            v[p, c] += h * (force[p, c] + f_ext[p, c]) * inv_m[p]
            omega[p, c] += h * (torque[p, c] + m_ext[p, c]) * inv_i[p]
            xc = x[p, c] + dt * v[p, c]
            if xc < 0.0 or xc >= box:
                s = math.floor(xc / box)
                xc -= s * box
                if xc >= box:  # round-off: keep strictly below L
                    xc = np.nextafter(box, 0.0)
                elif xc < 0.0:
                    xc = 0.0
                image[p, c] += np.int64(s)
            x[p, c] = xc


@numba.njit(cache=True, parallel=True, error_model="numpy")
def kick(v, omega, force, torque, f_ext, m_ext, inv_m, inv_i, active, dt):
    h = 0.5 * dt
    for p in numba.prange(v.shape[0]):
        if active[p] == 0:
            continue
        for c in range(3):
            v[p, c] += h * (force[p, c] + f_ext[p, c]) * inv_m[p]
            omega[p, c] += h * (torque[p, c] + m_ext[p, c]) * inv_i[p]


@numba.njit(cache=True, parallel=True, error_model="numpy")
def gather_kick(row_ptr, col_ptr, col_pair, active, f_pair, ti_pair, tj_pair, force, torque,
                v, omega, f_ext, m_ext, inv_m, inv_i, dt):
    """compose.gather followed by :func:`kick`, fused into one pass over the particles."""
    h = 0.5 * dt
    for p in numba.prange(force.shape[0]):
        f0 = 0.0
        f1 = 0.0
        f2 = 0.0
        t0 = 0.0
        t1 = 0.0
        t2 = 0.0
        if active[p] != 0:
            for k in range(row_ptr[p], row_ptr[p + 1]):
                f0 += f_pair[k, 0]
                f1 += f_pair[k, 1]
                f2 += f_pair[k, 2]
                t0 += ti_pair[k, 0]
                t1 += ti_pair[k, 1]
                t2 += ti_pair[k, 2]
            for q in range(col_ptr[p], col_ptr[p + 1]):
                k = col_pair[q]
                f0 -= f_pair[k, 0]
                f1 -= f_pair[k, 1]
                f2 -= f_pair[k, 2]
                t0 += tj_pair[k, 0]
                t1 += tj_pair[k, 1]
                t2 += tj_pair[k, 2]
            v[p, 0] += h * (f0 + f_ext[p, 0]) * inv_m[p]
            v[p, 1] += h * (f1 + f_ext[p, 1]) * inv_m[p]
            v[p, 2] += h * (f2 + f_ext[p, 2]) * inv_m[p]
            omega[p, 0] += h * (t0 + m_ext[p, 0]) * inv_i[p]
            omega[p, 1] += h * (t1 + m_ext[p, 1]) * inv_i[p]
            omega[p, 2] += h * (t2 + m_ext[p, 2]) * inv_i[p]
        force[p, 0] = f0
        force[p, 1] = f1
        force[p, 2] = f2
        torque[p, 0] = t0
        torque[p, 1] = t1
        torque[p, 2] = t2


def active_mask(n, subset):
    """uint8 mask (N,) of the particles to advance; ``subset`` None means all."""
    if subset is None:
        return np.ones(n, dtype=np.uint8)
    mask = np.zeros(n, dtype=np.uint8)
    idx = np.asarray(subset)
    if idx.dtype == bool:
        if idx.shape != (n,):
            raise ValueError(f"boolean subset must have shape ({n},)")
        mask[idx] = 1
    else:
        if idx.size and (idx.min() < 0 or idx.max() >= n):
            raise ValueError("subset index out of range")
        mask[idx.astype(np.int64)] = 1
    return mask


def _load(a, n, name):
    if a is None:
        return np.zeros((n, 3))
    a = np.ascontiguousarray(a, dtype=np.float64)
    if a.shape != (n, 3):
        raise ValueError(f"{name} must have shape ({n}, 3), got {a.shape}")
    return a


def advance(state, subset, k, dt, f_ext, m_ext, contacts):
    """Advance the particles in ``subset`` by ``k`` velocity-Verlet sub-steps of ``dt`` under
    fixed external forces ``f_ext`` and torques ``m_ext`` ((N, 3) or None for zero), with the
    contact law and history in ``contacts`` (a ContactSet). ``subset``: None (all), an index
    array, or a boolean mask (N,).

    Particles outside the subset do not move and keep their velocities. Contacts between two
    subset particles act on both; a contact between a subset particle and a frozen one acts on
    the subset particle only: the frozen particle is an obstacle held at its position, whose
    stored v and Omega still enter the relative velocity, and its reaction is dropped (momentum
    is exchanged with the frozen set, so choose subsets closed under contact, as the multiple
    time step loop does with whole contact clusters). Pairs of two frozen particles are not
    evaluated and keep their history. Positions stay wrapped; ``state.image`` counts crossings.
    Returns the number of neighbour-list rebuilds done.
    """
    n = state.n
    if k < 0 or int(k) != k:
        raise ValueError(f"k must be a non-negative integer, got {k}")
    if not (dt > 0 and math.isfinite(dt)):
        raise ValueError(f"dt must be positive and finite, got {dt}")
    active = active_mask(n, subset)
    f_ext = _load(f_ext, n, "f_ext")
    m_ext = _load(m_ext, n, "m_ext")
    mass = state.mass
    inv_m = 1.0 / mass
    inv_i = 1.0 / state.inertia
    rebuilds = int(update_list(contacts, state, active))
    evaluate(contacts, state, active, 0.0, mass)
    for _ in range(int(k)):
        kick_drift(state.x, state.v, state.omega, state.image, contacts.force, contacts.torque,
                   f_ext, m_ext, inv_m, inv_i, active, dt, state.box)
        rebuilds += int(update_list(contacts, state, active))
        evaluate(contacts, state, active, dt, mass, gather_and_kick=(
            gather_kick, state.v, state.omega, f_ext, m_ext, inv_m, inv_i, dt))
    return rebuilds
