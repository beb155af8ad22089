"""Contact bookkeeping for one particle set: composed law, neighbour list, pair history, and the
pair/particle force buffers. Plain data plus explicit functions; no global state.
"""
from dataclasses import dataclass, field

import numpy as np

from .contact.compose import H_BONDED, HIST_SIZE, ContactLaw, gather, pair_scales, validate_setup
from .history import carry_rows, empty_history, match_keys, merge_history
from .neighbors import NeighborList, build_neighbor_list, lookahead, needs_rebuild
from .records import bodies, pair_arrays, pair_list

#: When a flight does not fit in the skin even right after a rebuild, :func:`cover_flight`
#: widens the skin to this many times what is needed, so that the list then lasts a few steps
#: (the default skin, 0.1 r_max, is often below the reach of one coupled particle step:
#: 2 |v| dt_p = 1e-3 at |v| = 1, dt_p = 5e-4). It changes no result, only the list's length.
SKIN_GROWTH = 4.0


def default_skin(radius, box=None):
    """Default neighbour skin, as a fraction of the largest radius: 0.1 (a particle may move
    0.05 r before the list is rebuilt) in dense sets, up to 1.0 in dilute gases.

    A uniform gas at volume fraction phi lists about 24 phi skin / r pairs per particle that
    are not in contact; skin = 0.02 r / phi (clipped to [0.1 r, r]) keeps that near 0.5 while
    a dilute gas rebuilds up to 10x less often (a rebuild costs ~100 sub-steps of drift there).
    The list is a superset of the contacts either way, so the skin changes no result. Without
    ``box`` (volume fraction unknown) 0.1 r."""
    r = float(np.max(radius))
    if box is None:
        return 0.1 * r
    phi = (4.0 / 3.0) * np.pi * float(np.sum(np.asarray(radius, float) ** 3)) / float(box) ** 3
    return r * float(np.clip(0.02 / max(phi, 1e-300), 0.1, 1.0))


@dataclass
class ContactSet:
    """Everything the force evaluation of one particle set needs between steps.

    law        composed ContactLaw
    gap        search gap beyond r_i + r_j kept in the list (>= the JKR separation gap)
    skin       extra margin; rebuild once a particle moved skin / 2
    rebuild_every  also rebuild every this many force evaluations (0 = only on displacement)
    nlist, hist    current pair list and its (P, HIST_SIZE) history
    force, torque  (N, 3) contact force/torque on each particle from the last evaluation
    scales     (P, 4) per-pair constants (r_eff, F_c, a0, delta_c) of the current list,
               computed from the radii at each build (compose.pair_scales)
    current    f_pair/ti_pair/tj_pair hold the law at the particles' present positions: set by
               ``integrator.advance`` when it returns (its last pair evaluation follows its
               last drift), kept by :func:`rebuild` (which carries the pair results), cleared
               by :func:`set_history`; see ``advance(reuse_forces=...)``
    """

    law: ContactLaw
    gap: float
    skin: float
    rebuild_every: int = 0
    nlist: NeighborList = None
    hist: np.ndarray = None
    force: np.ndarray = field(default=None, repr=False)
    torque: np.ndarray = field(default=None, repr=False)
    f_pair: np.ndarray = field(default=None, repr=False)
    ti_pair: np.ndarray = field(default=None, repr=False)
    tj_pair: np.ndarray = field(default=None, repr=False)
    scales: np.ndarray = field(default=None, repr=False)
    n_rebuilds: int = 0
    n_evaluations: int = 0
    current: bool = False
    _since_rebuild: int = 0


def list_parameters(law, state, skin=None):
    """(gap, skin) of the neighbour list of ``state``: the search gap is the law's separation
    gap, the skin ``skin`` or :func:`default_skin`; the law is checked against the set's radii
    and densities at that gap (``validate_setup``)."""
    skin = default_skin(state.radius, state.box) if skin is None else float(skin)
    gap = law.separation_gap(state.radius)
    validate_setup(law, state.radius, state.density, gap)
    return gap, skin


