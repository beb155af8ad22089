"""The coupling on MPI ranks: interpolation and spreading on x-slabs of the grid, with one
exchange of ghost planes on each side (the rest of the coupling is the CPU's, on the particles).

Each rank holds the grid planes ``x0 <= i < x0 + nx`` of every field (mpi4py-fft's real slabs,
:mod:`turbagg.backends.mpi_fft`) and every particle, with the same bits on every rank
(:mod:`turbagg.backends.mpi_particles`). A particle belongs to the rank whose slab holds its
centre: the x-interval [x0 h, (x0 + nx) h), h = L / N
(:meth:`turbagg.backends.mpi_domain.SlabDomain.planes`, the rule by which a decomposition of
the particles in space assigns them). Its stencil (P nodes per direction,
:mod:`turbagg.coupling.stencil`) then reaches at most :func:`reach` planes below and above the
slab, one plane on each side included for the round-off of X / h at a slab's edge:

- **Interpolation**: each rank puts the last ``lo`` planes of the previous rank's slab before
  its own and the first ``hi`` planes of the next rank's after them (periodic in x; two
  ``MPI_Sendrecv``), sums the stencils of its particles with the CPU's gather kernels on that
  block (the same terms in the same order as a serial gather), and the values of all particles
  are added over the ranks (``MPI_Allreduce``; every value but one owner's is zero, so the sum
  is exact and the same bits on every rank). The block of the stepper's fields (the node-major
  buffer that ``store_pair`` fills once per fluid step and the ``n_p`` particle steps sample)
  is built once after each ``store_pair`` and reused until the next; any other fields get a
  block of their own per call.
- **Spreading**: each rank spreads its particles' forces into its slab and the ghost planes on
  both sides with the CPU's scatter kernel, sends each side's ghost planes to that neighbour
  and adds the ones it receives to its own edge planes (another order of the same additions as
  the serial scatter: the same sums to round-off, and the same total exactly as far as
  addition is exact).
- **Per-particle loads**: the local volume fraction phi and the fluid force and torque are
  computed by each rank for its share of the particles (phi: a run of the particles in cell
  order; the forces: a block of indices) and summed over the ranks, each value computed once,
  with the serial arithmetic.

Each particle is spread by one rank, so the total reaction, and the two-way momentum identity,
hold as in a serial run. What the ranks share per call: ``lo + hi`` planes of each field, and
the interpolated values, phi, or the fluid forces of all particles.

The interpolation and spreading of the particles a rank holds are :class:`SlabCoupling`'s, on
which :func:`coupling_kernels` builds the above. It also serves particles decomposed in space,
which may lie outside their rank's slab between two rebuilds of the decomposition: the ghost
planes then grow by the planes to the farthest of them (a reduction over the ranks per call).
"""
from __future__ import annotations

import math
import weakref
from dataclasses import replace

import numpy as np

from turbagg.coupling import interpolation, kernels, spreading
from turbagg.coupling.stencil import locate
from turbagg.fluid.grid import BOX_LENGTH

__all__ = ["SlabCoupling", "coupling_kernels", "reach"]


def reach(st) -> tuple[int, int]:
    """(lo, hi): the most grid planes below and above a slab that the stencil ``st`` (a
    :class:`turbagg.coupling.stencil.Stencil`) of a point in the slab touches. Along x, i_c =
    floor(X/h + shift) and the nodes are i_c - (P-1)//2 … i_c + P - 1 - (P-1)//2; one plane on
    each side more covers an X / h that rounds across the slab's edge."""
    lo = st.half - math.floor(st.shift) + 1
    hi = st.width - st.half + math.ceil(st.shift)
    return lo, hi


