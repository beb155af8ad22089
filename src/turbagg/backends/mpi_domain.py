"""Particles decomposed in space among MPI ranks: slabs along x, owned particles, their migration
and ghost copies, with the contact history travelling with its pair.

- **Ownership.** Rank r owns the particles whose centre x_0 lies in its slab [e_r, e_{r+1}) of
  the periodic box [0, L) (e_0 = 0, e_R = L; :meth:`SlabDomain.owner`). A particle is known on
  every rank by its global id (gid: its index in the run's particle arrays), which orders it
  wherever it is held.
- **Migration** (:meth:`SlabDomain.migrate`). Each rank sends the rows of its particles (state
  and whatever else travels with a particle) to the owners of their centres; they arrive sorted
  by gid. :meth:`SlabDomain.send_pairs` sends pair rows (keyed by the gids (i, j), i < j: the
  contact history) to the owners of both particles, sorted by (i, j) on arrival.
- **Ghosts** (:meth:`SlabDomain.ghosts`). The particles of the other ranks whose centre lies
  within ``halo`` of a rank's slab along x (periodic) are copied to it. With ``halo`` at least
  the neighbour list's cutoff, every pair that a list of all particles holds with one particle
  owned by a rank has its other particle there too, owned or a ghost, until the list is rebuilt.
  :meth:`Ghosts.forward` refreshes the copies from their owners.

Copies are exact (rows are moved, never recomputed), so a migration or a ghost exchange changes
where a value lives, not its bits. Each exchange is one ``MPI_Alltoallv`` per array, after one
``MPI_Alltoall`` of the row counts. Used by :mod:`turbagg.backends.mpi_dem`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["SlabDomain", "Ghosts"]


def _displacements(counts: np.ndarray) -> np.ndarray:
    return np.concatenate(([0], np.cumsum(counts)[:-1])).astype(np.int64)


def _route(comm, dest: np.ndarray):
    """(order, send counts, receive counts) for sending row k to rank dest[k]: the rows sorted by
    destination (stably), and how many go to and come from each rank."""
    size = comm.Get_size()
    order = np.argsort(dest, kind="stable")
    send = np.bincount(dest, minlength=size).astype(np.int64)
    recv = np.empty(size, dtype=np.int64)
    comm.Alltoall(send, recv)
    return order, send, recv


def _alltoallv(comm, rows: np.ndarray, send: np.ndarray, recv: np.ndarray) -> np.ndarray:
    """``rows`` (already in destination order, ``send[r]`` of them for rank r) exchanged: the
    rows from every rank, in rank order."""
    rows = np.ascontiguousarray(rows)
    tail = rows.shape[1:]
    width = int(np.prod(tail, dtype=np.int64))
    out = np.empty((int(recv.sum()),) + tail, dtype=rows.dtype)
    s, r = send * width, recv * width
    comm.Alltoallv([rows, (s, _displacements(s))], [out, (r, _displacements(r))])
    return out


class SlabDomain:
    """The slabs [e_r, e_{r+1}) of the ranks of ``comm`` in the periodic box [0, L) (module
    docstring). ``edges`` (R + 1,): e_0 = 0 ≤ … ≤ e_R = L."""

    def __init__(self, comm, edges, box: float):
        self.comm = comm
        self.rank, self.size = comm.Get_rank(), comm.Get_size()
        self.box = float(box)
        self.edges = np.asarray(edges, dtype=np.float64)
        if self.edges.shape != (self.size + 1,) or self.edges[0] != 0.0 or self.edges[-1] != self.box \
                or np.any(np.diff(self.edges) < 0):
            raise ValueError(f"slab edges must run from 0 to L = {self.box:g} in rank order, one more than "
                             f"the {self.size} ranks; got {self.edges.tolist()}")

    def owner(self, x: np.ndarray) -> np.ndarray:
        """The rank (N,) int64 whose slab holds each centre ``x`` (N, 3), wrapped into [0, L)."""
        r = np.searchsorted(self.edges, np.asarray(x)[:, 0], side="right") - 1
        return np.clip(r, 0, self.size - 1).astype(np.int64)

    @classmethod
    def equal(cls, comm, box: float) -> "SlabDomain":
        """R slabs of equal width L / R."""
        size = comm.Get_size()
        edges = np.arange(size + 1) * (float(box) / size)
        edges[-1] = float(box)
        return cls(comm, edges, box)

    @classmethod
    def planes(cls, comm, counts, n: int, box: float) -> "SlabDomain":
        """The slabs of a grid's planes: rank r's slab [x0_r h, (x0_r + counts[r]) h) with
        x0_r = counts[0] + … + counts[r-1] and h = L / n (the fluid's x-slabs, so that the rank
        of a particle holds the grid planes around its centre)."""
        starts = np.concatenate(([0], np.cumsum(np.asarray(counts, dtype=np.int64))))
        if starts[-1] != n:
            raise ValueError(f"the ranks' plane counts {list(counts)} must add up to the grid's {n} planes")
        edges = starts * (float(box) / n)
        edges[-1] = float(box)
        return cls(comm, edges, box)

    def exchange(self, dest: np.ndarray, *arrays: np.ndarray) -> list[np.ndarray]:
        """Row k of each array goes to rank ``dest[k]``; returns each array's rows received from
        every rank, by sending rank (each rank's in the order it sent them)."""
        order, send, recv = _route(self.comm, np.asarray(dest, dtype=np.int64))
        return [_alltoallv(self.comm, np.asarray(a)[order], send, recv) for a in arrays]

    def migrate(self, gid: np.ndarray, x: np.ndarray, rows: dict) -> tuple[np.ndarray, dict]:
        """Send this rank's particles (``gid`` (N,), centres ``x`` (N, 3), wrapped) with their
        ``rows`` ({name: (N, ...) array}; x among them if it should travel) to the owners of their
        centres. Returns (gid, rows) of the particles this rank owns afterwards, sorted by gid."""
        names = list(rows)
        got = self.exchange(self.owner(x), np.asarray(gid, dtype=np.int64), *(rows[k] for k in names))
        by_gid = np.argsort(got[0], kind="stable")
        return got[0][by_gid], {k: a[by_gid] for k, a in zip(names, got[1:])}

    def send_pairs(self, pairs: np.ndarray, rows: dict, dest_i: np.ndarray, dest_j: np.ndarray) -> tuple[np.ndarray, dict]:
        """Send pair k (``pairs`` (P, 2) gids i < j, with its ``rows``) to the ranks ``dest_i[k]``
        and ``dest_j[k]`` (the owners of its two particles; once where they are the same).
        Returns (pairs, rows) received, sorted by (i, j)."""
        pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
        if np.any(pairs[:, 0] >= pairs[:, 1]):
            raise ValueError("pairs must be (i, j) with i < j")
        other = np.flatnonzero(dest_j != dest_i)
        take = np.concatenate([np.arange(pairs.shape[0]), other])
        names = list(rows)
        got = self.exchange(np.concatenate([dest_i, dest_j[other]]), pairs[take], *(rows[k][take] for k in names))
        by_key = np.lexsort((got[0][:, 1], got[0][:, 0]))
        return got[0][by_key], {k: a[by_key] for k, a in zip(names, got[1:])}

    def distance_to_slab(self, x0: np.ndarray, r: int) -> np.ndarray:
        """The periodic distance along x of coordinates ``x0`` (N,) in [0, L) from slab ``r``
        (0 inside it)."""
        a, b = self.edges[r], self.edges[r + 1]
        inside = (x0 >= a) & (x0 < b)
        d = np.minimum(np.mod(a - x0, self.box), np.mod(x0 - b, self.box))
        return np.where(inside, 0.0, d)

    def outside(self, x: np.ndarray) -> tuple[float, float]:
        """How far the farthest of the centres ``x`` (N, 3), wrapped, lies outside this rank's
        slab below it and above it along x (periodic; 0 where none does): a point outside is
        below the slab when it is nearer to its lower edge than to its upper one."""
        a, b = self.edges[self.rank], self.edges[self.rank + 1]
        x0 = np.asarray(x)[:, 0]
        out = (x0 < a) | (x0 >= b)
        d_below, d_above = np.mod(a - x0[out], self.box), np.mod(x0[out] - b, self.box)
        below = d_below <= d_above
        return float(d_below[below].max(initial=0.0)), float(d_above[~below].max(initial=0.0))

    def ghosts(self, gid: np.ndarray, x: np.ndarray, halo: float) -> "Ghosts":
        """The ghost exchange of this rank's owned particles (``gid`` sorted, ``x`` (N, 3) their
        centres, every one in this rank's slab): each goes to every other rank whose slab is
        within ``halo`` of it along x (periodic). ``halo`` must be below L / 2, where the
        minimum image of a pair is unique."""
        if not 0.0 <= halo < 0.5 * self.box:
            raise ValueError(f"halo = {halo:g} must lie in [0, L/2) = [0, {0.5 * self.box:g})")
        gid = np.asarray(gid, dtype=np.int64)
        x0 = np.asarray(x)[:, 0]
        if np.any(self.owner(x) != self.rank):
            raise ValueError(f"rank {self.rank}: a particle given as owned lies outside its slab (migrate first)")
        idx, dest = [], []
        for r in range(self.size):
            if r == self.rank:
                continue
            near = np.flatnonzero(self.distance_to_slab(x0, r) < halo)
            idx.append(near)
            dest.append(np.full(near.size, r, dtype=np.int64))
        idx = np.concatenate(idx) if idx else np.zeros(0, dtype=np.int64)
        dest = np.concatenate(dest) if dest else np.zeros(0, dtype=np.int64)
        order, send, recv = _route(self.comm, dest)
        send_idx = idx[order]
        ghost_gid = _alltoallv(self.comm, gid[send_idx], send, recv)
        return Ghosts(self.comm, send_idx, send, recv, ghost_gid)


@dataclass
class Ghosts:
    """One ghost exchange (:meth:`SlabDomain.ghosts`): which owned rows go to which rank
    (``send_idx``, ``send`` counts per rank), and the ghosts received (``recv`` counts per rank,
    ``gid``: by sending rank, each rank's in ascending gid). Valid while the owned particles stay
    the same rows."""

    comm: object
    send_idx: np.ndarray
    send: np.ndarray
    recv: np.ndarray
    gid: np.ndarray

    @property
    def n(self) -> int:
        """The number of ghosts this rank holds."""
        return int(self.gid.size)

    def forward(self, *owned: np.ndarray) -> list[np.ndarray]:
        """The ghosts' rows of each owned array (N, ...) from their owners: (n, ...) each."""
        return [self.send_rows(np.asarray(a)[self.send_idx]) for a in owned]

    def send_rows(self, rows: np.ndarray) -> np.ndarray:
        """:meth:`forward` of rows already taken from the owned ones (``owned[send_idx]``), for a
        caller that takes them from larger arrays."""
        return _alltoallv(self.comm, rows, self.send, self.recv)
