"""The collision sub-steps on MPI ranks: the contact clusters of a particle step shared out among
the ranks, each advanced by one rank, with the result the step of one process bit for bit.

These are the kernels of a DEM system that holds every particle on every rank (a coupled run
on ranks decomposes its particles in space instead: :mod:`turbagg.backends.mpi_stepper`; these
remain for a whole-set system on the ranks, as ``benchmarks/mpi_collision_steps.py`` times
them). Every rank runs the whole particle step of the multiple-time-step loop except its costly part: the ``n_c``
collision sub-steps of the sub-stepped set S (:func:`turbagg.particles.handover.advance_split`).
S is split into its clusters, the connected components of the graph whose edges are the listed
pairs (:mod:`turbagg.particles.contacts`) with both ends in S. Two clusters share no listed
pair, so within the step no contact force acts between them, and the sub-steps of one cluster
are the same arithmetic whether the others are advanced with it or not: each pair result is
computed from its own pair, and each particle sums its own pairs in the order of the list.

Each rank takes a share of the clusters (about equal particle counts, the largest clusters
first: the same plan on every rank, which all hold the same S and list) and advances it with the
others in free flight (``advance(held="flight")``, the exact hand-over), then the free
particles in free flight as in one process. Afterwards each rank sends the states of its
particles (x, v, Omega, image, and the contact force and torque) and the rows of their pairs
(history and pair results), and every rank writes them in: the ranks hold the same bits again.

Where the split could differ from one process the ranks notice it together and redo the step
the serial way, from a copy of the state taken before it:

- a rank rebuilt the neighbour list inside the sub-steps (a particle moved half the skin: the
  list, and the order in which particles sum their pairs, would differ between the ranks and
  from one process);
- a free particle joined the sub-steps (the hand-over) on two ranks, or on one rank while
  listed with a particle another rank advanced: then it may touch a cluster that its rank
  only saw in free flight.

Otherwise a particle that joins on one rank is that rank's, like its cluster. The hand-over
``"count"`` (held particles as obstacles, for measurements), and a sub-stepped set of fewer
than :data:`SPLIT_MIN_FRACTION` of the particles, run the serial way on every rank.

Cost per particle step: the components of S (``scipy.sparse.csgraph``), a copy of the particle
and pair arrays (for the redo), and one broadcast per rank of its particles' and pairs' rows.
"""
from __future__ import annotations

from dataclasses import replace
from functools import partial

import numba
import numpy as np

from turbagg.particles import integrator
from turbagg.particles.boundary import BoundaryWatch
from turbagg.particles.handover import advance_split as serial_split, check_split
from turbagg.particles.held import HeldSet

__all__ = ["particle_kernels", "share_clusters"]

#: The smallest share of the particles in the sub-stepped set for which the split is used: below
#: it the ranks take the step the serial way. The split's own cost (the copy for a redo, the
#: components, the broadcasts) grows with all particles and listed pairs, what it saves with
#: the sub-stepped ones times n_c. From the costs in docs/performance.md ("MPI", the collision
#: sub-steps shared out by cluster) the two break even near 1/25 of the particles on 2 ranks;
#: 1/8 leaves a margin for the imbalance between the ranks.
SPLIT_MIN_FRACTION = 0.125
#: The per-particle arrays of the state and of the contact set that a step changes.
STATE_ROWS = ("x", "v", "omega", "image")
CONTACT_ROWS = ("force", "torque")
#: The per-pair arrays of the contact set that a step changes.
PAIR_ROWS = ("hist", "f_pair", "ti_pair", "tj_pair")