class SlabCoupling:
    """Interpolation and spreading of particles that this rank holds, on its x-slab of the grid
    and ghost planes on both sides: the particles may lie up to any distance outside the slab
    (a decomposition of the particles in space moves them to the owner of their centre only at
    its rebuilds), and the ghost planes grow to cover the farthest of them (one reduction over
    the ranks per call). Every rank calls each method together with the others."""

    def __init__(self, comm):
        self.slabs = _Slabs(comm)
        self.blocks = _Blocks()

    def written(self, fields_nm) -> None:
        """``fields_nm`` was written: a ghosted block of it is stale."""
        self.blocks.written(fields_nm)

    def ghosted(self, fields, lo: int, hi: int):
        """This rank's planes of ``fields`` (c, nx, N, N) node-major, with the previous rank's
        last ``lo`` planes before them and the next rank's first ``hi`` after them:
        (lo + nx + hi, N, N, c)."""
        nx = fields.shape[1]
        nm = np.moveaxis(fields, 0, -1)
        block = self.blocks.get(nm, (lo, hi))
        if block is None:
            block = np.empty((lo + nx + hi,) + nm.shape[1:], dtype=fields.dtype)
            block[lo:lo + nx] = nm
            self.slabs.fill_ghosts(block, lo, nx, hi)
            self.blocks.put(nm, (lo, hi), block)
        return block

    def located(self, x, n: int, nx: int, st, what: str, inside: bool = False):
        """(the stencil bases of the points ``x`` (M, 3), wrapped, in this rank's ghosted block's
        coordinates, their weights, lo, hi) for the stencil ``st`` on this rank's ``nx`` planes
        of an N = ``n`` grid. The ghost planes are :func:`reach`'s, and more where a point lies
        outside the slab (``inside``: the caller vouches that none does: no reduction)."""
        slabs = self.slabs
        lo, hi = reach(st)
        x = np.asarray(x)
        if not inside:
            from mpi4py import MPI

            below, above = slabs.domain(nx, n).outside(x)
            h = BOX_LENGTH / n
            extra = np.array([math.ceil(below / h), math.ceil(above / h)], dtype=np.int64)
            slabs.comm.Allreduce(MPI.IN_PLACE, extra, op=MPI.MAX)
            lo, hi = lo + int(extra[0]), hi + int(extra[1])
        x0 = slabs.start(nx, max(lo, hi), what)
        pts, w = locate(x, n, st)
        pts[:, 0] = np.mod(pts[:, 0] - x0 + lo, n)
        if np.any(pts[:, 0] + st.width > lo + nx + hi):
            from turbagg.backends import BackendError

            raise BackendError(f"{what}: a particle's stencil reaches beyond the ghost planes of "
                               f"rank {slabs.rank} (positions not wrapped into the box?)")
        return pts, w, lo, hi

    def interpolate(self, fields, x, scheme: str, inside: bool = False):
        """Values (M, c) at this rank's points ``x`` (M, 3) of the fields (c, nx, N, N) held in
        x-slabs: each a serial gather's sum, the same terms in the same order."""
        st = interpolation.get_scheme(scheme)
        nc, nx, n = fields.shape[0], fields.shape[1], fields.shape[2]
        local, w, lo, hi = self.located(x, n, nx, st, f"the {scheme} interpolation", inside)
        block = self.ghosted(fields, lo, hi)
        values = np.empty((local.shape[0], nc))
        order, _ = kernels.column_order(local, n, n, 1)
        if nc == 6:
            kernels.gather6_node_major(block, local, w, order, values)
        else:
            kernels.gather(np.moveaxis(block, -1, 0), local, w, order, values)
        return values

    def gradient_row(self, u_hat, backward, i):
        """Row i of [u; grad u] on this rank's planes from its block of the spectrum (its k_y
        share; :func:`turbagg.coupling.interpolation.velocity_gradient_row`)."""
        y0 = self.slabs.start(u_hat.shape[2])
        return interpolation.velocity_gradient_row(u_hat, backward, i,
                                                   k_slices=(slice(None), slice(y0, y0 + u_hat.shape[2]), slice(None)))

    def flow_at_particles(self, u_hat, x, scheme: str, backward):
        """:func:`turbagg.coupling.interpolation.flow_at_particles` at this rank's points ``x``
        from its block of the spectrum ``u_hat``."""
        return interpolation.flow_at_particles(
            u_hat, x, scheme, backward, interpolate=lambda f, p, sch, out=None: self.interpolate(f, p, sch),
            gradient_row=self.gradient_row)

    def spread_add(self, grid, x, force, kernel: str = "roma", scale: float = 1.0, parallel: bool = True,
                   inside: bool = False):
        """:func:`turbagg.coupling.spreading.spread_add` of this rank's points ``x`` and forces
        into the grid's x-slabs (this rank's planes (3, nx, N, N)): each rank spreads into its
        slab and the ghost planes, which it sends to its neighbours, who add them to their edge
        planes."""
        st = spreading.get_kernel(kernel)
        nx, n = grid.shape[1], grid.shape[2]
        local, w, lo, hi = self.located(x, n, nx, st, f"the {kernel} spreading kernel", inside)
        block = np.zeros((3, lo + nx + hi, n, n))
        f = np.ascontiguousarray(force, dtype=np.float64)
        s = float(scale) / (BOX_LENGTH / n) ** 3
        try:
            n_slabs, width = spreading._slabs(lo + nx + hi, st.width)
        except ValueError:  # a block too thin for two slabs: one after another
            parallel = False
        if parallel:
            order, start = kernels.column_order(local, n, n_slabs, width)
            kernels.scatter_slabs(block, local, w, f, s, order, start)
        else:
            kernels.scatter_serial(block, local, w, f, s)
        self.slabs.fold_ghosts(block, lo, nx, hi)
        grid += block[:, lo:lo + nx]
        return grid