def make_contact_set(law, state, skin=None, rebuild_every=0):
    """ContactSet for ``state`` with the list parameters of :func:`list_parameters`; builds the
    first neighbour list with empty history."""
    gap, skin = list_parameters(law, state, skin)
    cs = ContactSet(law, gap, skin, int(rebuild_every))
    n = state.n
    cs.force = np.zeros((n, 3))
    cs.torque = np.zeros((n, 3))
    rebuild(cs, state)
    return cs


def rebuild(cs, state):
    """Rebuild the pair list, carrying the history and the last pair results of the surviving
    pairs (a pair new to the list was farther than the old list's reach, so out of contact
    range: zero results).  A rebuild therefore changes no result and keeps ``cs.current``: a
    rebuild between two ``advance`` calls (the coupled stepper's look-ahead check) leaves the
    reuse of the pair forces as it was."""
    new = build_neighbor_list(state.x, state.radius, state.box, cs.gap, cs.skin)
    if cs.nlist is None:
        cs.hist = empty_history(new.n_pairs)
        _install_list(cs, state, new)
    else:
        old, current = cs.nlist.keys, cs.current
        pos, found = match_keys(old, new.keys)
        results = [carry_rows(a, pos, found, new.n_pairs)
                   for a in (cs.f_pair, cs.ti_pair, cs.tj_pair)]
        cs.hist = merge_history(old, cs.hist, new.keys)
        _install_list(cs, state, new)
        cs.f_pair, cs.ti_pair, cs.tj_pair = results
        cs.current = current
    cs.n_rebuilds += 1


def adopt_list(cs, state, new, hist, results):
    """Install a list built elsewhere (a rebuild that carried the rows by other keys, as the
    distributed DEM does by global ids) with its history (P, HIST_SIZE) and pair results
    (f_pair, ti_pair, tj_pair), each (P, 3)."""
    if hist.shape != (new.n_pairs, HIST_SIZE) or any(a.shape != (new.n_pairs, 3) for a in results):
        raise ValueError(f"history and pair results must have {new.n_pairs} rows")
    _install_list(cs, state, new)
    cs.hist = hist
    cs.f_pair, cs.ti_pair, cs.tj_pair = results


def _install_list(cs, state, new):
    cs.nlist = new
    p = new.n_pairs
    cs.f_pair = np.zeros((p, 3))
    cs.ti_pair = np.zeros((p, 3))
    cs.tj_pair = np.zeros((p, 3))
    cs.scales = np.empty((p, 4))
    pair_scales(state.radius, new.pi, new.pj, cs.law.params, cs.scales)
    cs._since_rebuild = 0
    cs.current = False


def cover_flight(cs, state, v, accel, dt, safety, margin):
    """Keep in the list every pair that could come within ``margin`` of contact (a gap below
    ``margin``) while each particle flies x + v t + a t^2/2 for t <= dt, with reach
    s_i = safety (|v_i| + |a_i| dt/2) dt (``safety`` >= 1 bounds the flight itself).

    A pair missing from the list had a gap of at least gap + skin at the build; after the
    displacements d_i since then it cannot come within ``margin`` while max_i (d_i + s_i) <
    (gap + skin - margin)/2. Otherwise the list is rebuilt, first widening the skin to
    :data:`SKIN_GROWTH` (2 max s_i + margin - gap) when it is below 2 max s_i + margin - gap.
    Neither changes a result. Returns (rebuilt, widened)."""
    total, reach = lookahead(state.x, cs.nlist.x_ref, v, accel, state.box, dt, safety)
    return cover(cs, total, reach, margin, lambda: rebuild(cs, state))


def cover(holder, total: float, reach: float, margin: float, relist) -> tuple[bool, bool]:
    """The step of :func:`cover_flight` after its look-ahead, for ``holder`` (anything with the
    list's ``gap`` and a settable ``skin``: a ContactSet, a device or distributed twin): when
    :func:`covering_skin` asks for it, set the skin and call ``relist()``. Returns (rebuilt,
    widened)."""
    due, skin = covering_skin(total, reach, holder.gap, holder.skin, margin)
    if not due:
        return False, False
    widened = skin != holder.skin
    holder.skin = skin
    relist()
    return True, widened


