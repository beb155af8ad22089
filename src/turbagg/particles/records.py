"""Records the DEM kernels take instead of long argument lists: named tuples of arrays, which
numba compiles as plain tuples (no copy, fields resolved at compile time).

Units and shapes as in :class:`turbagg.particles.state.ParticleState`; N particles, P listed
pairs. Each record is built from the live arrays (no copy), so a kernel writing through it
writes the particle state, the list or the contact arrays themselves.
"""
from __future__ import annotations

from collections import namedtuple

__all__ = ["Bodies", "Loads", "PairList", "PairArrays", "Stepping", "bodies", "pair_list", "pair_arrays"]

#: The particles: x, v, omega, image (N, 3; image int64 box crossings), radius, mass and the
#: inverse mass and moment of inertia inv_m, inv_i (N,).
Bodies = namedtuple("Bodies", ["x", "v", "omega", "image", "radius", "mass", "inv_m", "inv_i"])
#: Fixed external loads over a call: force f_ext and torque m_ext (N, 3); has_ext False: zero,
#: and the arrays are not read.
Loads = namedtuple("Loads", ["f_ext", "m_ext", "has_ext"])
#: A neighbour list: the pairs pi < pj (P,), the CSR rows of each particle's pairs as i
#: (row_ptr (N + 1,)) and as j (col_ptr (N + 1,), col_pair (P,)), and the positions at the
#: build x_ref (N, 3).
PairList = namedtuple("PairList", ["pi", "pj", "row_ptr", "col_ptr", "col_pair", "x_ref"])
#: A contact law's arrays on a list: its parameter record params, the history hist (P, 9), the
#: radius-only constants scales (P, 4), the pair results f_pair, ti_pair, tj_pair (P, 3) and
#: their gathered sums force, torque (N, 3).
PairArrays = namedtuple("PairArrays", ["params", "hist", "scales", "f_pair", "ti_pair", "tj_pair", "force",
                                       "torque"])
#: The sub-step loop's settings: step dt, box side, the squared half skin of the list's
#: rebuild test, the rebuild schedule (0: none) and whether held particles are obstacles.
Stepping = namedtuple("Stepping", ["dt", "box", "half_skin2", "rebuild_every", "obstacles"])


def bodies(state, mass, inv_m, inv_i) -> Bodies:
    """The :class:`Bodies` of a ParticleState with its mass terms."""
    return Bodies(state.x, state.v, state.omega, state.image, state.radius, mass, inv_m, inv_i)


def pair_list(nlist) -> PairList:
    """The :class:`PairList` of a :class:`turbagg.particles.neighbors.NeighborList`."""
    return PairList(nlist.pi, nlist.pj, nlist.row_ptr, nlist.col_ptr, nlist.col_pair, nlist.x_ref)


def pair_arrays(cs) -> PairArrays:
    """The :class:`PairArrays` of a :class:`turbagg.particles.contacts.ContactSet`."""
    return PairArrays(cs.law.params, cs.hist, cs.scales, cs.f_pair, cs.ti_pair, cs.tj_pair, cs.force, cs.torque)