def coupling_kernels(comm):
    """:class:`turbagg.backends.CouplingKernels` for fields in x-slabs on the ranks of ``comm``
    with every particle on every rank (module docstring): the CPU's functions except
    interpolate, flow_at_particles, store_pair, spread_add, local_volume_fraction and
    fluid_forces, which each rank computes for the particles of its slab (by centre) with a
    :class:`SlabCoupling`."""
    from turbagg.backends import cpu

    base = cpu.coupling()
    sc = SlabCoupling(comm)
    slabs = sc.slabs

    def store_pair(phys_a, phys_b, fields_nm, comp):
        base.store_pair(phys_a, phys_b, fields_nm, comp)
        sc.written(fields_nm)

    def mine(x, nx, n):
        return np.flatnonzero(slabs.domain(nx, n).owner(x) == slabs.rank)

    def interpolate(fields, x, scheme, out=None):
        """:func:`turbagg.coupling.interpolation.interpolate` of fields held in x-slabs:
        fields (c, nx, N, N) this rank's planes; x (M, 3) every particle, wrapped."""
        x = np.asarray(x)
        out = interpolation.check_out(out, x.shape[0], fields.shape[0])
        idx = mine(x, fields.shape[1], fields.shape[2])
        part = np.zeros((x.shape[0], fields.shape[0]))
        part[idx] = sc.interpolate(fields, x[idx], scheme, inside=True)
        slabs.add(part, out)
        return out

    def flow_at_particles(u_hat, x, scheme, backward):
        return interpolation.flow_at_particles(u_hat, x, scheme, backward, interpolate=interpolate,
                                               gradient_row=sc.gradient_row)

    def spread_add(grid, x, force, kernel="roma", scale=1.0, parallel=True):
        """:func:`turbagg.coupling.spreading.spread_add` into this rank's planes (3, nx, N, N)."""
        x = np.asarray(x)
        idx = mine(x, grid.shape[1], grid.shape[2])
        return sc.spread_add(grid, x[idx], np.asarray(force, dtype=np.float64)[idx], kernel, scale, parallel,
                             inside=True)

    def local_volume_fraction(x, radius, r_phi_factor):
        """:func:`turbagg.coupling.volume_fraction.local_volume_fraction`, each rank computing
        its share of the particles (in cell order), summed over the ranks."""
        phi = base.local_volume_fraction(x, radius, r_phi_factor, share=(slabs.rank, slabs.size))
        slabs.add_in_place(phi)
        return phi

    def fluid_forces(params, u, vorticity, v, omega, diameter, phi=None, force=None, moment=None):
        """:func:`turbagg.coupling.forces.fluid_forces`, each rank computing a block of the
        particles, summed over the ranks into ``force`` and ``moment``."""
        m = u.shape[0]
        force = np.empty((m, 3)) if force is None else force
        moment = np.empty((m, 3)) if moment is None else moment
        lo, hi = m * slabs.rank // slabs.size, m * (slabs.rank + 1) // slabs.size
        part = slice(lo, hi)
        d = np.broadcast_to(np.asarray(diameter, dtype=np.float64), (m,))
        base.fluid_forces(params, u[part], vorticity[part], v[part], omega[part], d[part],
                          None if phi is None else phi[part], force=force[part], moment=moment[part])
        force[:lo] = force[hi:] = moment[:lo] = moment[hi:] = 0.0
        slabs.add_in_place(force)
        slabs.add_in_place(moment)
        return force, moment

    return replace(base, interpolate=interpolate, flow_at_particles=flow_at_particles, store_pair=store_pair,
                   spread_add=spread_add,
                   local_volume_fraction=local_volume_fraction, fluid_forces=fluid_forces)