def covering_skin(total: float, reach: float, gap: float, skin: float, margin: float) -> tuple[bool, float]:
    """The rule of :func:`cover_flight` on the look-ahead's maxima ``total`` = max_i (d_i + s_i)
    and ``reach`` = max_i s_i: (whether the list must be rebuilt, the skin to build it with)."""
    if total < 0.5 * (gap + skin - margin):
        return False, skin
    need = 2.0 * reach + margin - gap
    return True, (SKIN_GROWTH * need if skin <= need else skin)


def listed_pairs(cs):
    """(pi, pj, bonded) of the current list: the pairs (P,) int64 and their bonded flags (P,)
    float64, nonzero = in contact (a view of the history)."""
    return cs.nlist.pi, cs.nlist.pj, cs.hist[:, H_BONDED]


def evaluated(cs):
    """Whether the contact law has been evaluated on this set since it was made or restored
    (before that, an overlapping pair is not yet bonded in the history)."""
    return cs.n_evaluations > 0


def scheduled_rebuild(cs) -> bool:
    """Whether the schedule asks for a rebuild: ``rebuild_every`` force evaluations since the
    last one (0: never)."""
    return cs.rebuild_every > 0 and cs._since_rebuild >= cs.rebuild_every


def update_list(cs, state, active):
    """Rebuild if the schedule or the skin criterion asks for it. Returns True if rebuilt."""
    if scheduled_rebuild(cs) or needs_rebuild(cs.nlist, state.x, state.box, active):
        rebuild(cs, state)
        return True
    return False


def evaluate(cs, state, active, dt_hist, mass=None):
    """Contact forces and torques on the active particles at the current state, written to
    cs.force / cs.torque (zero rows for inactive particles). Tangential histories advance by
    ``dt_hist`` (0 re-evaluates forces without integrating the springs). Pairs with neither
    particle active keep their history untouched."""
    mass = state.mass if mass is None else mass
    check_scales(cs)
    pl, pa = pair_list(cs.nlist), pair_arrays(cs)
    b = bodies(state, mass, 1.0 / mass, 1.0 / state.inertia)
    cs.law.pair_loop_cached(b, state.box, pl, active, pa, dt_hist)
    gather(pl, pa, active)
    cs.n_evaluations += 1
    cs._since_rebuild += 1
    cs.current = False


def check_scales(cs):
    """The per-pair constants must belong to the current list (set by rebuild/set_history)."""
    if cs.scales is None or cs.scales.shape != (cs.nlist.n_pairs, 4):
        raise ValueError("ContactSet.scales does not match the pair list: replace nlist only "
                         "through contacts.rebuild or set_history")


def get_history(cs):
    """Copy of the pair history: {'keys': (P,) int64 i N + j, 'hist': (P, HIST_SIZE)}."""
    return {"keys": cs.nlist.keys.copy(), "hist": cs.hist.copy()}


def history_rows(data):
    """(keys (P,) int64, hist (P, HIST_SIZE) float64) of a history saved by :func:`get_history`,
    checked: a ValueError names a wrong shape or keys that do not strictly increase."""
    keys = np.asarray(data["keys"], dtype=np.int64)
    hist = np.asarray(data["hist"], dtype=np.float64)
    if hist.shape != (keys.shape[0], HIST_SIZE):
        raise ValueError(f"history must have shape ({keys.shape[0]}, {HIST_SIZE}), "
                         f"got {hist.shape}")
    if keys.shape[0] > 1 and np.any(np.diff(keys) <= 0):
        raise ValueError("history keys must be strictly increasing")
    return keys, hist


def set_history(cs, state, data):
    """Restore a history saved by :func:`get_history` onto a fresh list for ``state``."""
    keys, hist = history_rows(data)
    new = build_neighbor_list(state.x, state.radius, state.box, cs.gap, cs.skin)
    cs.hist = merge_history(keys, hist, new.keys)
    _install_list(cs, state, new)
