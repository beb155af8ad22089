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
state may have been changed between calls; so one call of k sub-steps and k calls of one
sub-step agree to O(dt) in the dashpot forces, not bit for bit. A caller that changes nothing
in contact between its calls passes ``reuse_forces=True`` and gets the bit-for-bit agreement
(and saves one pair loop per call).

Implementation: the k sub-steps run inside one compiled loop (:func:`make_substep_loop`), two
parallel passes per sub-step: the pair loop, then one particle pass (:func:`gather_kick_drift`)
that gathers the pair forces, applies the closing half kick of this sub-step, the opening half
kick and drift of the next, and measures the displacement for the neighbour-list check. The
loop returns to Python only when the list must be rebuilt (or a held particle joins). The loop
gives bit for bit the trajectory of its kernels called one after the other from Python, with the
list check after every drift (tested); :func:`free_flight` is the same arithmetic for particles
without contacts. The kernels take the records of :mod:`.records`.
"""
import math

import numba
import numpy as np

from .boundary import held_partner_hits, pairs_with_active
from .contacts import check_scales, rebuild, update_list
from .contact.compose import gather_one
from .records import Loads, Stepping, bodies, pair_arrays, pair_list


@numba.njit(cache=True, inline="always", error_model="numpy")
def wrap_coordinate(xc, box):
    """A coordinate wrapped into [0, L) and the number of box lengths removed (the image
    shift). Round-off can leave xc - s L == L or slightly below 0: clamp strictly inside."""
    s = 0
    if xc < 0.0 or xc >= box:
        sf = math.floor(xc / box)
        xc -= sf * box
        if xc >= box:
            xc = math.nextafter(box, 0.0)
        elif xc < 0.0:
            xc = 0.0
        s = np.int64(sf)
    return xc, np.int64(s)


@numba.njit(cache=True, inline="always", error_model="numpy")
def half_kick(p, f, t, f_ext, m_ext, has_ext, inv_m, inv_i, h):
    """Velocity and spin increments h (F + F_ext)/m, h (T + M_ext)/I of particle p for contact
    force f and torque t (3-tuples) and the external loads (not read when ``has_ext`` is
    False)."""
    f0, f1, f2 = f
    t0, t1, t2 = t
    if has_ext:
        f0 += f_ext[p, 0]
        f1 += f_ext[p, 1]
        f2 += f_ext[p, 2]
        t0 += m_ext[p, 0]
        t1 += m_ext[p, 1]
        t2 += m_ext[p, 2]
    return (h * f0 * inv_m[p], h * f1 * inv_m[p], h * f2 * inv_m[p],
            h * t0 * inv_i[p], h * t1 * inv_i[p], h * t2 * inv_i[p])


@numba.njit(cache=True, inline="always", error_model="numpy")
def pass_one(p, active, row_ptr, col_ptr, col_pair, f_pair, ti_pair, tj_pair, force, torque, x, v, omega, image,
             inv_m, inv_i, x_ref, f_ext, m_ext, has_ext, dt, box, close_kick, drift):
    """The particle pass (:func:`gather_kick_drift`) for particle p: the gather of its pair
    results into its force and torque rows (zero rows for an inactive particle); for an active
    one, with ``close_kick`` the closing half kick of the sub-step just evaluated, with
    ``drift`` the opening half kick and drift of the next sub-step.  Returns its squared
    minimum-image displacement |x - x_ref|^2 after the drift (0 without drift or inactive).
    The arrays are the fields of the records of :mod:`.records` (PairList, PairArrays, Bodies,
    Loads), passed one by one: a record field read inside a parallel loop costs a reference
    count per particle, and with the arrays grouped in tuples the loop's writes were lost
    (observed with numba 0.68; the same bits as before are tested)."""
    if active[p] != 0:
        f0, f1, f2, t0, t1, t2 = gather_one(p, row_ptr, col_ptr, col_pair, f_pair, ti_pair, tj_pair)
    else:
        f0 = f1 = f2 = t0 = t1 = t2 = 0.0
    force[p, 0] = f0
    force[p, 1] = f1
    force[p, 2] = f2
    torque[p, 0] = t0
    torque[p, 1] = t1
    torque[p, 2] = t2
    dd = 0.0
    if active[p] != 0:
        a0, a1, a2, b0, b1, b2 = half_kick(p, (f0, f1, f2), (t0, t1, t2), f_ext, m_ext, has_ext, inv_m, inv_i,
                                           0.5 * dt)
        v0 = v[p, 0]
        v1 = v[p, 1]
        v2 = v[p, 2]
        w0 = omega[p, 0]
        w1 = omega[p, 1]
        w2 = omega[p, 2]
        if close_kick:
            v0 += a0
            v1 += a1
            v2 += a2
            w0 += b0
            w1 += b1
            w2 += b2
        if drift:
            v0 += a0
            v1 += a1
            v2 += a2
            w0 += b0
            w1 += b1
            w2 += b2
            for c in range(3):
                vc = v0 if c == 0 else (v1 if c == 1 else v2)
                xc, s = wrap_coordinate(x[p, c] + dt * vc, box)
                image[p, c] += s
                x[p, c] = xc
                d = xc - x_ref[p, c]
                d -= box * math.floor(d / box + 0.5)
                dd += d * d
        v[p, 0] = v0
        v[p, 1] = v1
        v[p, 2] = v2
        omega[p, 0] = w0
        omega[p, 1] = w1
        omega[p, 2] = w2
    return dd


@numba.njit(cache=True, parallel=True, error_model="numpy")
def gather_kick_drift(pl, pa, b, ld, active, dt, box, close_kick, drift):
    """One pass over the particles between two pair evaluations (records of :mod:`.records`):
    :func:`pass_one` for every particle.  Returns the largest squared minimum-image
    displacement |x - x_ref|^2 of an active particle after the drift (0 without drift)."""
    m2 = 0.0
    # the records are unpacked outside the parallel loop (pass_one)
    force, torque, f_pair, ti_pair, tj_pair = pa.force, pa.torque, pa.f_pair, pa.ti_pair, pa.tj_pair
    x, v, omega, image, inv_m, inv_i = b.x, b.v, b.omega, b.image, b.inv_m, b.inv_i
    row_ptr, col_ptr, col_pair, x_ref = pl.row_ptr, pl.col_ptr, pl.col_pair, pl.x_ref
    f_ext, m_ext, has_ext = ld
    for p in numba.prange(force.shape[0]):
        dd = pass_one(p, active, row_ptr, col_ptr, col_pair, f_pair, ti_pair, tj_pair, force, torque, x, v, omega,
                      image, inv_m, inv_i, x_ref, f_ext, m_ext, has_ext, dt, box, close_kick, drift)
        m2 = max(m2, dd)
    return m2


@numba.njit(cache=True, inline="always", error_model="numpy")
def free_flight_one(p, x, v, omega, image, inv_m, inv_i, f_ext, m_ext, has_ext, dt, box):
    """One velocity-Verlet step of ``dt`` of particle p under its external loads alone (no
    contact force): the operations, in the order, of ``advance(k=1)`` for a particle with zero
    contact force before and after the step (opening half kick, drift, closing half kick with
    the same increment).  The loads are those of the Loads record of :mod:`.records`."""
    zero = (0.0, 0.0, 0.0)
    a0, a1, a2, b0, b1, b2 = half_kick(p, zero, zero, f_ext, m_ext, has_ext, inv_m, inv_i, 0.5 * dt)
    v0 = v[p, 0] + a0
    v1 = v[p, 1] + a1
    v2 = v[p, 2] + a2
    for c in range(3):
        vc = v0 if c == 0 else (v1 if c == 1 else v2)
        xc, s = wrap_coordinate(x[p, c] + dt * vc, box)
        image[p, c] += s
        x[p, c] = xc
    v[p, 0] = v0 + a0
    v[p, 1] = v1 + a1
    v[p, 2] = v2 + a2
    omega[p, 0] = omega[p, 0] + b0 + b0
    omega[p, 1] = omega[p, 1] + b1 + b1
    omega[p, 2] = omega[p, 2] + b2 + b2


@numba.njit(cache=True, parallel=True, error_model="numpy")
def free_flight_kernel(b, ld, active, dt, box):
    """:func:`free_flight_one` for every active particle."""
    x, v, omega, image, inv_m, inv_i = b.x, b.v, b.omega, b.image, b.inv_m, b.inv_i
    f_ext, m_ext, has_ext = ld
    for p in numba.prange(x.shape[0]):
        if active[p] != 0:
            free_flight_one(p, x, v, omega, image, inv_m, inv_i, f_ext, m_ext, has_ext, dt, box)


def mass_terms(state):
    """(m, 1/m, 1/I), each (N,), of ``state``: what :func:`advance` and :func:`free_flight`
    compute per call unless given (``masses=``) by a caller that advances the same particles
    many times (radii and densities are fixed during a run)."""
    mass = state.mass
    return mass, 1.0 / mass, 1.0 / state.inertia


def _mass_terms(state, masses):
    if masses is None:
        return mass_terms(state)
    if len(masses) != 3 or any(a.shape != (state.n,) for a in masses):
        raise ValueError(f"masses must be (m, 1/m, 1/I), three arrays of shape ({state.n},)")
    return masses


def free_flight(state, subset, dt, f_ext, m_ext, masses=None):
    """Advance the particles in ``subset`` by one velocity-Verlet step of ``dt`` under the fixed
    external loads only, with no contact evaluation.

    For particles that have no contact force at the start or the end of the step this is
    bit for bit what ``advance(state, subset, 1, dt, f_ext, m_ext, contacts)`` does (tested), at
    a fraction of its cost (one pass over the subset instead of two pair loops and two passes
    over all particles).  The caller guarantees that: the split particle step of
    :mod:`.handover` gives it only particles that no active pair touches and that no sub-stepped
    particle reached (``turbagg.coupling.mts``), and the coupled stepper counts the contacts
    between two free particles that nevertheless open unseen (``late_contacts``).
    The neighbour list is not checked here; the caller's look-ahead check covers it.
    ``masses``: optional :func:`mass_terms` of ``state``, as in :func:`advance`.
    """
    n = state.n
    _check_dt(dt)
    active = active_mask(n, subset)
    ld = _external_loads(f_ext, m_ext, n)
    free_flight_kernel(bodies(state, *_mass_terms(state, masses)), ld, active, dt, state.box)


#: Why the compiled sub-step loop returned to Python (:func:`make_substep_loop`).
DONE, REBUILD, JOIN = 0, 1, 2


@numba.njit(cache=True, inline="always", error_model="numpy")
def join_one(p, x, v, omega, image, inv_m, inv_i, f_ext, m_ext, has_ext, t, dt, box):
    """Bring the held particle p to the state the sub-steps would have given it, at time t
    since the start of the call, in free flight under its fixed loads: position
    x + t (v + t a / 2), and the half-step velocity and spin the loop holds after a drift,
    v + (t - dt / 2) a and Omega + (t - dt / 2) alpha (a = F_ext / m, alpha = M_ext / I;
    velocity Verlet integrates a constant acceleration exactly, so this is the sub-steps' own
    result up to round-off).  The position is wrapped, crossings counted in ``image``."""
    h = t - 0.5 * dt
    for c in range(3):
        a = 0.0
        w = 0.0
        if has_ext:
            a = f_ext[p, c] * inv_m[p]
            w = m_ext[p, c] * inv_i[p]
        xc, sft = wrap_coordinate(x[p, c] + t * (v[p, c] + 0.5 * t * a), box)
        image[p, c] += sft
        x[p, c] = xc
        v[p, c] += h * a
        omega[p, c] += h * w


@numba.njit(cache=True, error_model="numpy")
def join_in_flight(idx, b, ld, t, dt, box):
    """:func:`join_one` for the held particles ``idx``."""
    x, v, omega, image, inv_m, inv_i = b.x, b.v, b.omega, b.image, b.inv_m, b.inv_i
    f_ext, m_ext, has_ext = ld
    for q in range(idx.shape[0]):
        join_one(idx[q], x, v, omega, image, inv_m, inv_i, f_ext, m_ext, has_ext, t, dt, box)


def make_substep_loop(pair_loop_cached):
    """Compiled loop of velocity-Verlet sub-steps around one law's pair loop.

    ``run(s, k, since, b, pl, pa, ld, active, st, watched)`` (records of :mod:`.records`;
    ``st`` a Stepping, ``watched`` = (boundary pairs, touched flags)) continues from sub-step
    ``s`` (its pair forces in pa.f_pair) to ``k``: per sub-step gather_kick_drift then the pair
    loop with the spring increments on. It stops early, after a drift, when a particle moved
    more than skin / 2 since the list was built or the rebuild schedule is due (stop =
    REBUILD), or, with held particles in free flight (``st.obstacles`` False), when one of them
    came into contact range (stop = JOIN); it returns (s, since, stop, held, flight) and the
    caller rebuilds or joins the particles, then evaluates sub-step s. At s == k it closes with
    the last half kick (stop = DONE). Before each pair evaluation the boundary pairs (empty:
    none) are checked against their held partners (:func:`.boundary.held_partner_hits`, flags
    in ``touched``); held and flight are the numbers found."""

    @numba.njit(cache=True, error_model="numpy")
    def run(s, k, since, b, pl, pa, ld, active, st, watched):
        boundary, touched = watched
        dt, box = st.dt, st.box
        held = 0
        flight = 0
        while s < k:
            d2 = gather_kick_drift(pl, pa, b, ld, active, dt, box, s > 0, True)
            if d2 > st.half_skin2 or (st.rebuild_every > 0 and since >= st.rebuild_every):
                return s, since, REBUILD, held, flight
            if boundary.shape[0] > 0:
                h, g = held_partner_hits(boundary, pl, active, b, ld, box, (s + 1) * dt, st.obstacles, touched)
                held += h
                flight += g
                if g > 0 and not st.obstacles:
                    return s, since, JOIN, held, flight
            pair_loop_cached(b, box, pl, active, pa, dt, st.obstacles)
            since += 1
            s += 1
        gather_kick_drift(pl, pa, b, ld, active, dt, box, k > 0, False)
        return s, since, DONE, held, flight

    return run


_LOOPS = {}  # compiled sub-step loop per contact-law combination (ContactLaw.key)


def _substep_loop(law):
    if law.key not in _LOOPS:
        _LOOPS[law.key] = make_substep_loop(law.pair_loop_cached)
    return _LOOPS[law.key]


def _pair_eval(cs, state, b, active, dt, obstacles):
    cs.law.pair_loop_cached(b, state.box, pair_list(cs.nlist), active, pair_arrays(cs), dt, obstacles)
    cs.n_evaluations += 1
    cs._since_rebuild += 1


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


def _check_dt(dt):
    if not (dt > 0 and math.isfinite(dt)):
        raise ValueError(f"dt must be positive and finite, got {dt}")


def _external_loads(f_ext, m_ext, n):
    """The Loads record for the kernels: checked (N, 3) arrays, a missing one as zeros; both
    missing: has_ext False and empty placeholders the kernels do not read."""
    if f_ext is None and m_ext is None:
        return Loads(np.zeros((0, 3)), np.zeros((0, 3)), False)
    return Loads(_load(f_ext, n, "f_ext"), _load(m_ext, n, "m_ext"), True)


def advance(state, subset, k, dt, f_ext, m_ext, contacts, masses=None, reuse_forces=False,
            held="obstacles", watch=None):
    """Advance the particles in ``subset`` by ``k`` velocity-Verlet sub-steps of ``dt`` under
    fixed external forces ``f_ext`` and torques ``m_ext`` ((N, 3) or None for zero), with the
    contact law and history in ``contacts`` (a ContactSet). ``subset``: None (all), an index
    array, or a boolean mask (N,).

    Particles outside the subset are *held*: they do not move and keep their velocities.
    Contacts between two subset particles act on both; pairs of two held particles are not
    evaluated and keep their history. ``held`` (a key of :data:`HELD`) says what a held
    particle is for the subset:

    * ``"obstacles"``: a contact between a subset particle and a held one acts on the subset
      particle only; the held particle is an obstacle at its position, whose stored v and Omega
      still enter the relative velocity, and its reaction is dropped (momentum is exchanged with
      the held set, so choose subsets closed under contact);
    * ``"flight"``: the held particles are in free flight under ``f_ext`` and ``m_ext`` over
      the call, which the caller applies afterwards (:func:`free_flight` over k dt); pairs with
      a held particle are not evaluated, and at every sub-step each such pair is checked at the
      held particle's free-flight position (:mod:`.boundary`).  A held particle found in
      contact range *joins* the subset at that sub-step, in the state its free flight has then
      (:func:`join_in_flight`), before the sub-step's pair evaluation, and is flagged in
      ``watch.touched`` (``watch`` is required).  So the call, followed by the free flight of
      the particles never flagged, equals the call that advances every particle, up to
      round-off: until it joins, a held particle has no contact, and free flight is what the
      sub-steps would have given it.

    Positions stay wrapped; ``state.image`` counts crossings.
    ``masses``: optional :func:`mass_terms` of ``state`` (m, 1/m, 1/I), computed once by a
    caller that advances the same particles many times (the values computed here otherwise).
    ``reuse_forces``: skip the opening re-evaluation when the pair results of the previous
    ``advance`` still describe the present positions (``contacts.current``: no other evaluation
    and no history restored since; a list rebuild carries the results).  The caller vouches
    that no particle with a nonzero pair result was moved or given new velocities in between
    (the multiple-time-step loop moves only contact-free particles between its calls).  The
    opening half kick then uses the forces of the last sub-step, with half-step velocities in
    the dashpots, exactly as between the sub-steps of one call: k calls of one sub-step give one
    call of k sub-steps bit for bit.
    ``watch``: a :class:`.boundary.BoundaryWatch` (N particles): before every pair evaluation
    of a sub-step (time t since the call), each listed pair with one held endpoint is checked
    for contact range at the held particle's position and at its free-flight position under
    ``f_ext`` (:mod:`.boundary`), and both kinds of finding are counted; with obstacles the
    watch only counts (the pair law still sees the obstacles), with ``"flight"`` the particles
    found at their free-flight position join the subset.
    Returns the number of neighbour-list rebuilds done.
    """
    n = state.n
    if k < 0 or int(k) != k:
        raise ValueError(f"k must be a non-negative integer, got {k}")
    _check_dt(dt)
    k = int(k)
    if held not in HELD:
        raise ValueError(f"held must be one of {sorted(HELD)}, got {held!r}")
    obstacles = held == "obstacles"
    if not obstacles and watch is None:
        raise ValueError('held="flight" needs a watch (BoundaryWatch) to report the particles '
                         'that joined')
    cs = contacts
    active = active_mask(n, subset)
    ld = _external_loads(f_ext, m_ext, n)
    b = bodies(state, *_mass_terms(state, masses))
    rebuilds = int(update_list(cs, state, active))  # a rebuild keeps the pair results
    check_scales(cs)
    if not (reuse_forces and cs.current):  # forces at the current state, springs frozen
        _pair_eval(cs, state, b, active, 0.0, obstacles)
    cs.current = False
    run = _substep_loop(cs.law)
    touched = _NO_WATCH if watch is None else watch.touched
    boundary = _watched_pairs(cs, active, watch)
    s = 0
    while True:
        nl = cs.nlist
        st = Stepping(dt, state.box, (0.5 * nl.skin) ** 2,  # the skin the list was built with (neighbors.py)
                      cs.rebuild_every, obstacles)
        since0 = cs._since_rebuild
        s, since, stop, n_held, n_flight = run(s, k, since0, b, pair_list(nl), pair_arrays(cs), ld, active, st,
                                               (boundary, touched))
        cs.n_evaluations += since - since0
        cs._since_rebuild = since
        if watch is not None:
            watch.held += n_held
            watch.flight += n_flight
        if stop == DONE:
            break
        t = (s + 1) * dt  # the drift of sub-step s is done; its pair evaluation is not
        if stop == REBUILD:
            rebuild(cs, state)
            rebuilds += 1
            boundary = _watched_pairs(cs, active, watch)
            _watch(cs, state, active, watch, boundary, t, obstacles, b, ld)
        if not obstacles:
            boundary = _join_flagged(cs, state, active, watch, boundary, t, dt, b, ld)
        _pair_eval(cs, state, b, active, dt, obstacles)
        s += 1
    cs.current = True
    return rebuilds


#: What :func:`advance` makes of the particles outside its subset (key = its ``held``).
HELD = {
    "obstacles": "held at their positions; the law acts on the subset against them",
    "flight": "in free flight, absent for the law until one comes into range: it then joins",
}
_NO_WATCH = np.zeros(0, dtype=np.uint8)
_NO_PAIRS = np.zeros(0, dtype=np.int64)


def _watch(cs, state, active, watch, boundary, t, obstacles, b, ld):
    """Check the boundary pairs at time t (:func:`.boundary.held_partner_hits`), counted."""
    if boundary.shape[0] == 0:
        return
    h, g = held_partner_hits(boundary, pair_list(cs.nlist), active, b, ld, state.box, t, obstacles, watch.touched)
    watch.held += h
    watch.flight += g


def _join_flagged(cs, state, active, watch, boundary, t, dt, b, ld):
    """Join the flagged held particles at time t (:func:`join_in_flight`), then watch the
    pairs the joined ones bring to the boundary, until none is flagged; returns the boundary
    pairs of the grown subset."""
    while True:
        new = np.flatnonzero((watch.touched != 0) & (active == 0))
        if new.size == 0:
            return boundary
        join_in_flight(new, b, ld, t, dt, state.box)
        active[new] = 1
        boundary = pairs_with_active(cs.nlist, active, 1)
        _watch(cs, state, active, watch, boundary, t, False, b, ld)


def _watched_pairs(cs, active, watch):
    """The boundary pairs of the current list when ``watch`` is given, else none."""
    if watch is None:
        return _NO_PAIRS
    if watch.touched.shape != active.shape:
        raise ValueError(f"watch must be a BoundaryWatch for {active.shape[0]} particles")
    return pairs_with_active(cs.nlist, active, 1)