class _Blocks:
    """The ghosted blocks of the node-major buffers that ``store_pair`` writes, each valid until
    the next write into its buffer. Only such buffers are kept (the ranks call ``store_pair``
    and ``interpolate`` together, so every rank keeps and drops the same blocks); a block is
    dropped with its buffer, whose memory may then hold other fields."""

    def __init__(self):
        # (address, shape, strides) -> (weakref to the buffer, {(lo, hi): block})
        self._kept: dict[tuple, tuple] = {}

    @staticmethod
    def _key(nm):
        return nm.__array_interface__["data"][0], nm.shape, nm.strides

    def written(self, fields_nm) -> None:
        key = self._key(fields_nm)
        if key not in self._kept:
            weakref.finalize(fields_nm, self._kept.pop, key, None)
        self._kept[key] = (weakref.ref(fields_nm), {})

    def get(self, nm, ghosts):
        """The block of ``nm`` with ``ghosts`` (a key: the planes on each side), or None."""
        entry = self._kept.get(self._key(nm))
        return None if entry is None or entry[0]() is None else entry[1].get(ghosts)

    def put(self, nm, ghosts, block) -> None:
        entry = self._kept.get(self._key(nm))
        if entry is not None and entry[0]() is not None:
            entry[1][ghosts] = block


class _Slabs:
    """Where each rank's planes start along one axis, the slabs of their particles, and the
    exchanges of ghost planes with the neighbouring ranks (periodic: the last rank's next is the
    first)."""

    def __init__(self, comm):
        self.comm = comm
        self.rank, self.size = comm.Get_rank(), comm.Get_size()
        self.next, self.prev = (self.rank + 1) % self.size, (self.rank - 1) % self.size
        self._counts: dict[int, list] = {}
        self._domains: dict[tuple, object] = {}

    def _all(self, count: int) -> list:
        if count not in self._counts:
            self._counts[count] = self.comm.allgather(count)
        return self._counts[count]

    def start(self, count: int, ghosts: int = 0, what: str = "") -> int:
        """The first global index of this rank's ``count`` planes (all ranks ask together);
        BackendError on every rank when a rank holds fewer than the ``ghosts`` planes that
        ``what`` reaches into a neighbouring rank's slab."""
        counts = self._all(count)
        if min(counts) < ghosts:
            from turbagg.backends import BackendError

            raise BackendError(f"{what} reaches {ghosts} grid planes into a neighbouring MPI rank's slab, but a "
                               f"rank holds {min(counts)}: run on fewer ranks (at most N/{ghosts})")
        return int(sum(counts[: self.rank]))

    def domain(self, count: int, n: int):
        """The :class:`turbagg.backends.mpi_domain.SlabDomain` of the ranks' planes (``count``
        here) of an N = ``n`` grid: which rank's slab holds a particle's centre."""
        key = (count, n)
        if key not in self._domains:
            from .mpi_domain import SlabDomain

            self._domains[key] = SlabDomain.planes(self.comm, self._all(count), n, BOX_LENGTH)
        return self._domains[key]

    def fill_ghosts(self, block, lo: int, nx: int, hi: int) -> None:
        """block[:lo] = the previous rank's last planes and block[lo + nx:] = the next rank's
        first planes (node-major planes; this rank's own are block[lo:lo + nx])."""
        below = np.empty((lo,) + block.shape[1:], dtype=block.dtype)
        above = np.empty((hi,) + block.shape[1:], dtype=block.dtype)
        self.comm.Sendrecv(np.ascontiguousarray(block[lo:lo + hi]), dest=self.prev, recvbuf=above, source=self.next)
        self.comm.Sendrecv(np.ascontiguousarray(block[nx:lo + nx]), dest=self.next, recvbuf=below, source=self.prev)
        block[:lo] = below
        block[lo + nx:] = above

    def fold_ghosts(self, block, lo: int, nx: int, hi: int) -> None:
        """Add the ghost planes below this rank's own (block[:, :lo]) to the previous rank's last
        planes, and those above (block[:, lo + nx:]) to the next rank's first planes."""
        from_next = np.empty((block.shape[0], lo) + block.shape[2:])
        from_prev = np.empty((block.shape[0], hi) + block.shape[2:])
        self.comm.Sendrecv(np.ascontiguousarray(block[:, :lo]), dest=self.prev, recvbuf=from_next, source=self.next)
        self.comm.Sendrecv(np.ascontiguousarray(block[:, lo + nx:]), dest=self.next, recvbuf=from_prev,
                           source=self.prev)
        block[:, nx:lo + nx] += from_next
        block[:, lo:lo + hi] += from_prev

    def add(self, part, out) -> None:
        """out = the sum over the ranks of ``part``."""
        from mpi4py import MPI

        self.comm.Allreduce(part, out, op=MPI.SUM)

    def add_in_place(self, a) -> None:
        """a = the sum over the ranks of ``a`` (C-contiguous)."""
        from mpi4py import MPI

        self.comm.Allreduce(MPI.IN_PLACE, a, op=MPI.SUM)
