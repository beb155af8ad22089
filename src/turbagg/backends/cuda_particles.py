"""The CUDA lowering of one DEM collision sub-step: the pair loop and the particle pass of
:mod:`turbagg.particles.integrator`, as numba-cuda kernels that call the same point functions.

A sub-step is two kernels, as on the CPU (:func:`turbagg.particles.integrator.make_substep_loop`):

* the pair kernel, one thread per listed pair: the composed contact law's ``pair_one``
  (:func:`turbagg.particles.contact.compose.make_pair_one`, the body of the CPU's parallel
  pair loop: the law on the pair's minimum-image separation, with the skip rules of
  :func:`~turbagg.particles.contact.compose.make_pair_loop`: inactive pairs, held particles as
  obstacles, far unbonded pairs rejected); each pair writes only its own rows, so no race;
* the particle pass, one thread per particle (:func:`turbagg.particles.integrator.pass_one`,
  the body of the CPU's parallel loop): the CSR gather of the pair results in their fixed
  order, the closing half kick, the opening half kick and drift of the next sub-step, and each
  particle's squared displacement since the list was built (the rebuild test reads their
  maximum).

The free flight, the hand-over's watch of the boundary pairs and the joins in flight are one
thread per particle or pair too (:func:`~turbagg.particles.integrator.free_flight_one`,
:func:`turbagg.particles.boundary.partner_hit`, :func:`~turbagg.particles.integrator.join_one`).

The gather needs no atomic additions, so a sub-step is deterministic and does not depend on
the launch configuration. The contact law is compiled with the CPU's fast-math subset
(:data:`turbagg.particles.contact._vec.FASTMATH`) on the CPU; in the simulator the same
expressions run in plain IEEE arithmetic, so the pair results agree with the CPU's to round-off;
the particle pass has no fast-math and gives the CPU's bits from the same pair results.

:mod:`turbagg.backends.cuda_dem` drives them, with the neighbour list rebuilt on the device by
:mod:`turbagg.backends.cuda_neighbors`. These kernels are checked against the CPU ones
(tests/unit/test_cuda_particles.py) and timed on a device by benchmarks/gpu/measure.py.
"""
from __future__ import annotations

import math

from numba import cuda

from turbagg.particles.boundary import partner_hit
from turbagg.particles.integrator import free_flight_one, join_one, pass_one
from turbagg.particles.neighbors import displacement2, flight_reach

from .cuda_launch import THREADS, blocks as _blocks, device_function

__all__ = ["pair_kernel", "pairs", "gather_kick_drift", "substep", "free_flight", "partner_hits", "join",
           "max_displacement", "lookahead"]

_PAIR_KERNELS: dict = {}


def _pair_body(pair_one):
    def kernel(b, box, pl, active, pa, dt, obstacles):
        k = cuda.grid(1)
        if k < pl.pi.shape[0]:
            pair_one(k, pl.pi[k], pl.pj[k], active, b.x, b.v, b.omega, b.radius, b.mass, pa.params, pa.scales, pa.hist,
                     pa.f_pair, pa.ti_pair, pa.tj_pair, box, dt, obstacles)

    pair_one = device_function(pair_one)
    return kernel


def pair_kernel(law):
    """The compiled CUDA pair kernel of a :class:`~turbagg.particles.contact.compose.ContactLaw`,
    one per combination of models, ``kernel[blocks, THREADS](b, box, pl, active, pa, dt,
    obstacles)`` on the records of :mod:`turbagg.particles.records`."""
    if law.key not in _PAIR_KERNELS:
        _PAIR_KERNELS[law.key] = cuda.jit(_pair_body(law.pair_one))
    return _PAIR_KERNELS[law.key]


_partner_hit, _pass_one = device_function(partner_hit), device_function(pass_one)
_displacement2, _flight_reach = device_function(displacement2), device_function(flight_reach)


def _gather_kick_drift_kernel(pl, pa, b, ld, active, dt, box, close_kick, drift, disp2):
    p = cuda.grid(1)
    if p < b.x.shape[0]:
        disp2[p] = _pass_one(p, active, pl.row_ptr, pl.col_ptr, pl.col_pair, pa.f_pair, pa.ti_pair, pa.tj_pair,
                             pa.force, pa.torque, b.x, b.v, b.omega, b.image, b.inv_m, b.inv_i, pl.x_ref, ld.f_ext,
                             ld.m_ext, ld.has_ext, dt, box, close_kick, drift)


def _free_flight_kernel(b, ld, active, dt, box):
    p = cuda.grid(1)
    if p < b.x.shape[0] and active[p] != 0:
        f_ext, m_ext, has_ext = ld
        free_flight_one(p, b.x, b.v, b.omega, b.image, b.inv_m, b.inv_i, f_ext, m_ext, has_ext, dt, box)


def _partner_hits_kernel(boundary, pl, active, b, ld, box, t, obstacles, touched, counts):
    q = cuda.grid(1)
    if q >= boundary.shape[0]:
        return
    k = boundary[q]
    f, h, g = _partner_hit(pl.pi[k], pl.pj[k], active, b.x, b.v, b.radius, b.inv_m, ld.f_ext, ld.has_ext, box, t,
                           obstacles)
    if g > 0 or (obstacles and h > 0):
        touched[f] = 1
    if h > 0:
        cuda.atomic.add(counts, 0, 1)
    if g > 0:
        cuda.atomic.add(counts, 1, 1)