def particle_kernels(comm):
    """:class:`turbagg.backends.ParticleKernels` on the ranks of ``comm``: the CPU's, with
    ``advance_split`` sharing the clusters out (module docstring). Its attribute ``redone``
    counts the particle steps that were redone the serial way."""
    from turbagg.backends import cpu

    rank, size = comm.Get_rank(), comm.Get_size()

    def advance_split(state, sub, n_c, dt_p, f_ext, m_ext, contacts, masses=None, reuse_forces=False,
                      handover="join"):
        check_split(state, sub, handover)
        if size == 1 or handover != "join" or np.count_nonzero(sub) < max(1.0, SPLIT_MIN_FRACTION * state.n):
            return serial_split(state, sub, n_c, dt_p, f_ext, m_ext, contacts, masses, reuse_forces, handover)
        cs = contacts
        owner = share_clusters(cs.nlist.pi, cs.nlist.pj, sub, size)
        saved = _save(state, cs)
        mine = owner == rank
        watch = BoundaryWatch(state.n)
        rebuilds = integrator.advance(state, mine, n_c, dt_p / n_c, f_ext, m_ext, cs, masses,
                                      reuse_forces=reuse_forces, held="flight", watch=watch)
        joined = np.flatnonzero(watch.touched)
        integrator.free_flight(state, ~sub & (watch.touched == 0), dt_p, f_ext, m_ext, masses)
        every_joined = comm.allgather(joined)
        if comm.allreduce(rebuilds) or not _claim(owner, every_joined, cs.nlist.pi, cs.nlist.pj):
            _restore(state, cs, saved)
            advance_split.redone += 1
            return serial_split(state, sub, n_c, dt_p, f_ext, m_ext, cs, masses, reuse_forces, handover)
        _share(comm, state, cs, owner, saved)
        added = sum(int(j.size) for j in every_joined)
        sub |= owner >= 0
        return {"rebuilds": 0, "added": added, "frozen_contacts": 0, "missed_contacts": 0}

    advance_split.redone = 0
    return replace(cpu.particles(), advance_split=advance_split,
                   hold=partial(HeldSet, integrator.advance, advance_split))


