"""The coupling on MPI ranks: interpolation and spreading on x-slabs of the grid, with one
exchange of ghost planes each (the rest of the coupling is the CPU's, on the particles).

Each rank holds the grid planes ``x0 <= i < x0 + nx`` of every field (mpi4py-fft's real slabs,
:mod:`turbagg.backends.mpi_fft`) and every particle, with the same bits on every rank
(:mod:`turbagg.backends.mpi_particles`). A particle belongs
to the rank whose slab holds the base node of its stencil (:func:`turbagg.coupling.stencil.locate`,
P nodes per direction, the base the lowest), so its stencil reaches at most P - 1 planes into
the next rank's slab:

- **Interpolation**: each rank appends the first P - 1 planes of the next rank's slab (periodic
  in x) to its own, sums the stencils of its particles with the CPU's gather kernels on that
  block (the same terms in the same order as a serial gather), and the values of all particles
  are added over the ranks (``MPI_Allreduce``; every value but one owner's is zero, so the sum
  is exact and the same bits on every rank). The block of the stepper's fields (the node-major
  buffer that ``store_pair`` fills once per fluid step and the ``n_p`` particle steps sample)
  is built once after each ``store_pair`` and reused until the next; any other fields get a
  block of their own per call.
- **Spreading**: each rank spreads its particles' forces into its slab and P - 1 ghost planes
  above it with the CPU's scatter kernel, sends the ghost planes to the next rank and adds the
  ones it receives to its first planes (another order of the same additions as the serial
  scatter: the same sums to round-off, and the same total exactly as far as addition is exact).
- **Per-particle loads**: the local volume fraction phi and the fluid force and torque are
  computed by each rank for its share of the particles (phi: a run of the particles in cell
  order; the forces: a block of indices) and summed over the ranks, each value computed once,
  with the serial arithmetic.

Each particle is spread by one rank, so the total reaction, and the two-way momentum identity,
hold as in a serial run. What the ranks share per call: P - 1 planes of each field, and the
interpolated values, phi, or the fluid forces of all particles.
"""
from __future__ import annotations

import weakref
from dataclasses import replace

import numpy as np

from turbagg.coupling import interpolation, kernels, spreading
from turbagg.coupling.stencil import locate
from turbagg.fluid.grid import BOX_LENGTH

__all__ = ["coupling_kernels"]


def coupling_kernels(comm):
    """:class:`turbagg.backends.CouplingKernels` for fields in x-slabs on the ranks of ``comm``
    (module docstring): the CPU's functions except interpolate, flow_at_particles, store_pair,
    spread_add, local_volume_fraction and fluid_forces."""
    from turbagg.backends import cpu

    base = cpu.coupling()
    slabs = _Slabs(comm)
    blocks = _Blocks()

    def store_pair(phys_a, phys_b, fields_nm, comp):
        base.store_pair(phys_a, phys_b, fields_nm, comp)
        blocks.written(fields_nm)

    def ghosted(fields, ghosts: int):
        """This rank's planes of ``fields`` (c, nx, N, N) node-major, with the next rank's first
        ``ghosts`` planes appended: (nx + ghosts, N, N, c)."""
        nx = fields.shape[1]
        nm = np.moveaxis(fields, 0, -1)
        block = blocks.get(nm, ghosts)
        if block is None:
            block = np.empty((nx + ghosts,) + nm.shape[1:], dtype=fields.dtype)
            block[:nx] = nm
            slabs.fill_ghosts(block, nx)
            blocks.put(nm, ghosts, block)
        return block

    def interpolate(fields, x, scheme, out=None):
        """:func:`turbagg.coupling.interpolation.interpolate` of fields held in x-slabs:
        fields (c, nx, N, N) this rank's planes; x (M, 3) every particle."""
        st = interpolation.get_scheme(scheme)
        nc, nx, n = fields.shape[0], fields.shape[1], fields.shape[2]
        x0 = slabs.start(nx, st.width - 1, f"the {scheme} interpolation")
        pts, w = locate(x, n, st)
        out = interpolation.check_out(out, pts.shape[0], nc)
        mine, local = _owned(pts, x0, nx)
        block = ghosted(fields, st.width - 1)
        part = np.zeros((pts.shape[0], nc))
        values = np.empty((len(mine), nc))
        order, _ = kernels.column_order(local, n, n, 1)
        if nc == 6:
            kernels.gather6_node_major(block, local, w[mine], order, values)
        else:
            kernels.gather(np.moveaxis(block, -1, 0), local, w[mine], order, values)
        part[mine] = values
        slabs.add(part, out)
        return out

    def gradient_row(u_hat, backward, i):
        """Row i of [u; grad u] on this rank's planes from its block of the spectrum (its k_y
        share)."""
        y0 = slabs.start(u_hat.shape[2])
        return interpolation.velocity_gradient_row(u_hat, backward, i,
                                                   k_slices=(slice(None), slice(y0, y0 + u_hat.shape[2]), slice(None)))

    def flow_at_particles(u_hat, x, scheme, backward):
        return interpolation.flow_at_particles(u_hat, x, scheme, backward, interpolate=interpolate,
                                               gradient_row=gradient_row)

    def spread_add(grid, x, force, kernel="roma", scale=1.0, parallel=True):
        """:func:`turbagg.coupling.spreading.spread_add` into this rank's planes (3, nx, N, N)."""
        st = spreading.get_kernel(kernel)
        nx, n = grid.shape[1], grid.shape[2]
        x0 = slabs.start(nx, st.width - 1, f"the {kernel} spreading kernel")
        pts, w = locate(x, n, st)
        mine, local = _owned(pts, x0, nx)
        ghosts = st.width - 1
        block = np.zeros((3, nx + ghosts, n, n))
        f = np.ascontiguousarray(np.asarray(force, dtype=np.float64)[mine])
        s = float(scale) / (BOX_LENGTH / n) ** 3
        try:
            n_slabs, width = spreading._slabs(nx + ghosts, st.width)
        except ValueError:  # a block too thin for two slabs: one after another
            parallel = False
        if parallel:
            order, start = kernels.column_order(local, n, n_slabs, width)
            kernels.scatter_slabs(block, local, w[mine], f, s, order, start)
        else:
            kernels.scatter_serial(block, local, w[mine], f, s)
        slabs.fold_ghosts(block, nx)
        grid += block[:, :nx]
        return grid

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