def _join_kernel(idx, b, ld, t, dt, box):
    q = cuda.grid(1)
    if q < idx.shape[0]:
        f_ext, m_ext, has_ext = ld
        join_one(idx[q], b.x, b.v, b.omega, b.image, b.inv_m, b.inv_i, f_ext, m_ext, has_ext, t, dt, box)


# the positions and velocities travel in a tuple: the simulator then leaves them NumPy arrays,
# which the point functions' compiled helpers take (cuda_launch.device_function)
def _displacement_kernel(where, active, box, disp2):
    p = cuda.grid(1)
    if p < disp2.shape[0]:
        x, x_ref = where
        disp2[p] = _displacement2(x, x_ref, p, box) if active[p] != 0 else 0.0


def _lookahead_kernel(motion, box, dt_p, safety, out):
    p = cuda.grid(1)
    if p < out.shape[0]:
        x, x_ref, v, accel = motion
        out[p, 0], out[p, 1] = _flight_reach(x, x_ref, v, accel, p, box, dt_p, safety)


#: The Python functions of the kernels with fixed argument types (the tests compile each to PTX;
#: the pair kernel is made per contact law, :func:`pair_kernel`).
KERNELS = {"gather_kick_drift": _gather_kick_drift_kernel, "free_flight": _free_flight_kernel,
           "partner_hits": _partner_hits_kernel, "join": _join_kernel, "displacement": _displacement_kernel,
           "lookahead": _lookahead_kernel}
_GATHER, _FREE_FLIGHT, _PARTNER_HITS, _JOIN, _DISPLACEMENT, _LOOKAHEAD = (cuda.jit(KERNELS[k]) for k in KERNELS)


def gather_kick_drift(pl, pa, b, ld, active, dt, box, close_kick, drift, disp2):
    """See :func:`turbagg.particles.integrator.gather_kick_drift`; ``disp2`` (N,) float64
    receives each particle's squared displacement after the drift (0 without drift or for an
    inactive particle), and the largest of them is returned (a host read: the rebuild test)."""
    _GATHER[_blocks(b.x.shape[0]), THREADS](pl, pa, b, ld, active, dt, box, close_kick, drift, disp2)
    return float(disp2.max())


def pairs(law, b, box, pl, active, pa, dt, obstacles):
    """One evaluation of the pair kernel of ``law`` over the listed pairs (spring increments
    over ``dt``; 0 freezes them)."""
    pair_kernel(law)[_blocks(pl.pi.shape[0]), THREADS](b, box, pl, active, pa, dt, obstacles)


def substep(law, b, box, pl, active, pa, ld, dt, obstacles, disp2, close_kick=True, drift=True):
    """One collision sub-step on the device: the pair kernel with spring increments over ``dt``,
    then the particle pass; returns the largest squared displacement."""
    pairs(law, b, box, pl, active, pa, dt, obstacles)
    return gather_kick_drift(pl, pa, b, ld, active, dt, box, close_kick, drift, disp2)


def free_flight(b, ld, active, dt, box):
    """See :func:`turbagg.particles.integrator.free_flight_kernel` (device records)."""
    _FREE_FLIGHT[_blocks(b.x.shape[0]), THREADS](b, ld, active, dt, box)


def partner_hits(boundary, pl, active, b, ld, box, t, obstacles, touched, xp):
    """See :func:`turbagg.particles.boundary.held_partner_hits` (device arrays, the counts
    exact integer atomic additions); returns (held, flight), read back from the device."""
    counts = xp.zeros(2, dtype=xp.int64)
    _PARTNER_HITS[_blocks(boundary.shape[0]), THREADS](boundary, pl, active, b, ld, box, t, obstacles, touched,
                                                        counts)
    n_held, n_flight = (int(c) for c in counts.tolist())
    return n_held, n_flight


def join(idx, b, ld, t, dt, box):
    """See :func:`turbagg.particles.integrator.join_in_flight` (device arrays)."""
    _JOIN[_blocks(idx.shape[0]), THREADS](idx, b, ld, t, dt, box)


def max_displacement(x, x_ref, box, active, disp2):
    """:func:`turbagg.particles.neighbors.max_displacement` on the device, the squared
    displacements into the (N,) buffer ``disp2``; the maximum is read back (the list check at
    a call's start). The maximum of the same squares is the CPU's, bit for bit."""
    if x.shape[0] == 0:
        return 0.0
    _DISPLACEMENT[_blocks(x.shape[0]), THREADS]((x, x_ref), active, box, disp2)
    return math.sqrt(float(disp2.max()))


def lookahead(x, x_ref, v, accel, box, dt_p, safety, out):
    """:func:`turbagg.particles.neighbors.lookahead` on the device, each particle's
    :func:`~turbagg.particles.neighbors.flight_reach` into the (N, 2) buffer ``out``; the two
    maxima are read back together."""
    if x.shape[0] == 0:
        return 0.0, 0.0
    _LOOKAHEAD[_blocks(x.shape[0]), THREADS]((x, x_ref, v, accel), box, dt_p, safety, out)
    total, reach = (float(m) for m in out.max(axis=0).tolist())
    return total, reach