def share_clusters(pi, pj, sub, size: int) -> np.ndarray:
    """The rank (0 … size − 1) that advances each particle of ``sub`` (bool (N,)), -1 for the
    others: the clusters of ``sub`` (components of the listed pairs ``pi``, ``pj`` with both
    ends in it), largest first (ties: the cluster holding the lowest particle index), cut into
    ``size`` consecutive runs of about equal particle counts (each rank's count within one
    cluster of the mean)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = sub.shape[0]
    owner = np.full(n, -1, dtype=np.int64)
    members = np.flatnonzero(sub)
    if members.size == 0:
        return owner
    local = np.full(n, -1, dtype=np.int64)
    local[members] = np.arange(members.size)
    both = sub[pi] & sub[pj]
    a, b = local[pi[both]], local[pj[both]]
    graph = coo_matrix((np.ones(a.size, dtype=np.int8), (a, b)), shape=(members.size, members.size))
    count, label = connected_components(graph, directed=False)
    sizes = np.bincount(label, minlength=count)
    first = np.full(count, members.size, dtype=np.int64)
    np.minimum.at(first, label, np.arange(members.size))
    order = np.lexsort((first, -sizes))
    before = np.cumsum(sizes[order]) - sizes[order]  # particles of the clusters ahead in that order
    to_rank = np.empty(count, dtype=np.int64)
    to_rank[order] = np.minimum(before * size // members.size, size - 1)
    owner[members] = to_rank[label]
    return owner


def _claim(owner, every_joined, pi, pj) -> bool:
    """Give each particle that joined on a rank to that rank (``owner`` in place); False where
    the split may differ from one process: a particle joined on two ranks, or a listed pair
    joins the particles of two ranks (module docstring)."""
    for r, joined in enumerate(every_joined):
        if np.any(owner[joined] >= 0):
            return False
        owner[joined] = r
    a, b = owner[pi], owner[pj]
    return not np.any((a >= 0) & (b >= 0) & (a != b))


def _save(state, cs) -> dict:
    """What a step changes, for a redo: copies of the rows and the contact set's list and
    counters (a rebuild replaces the list and its arrays)."""
    saved = {name: getattr(state, name).copy() for name in STATE_ROWS}
    saved.update({name: getattr(cs, name).copy() for name in CONTACT_ROWS + PAIR_ROWS})
    saved.update(nlist=cs.nlist, scales=cs.scales, n_rebuilds=cs.n_rebuilds, n_evaluations=cs.n_evaluations,
                 current=cs.current, _since_rebuild=cs._since_rebuild)
    return saved


def _restore(state, cs, saved) -> None:
    for name in STATE_ROWS:
        np.copyto(getattr(state, name), saved[name])
    for name in CONTACT_ROWS:
        np.copyto(getattr(cs, name), saved[name])
    for name in PAIR_ROWS + ("nlist", "scales", "n_rebuilds", "n_evaluations", "current", "_since_rebuild"):
        setattr(cs, name, saved[name])


def _share(comm, state, cs, owner, saved) -> None:
    """Each rank's particles' rows and the rows of its pairs that the step changed, written into
    every rank's arrays (one broadcast per rank, of float64: the image counts and pair indices
    are exact in it). A pair that a rank does not evaluate gets zero results and keeps its
    history on that rank (the pair loop's rule), so the pairs to send are those with a nonzero
    result or a changed history: the pairs in contact."""
    rank = comm.Get_rank()
    pair_owner = np.maximum(owner[cs.nlist.pi], owner[cs.nlist.pj])  # one owner at most (_claim)
    particle_arrays = [getattr(state, name) for name in STATE_ROWS] + [getattr(cs, name) for name in CONTACT_ROWS]
    pair_arrays = [getattr(cs, name) for name in PAIR_ROWS]
    p_width = sum(a.shape[1] for a in particle_arrays)
    q_width = 1 + sum(a.shape[1] for a in pair_arrays)
    for r in range(comm.Get_size()):
        rows = np.flatnonzero(owner == r)
        pairs = _changed(cs, saved, np.flatnonzero(pair_owner == r)) if rank == r else None
        count = comm.bcast(None if pairs is None else pairs.size, root=r)
        buf = np.empty(rows.size * p_width + count * q_width)
        index = buf[rows.size * p_width:rows.size * p_width + count]
        by_row = _views(buf, rows.size, particle_arrays)
        by_pair = _views(buf[rows.size * p_width + count:], count, pair_arrays)
        if rank == r:
            index[:] = pairs
            for a, view in by_row:
                _take(a, rows, view)
            for a, view in by_pair:
                _take(a, pairs, view)
        comm.Bcast(buf, root=r)
        if rank != r:
            pairs = index.astype(np.int64)
            for a, view in by_row:
                _put(a, rows, view)
            for a, view in by_pair:
                _put(a, pairs, view)


@numba.njit(cache=True)
def _take(a, idx, out):
    """out[k] = a[idx[k]] row by row (a compiled loop: the rows are short)."""
    for k in range(idx.shape[0]):
        for c in range(a.shape[1]):
            out[k, c] = a[idx[k], c]


@numba.njit(cache=True)
def _put(a, idx, src):
    """a[idx[k]] = src[k] row by row."""
    for k in range(idx.shape[0]):
        for c in range(a.shape[1]):
            a[idx[k], c] = src[k, c]


@numba.njit(cache=True)
def _changed_mask(pairs, hist, before, f_pair, ti_pair, tj_pair):
    """Whether each pair of ``pairs`` has a nonzero result or a history other than ``before``,
    bit for bit (int64 views: a -0.0 counts)."""
    keep = np.zeros(pairs.shape[0], dtype=np.bool_)
    for k in range(pairs.shape[0]):
        q = pairs[k]
        for c in range(3):
            if f_pair[q, c] != 0 or ti_pair[q, c] != 0 or tj_pair[q, c] != 0:
                keep[k] = True
        for c in range(hist.shape[1]):
            if hist[q, c] != before[q, c]:
                keep[k] = True
    return keep


def _views(buf, count: int, arrays):
    """(array, (count, width) view of ``buf``) for each array in turn."""
    out, at = [], 0
    for a in arrays:
        w = a.shape[1]
        out.append((a, buf[at:at + count * w].reshape(count, w)))
        at += count * w
    return out


def _changed(cs, saved, pairs):
    """The pairs of ``pairs`` with a nonzero pair result or a history other than before the
    step, compared bit for bit (so a -0.0 counts)."""
    bits = [a.view(np.int64) for a in (cs.hist, saved["hist"], cs.f_pair, cs.ti_pair, cs.tj_pair)]
    return pairs[_changed_mask(pairs, *bits)]