def _owned(pts, x0: int, nx: int):
    """The particles whose stencil base lies in the planes ``x0 <= i < x0 + nx``, and their
    base nodes in this block's coordinates."""
    mine = np.flatnonzero((pts[:, 0] >= x0) & (pts[:, 0] < x0 + nx))
    local = pts[mine].copy()
    local[:, 0] -= x0
    return mine, local


class _Blocks:
    """The ghosted blocks of the node-major buffers that ``store_pair`` writes, each valid until
    the next write into its buffer. Only such buffers are kept (the ranks call ``store_pair``
    and ``interpolate`` together, so every rank keeps and drops the same blocks); a block is
    dropped with its buffer, whose memory may then hold other fields."""

    def __init__(self):
        # (address, shape, strides) -> (weakref to the buffer, {ghosts: block})
        self._kept: dict[tuple, tuple] = {}

    @staticmethod
    def _key(nm):
        return nm.__array_interface__["data"][0], nm.shape, nm.strides

    def written(self, fields_nm) -> None:
        key = self._key(fields_nm)
        if key not in self._kept:
            weakref.finalize(fields_nm, self._kept.pop, key, None)
        self._kept[key] = (weakref.ref(fields_nm), {})

    def get(self, nm, ghosts: int):
        entry = self._kept.get(self._key(nm))
        return None if entry is None or entry[0]() is None else entry[1].get(ghosts)

    def put(self, nm, ghosts: int, block) -> None:
        entry = self._kept.get(self._key(nm))
        if entry is not None and entry[0]() is not None:
            entry[1][ghosts] = block


class _Slabs:
    """Where each rank's planes start along one axis, and the exchanges of ghost planes with the
    neighbouring ranks (periodic: the last rank's next is the first)."""

    def __init__(self, comm):
        self.comm = comm
        self.rank, self.size = comm.Get_rank(), comm.Get_size()
        self.next, self.prev = (self.rank + 1) % self.size, (self.rank - 1) % self.size
        self._starts: dict[int, int] = {}

    def start(self, count: int, ghosts: int = 0, what: str = "") -> int:
        """The first global index of this rank's ``count`` planes (all ranks ask together);
        BackendError on every rank when a rank holds fewer than the ``ghosts`` planes that
        ``what`` reaches into the next rank's slab."""
        if count not in self._starts:
            counts = self.comm.allgather(count)
            self._starts[count] = (int(sum(counts[: self.rank])), min(counts))
        start, fewest = self._starts[count]
        if fewest < ghosts:
            from turbagg.backends import BackendError

            raise BackendError(f"{what} reaches {ghosts} grid planes into the next MPI rank's slab, but a rank "
                               f"holds {fewest}: run on fewer ranks (at most N/{ghosts})")
        return start

    def fill_ghosts(self, block, nx: int) -> None:
        """block[nx:] (node-major planes) = the next rank's first planes."""
        ghosts = block.shape[0] - nx
        recv = np.empty((ghosts,) + block.shape[1:], dtype=block.dtype)
        self.comm.Sendrecv(np.ascontiguousarray(block[:ghosts]), dest=self.prev, recvbuf=recv, source=self.next)
        block[nx:] = recv

    def fold_ghosts(self, block, nx: int) -> None:
        """Add the ghost planes block[:, nx:] of each rank to the first planes of the next."""
        ghosts = block.shape[1] - nx
        recv = np.empty((block.shape[0], ghosts) + block.shape[2:])
        self.comm.Sendrecv(np.ascontiguousarray(block[:, nx:]), dest=self.next, recvbuf=recv, source=self.prev)
        block[:, :ghosts] += recv

    def add(self, part, out) -> None:
        """out = the sum over the ranks of ``part``."""
        from mpi4py import MPI

        self.comm.Allreduce(part, out, op=MPI.SUM)

    def add_in_place(self, a) -> None:
        """a = the sum over the ranks of ``a`` (C-contiguous)."""
        from mpi4py import MPI

        self.comm.Allreduce(MPI.IN_PLACE, a, op=MPI.SUM)
