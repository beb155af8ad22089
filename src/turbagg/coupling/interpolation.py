"""Interpolation of periodic grid fields to particle centres (physics.md section 2.1).

The fluid forces of eqs. 6-8 (Dizaji & Marshall) need the fluid velocity ``u`` and vorticity
``omega`` at each particle centroid; the agglomerate analysis (paper eq. 31, Fig. 9b) needs the
rate of deformation ``D = (grad u + grad u^T)/2`` and ``S = (2 D:D)^(1/2)`` there.  The paper
does not state its interpolation; we offer named schemes of documented order.

Schemes (table ``INTERPOLATION_SCHEMES``; the key is the config keyword
``coupling.interpolation``)
-----------------------------------------------------------------------------------------
``trilinear``   2 nodes per direction (8 in 3-D), linear weights; 2nd order, error O(dx^2).
``lagrange4``   4 nodes per direction (64 in 3-D), cubic Lagrange basis on the nodes
                -1, 0, 1, 2 around the cell; 4th order, error O(dx^4).

Both are interpolants: exact (to round-off) at grid nodes; trilinear reproduces (multi)linear
and lagrange4 (multi)cubic polynomials exactly.  Both are continuous but not C1 across cell
faces (derivative jumps of O(dx^(order-1))), which is harmless for point forces evaluated once
per particle step.

Shapes and units: positions ``x`` (M, 3) in the box [0, 2*pi)^3 (any real value is wrapped
periodically); grid fields ``(c, N, N, N)`` on ``x_i = i * 2*pi/N``; results (M, c) float64 in
the units of the field.  Spectral inputs follow :mod:`turbagg.fluid.grid`: ``(3, N, N, N//2+1)``
complex, ``u_hat = FFT(u)/N^3``.

Particles are visited in grid-column order (a counting sort) for cache locality; the measured
cost per scheme is in docs/performance.md ("Measurements behind design choices").

The inverse FFT is passed in as ``backward(x_hat) -> x`` mapping one ``(N, N, N//2+1)``
spectrum (this normalisation) to its ``(N, N, N)`` real field, e.g. a pre-planned transform of
the solver's backend.  There is no default so that a slow transform is never picked silently.
"""
from __future__ import annotations

from typing import Callable, NamedTuple

import numpy as np

from . import kernels
from .stencil import Stencil, locate, locate_lagrange4, locate_linear, w_lagrange4, w_linear

INTERPOLATION_SCHEMES: dict[str, Stencil] = {
    "trilinear": Stencil("trilinear", 2, 0.0, order=2, moments=1,
                         summary="tensor-product linear, 8 nodes, 2nd order",
                         kernel=locate_linear, weights=w_linear),
    "lagrange4": Stencil("lagrange4", 4, 0.0, order=4, moments=3,
                         summary="tensor-product 4-point Lagrange (cubic), 64 nodes, 4th order",
                         kernel=locate_lagrange4, weights=w_lagrange4),
}

Backward = Callable[[np.ndarray], np.ndarray]


def get_scheme(name: str) -> Stencil:
    """The interpolation scheme ``name`` (ValueError listing the choices otherwise)."""
    try:
        return INTERPOLATION_SCHEMES[name]
    except KeyError:
        raise ValueError(f"unknown interpolation scheme {name!r}; choose one of "
                         f"{sorted(INTERPOLATION_SCHEMES)}") from None


def interpolate(fields: np.ndarray, x: np.ndarray, scheme: str,
                out: np.ndarray | None = None) -> np.ndarray:
    """Values of the periodic grid fields at the points ``x``.

    fields : (c, N, N, N) float32/float64, any strides; fastest when the memory is node-major
        (see :func:`to_node_major`; the field builders below return such views).
    x : (M, 3) positions.   scheme : key of ``INTERPOLATION_SCHEMES``.
    out : optional (M, c) float64 to fill.
    Returns (M, c) float64.  Numba kernels :func:`turbagg.coupling.stencil.locate` and
    :func:`turbagg.coupling.kernels.gather` (:func:`~turbagg.coupling.kernels.gather6_node_major`
    for 6 node-major fields), parallel over particles.
    """
    st = get_scheme(scheme)
    check_fields(fields)
    n = fields.shape[1]
    base, w = locate(x, n, st)
    m, nc = base.shape[0], fields.shape[0]
    out = check_out(out, m, nc)
    order, _ = kernels.column_order(base, n, n, 1)
    nm = np.moveaxis(fields, 0, -1)
    if nc == 6 and nm.flags.c_contiguous:  # the stepper's [u; omega]: same bits, sums in registers
        kernels.gather6_node_major(nm, base, w, order, out)
    else:
        kernels.gather(fields, base, w, order, out)
    return out


def check_out(out, m: int, nc: int, xp=np):
    """The output of :func:`interpolate`: ``out`` checked, or a new (M, c) float64 array of
    the library ``xp``."""
    if out is None:
        return xp.empty((m, nc), dtype=xp.float64)
    if out.shape != (m, nc) or out.dtype != np.float64 or not out.flags.c_contiguous:
        raise ValueError(f"out must be C-contiguous float64 of shape {(m, nc)}")
    return out


def check_fields(fields):
    if fields.ndim != 4 or not (fields.shape[1] == fields.shape[2] == fields.shape[3]):
        raise ValueError(f"fields must have shape (c, N, N, N), got {fields.shape}")
    if fields.dtype not in (np.float32, np.float64):
        raise ValueError(f"fields must be float32 or float64, got {fields.dtype}")


def to_node_major(fields: np.ndarray) -> np.ndarray:
    """The same (c, N, N, N) fields with node-major memory (a view of an (N, N, N, c) array).

    Interpolation reads all c components of each stencil node; with node-major memory they
    share cache lines and pages (docs/performance.md).  One copy, worth it when the fields are
    sampled at several particle steps.
    """
    check_fields(fields)
    return np.moveaxis(np.ascontiguousarray(np.moveaxis(fields, 0, -1)), -1, 0)


# --- fields derived from the velocity spectrum -------------------------------------------------
def _wavenumbers(n: int):
    k = np.fft.fftfreq(n) * n
    k[n // 2] = 0.0  # Nyquist: its derivative is not a real field (see fluid/grid.py)
    kz = np.arange(n // 2 + 1, dtype=np.float64)
    kz[n // 2] = 0.0
    return k[:, None, None], k[None, :, None], kz[None, None, :]


def _check_spectrum(u_hat):
    if (u_hat.ndim != 4 or u_hat.shape[0] != 3
            or u_hat.shape[1:] != (u_hat.shape[1], u_hat.shape[1], u_hat.shape[1] // 2 + 1)):
        raise ValueError(f"u_hat must have shape (3, N, N, N//2+1), got {u_hat.shape}")
    return u_hat.shape[1]


def velocity_vorticity_fields(u_hat: np.ndarray, backward: Backward) -> np.ndarray:
    """Physical ``[u; omega]``, (6, N, N, N) float64 with node-major memory, from the velocity
    spectrum (6 inverse FFTs).

    omega_hat = i k x u_hat (the Nyquist modes' derivatives are set to 0).  What the fluid
    forces need once per fluid step (the field is frozen over the step, physics.md section 3).
    """
    n = _check_spectrum(u_hat)
    kx, ky, kz = _wavenumbers(n)
    ux, uy, uz = u_hat
    w_hat = (1j * (ky * uz - kz * uy), 1j * (kz * ux - kx * uz), 1j * (kx * uy - ky * ux))
    out = np.empty((n, n, n, 6), dtype=np.float64)
    for c in range(3):
        out[..., c] = backward(u_hat[c])
        out[..., 3 + c] = backward(w_hat[c])
    return np.moveaxis(out, -1, 0)


def _wavenumber_vectors(u_hat, xp, k_slices):
    """k_x, k_y, k_z broadcastable against ``u_hat[i]`` (its block ``k_slices``, if given)."""
    if k_slices is None:
        return [xp.asarray(k) for k in _wavenumbers(_check_spectrum(u_hat))]
    return [xp.asarray(k[(slice(None),) * a + (s,)])
            for a, (k, s) in enumerate(zip(_wavenumbers(u_hat.shape[1]), k_slices))]


def velocity_gradient_row(u_hat: np.ndarray, backward: Backward, i: int, xp=np, k_slices=None) -> np.ndarray:
    """Physical ``[u_i; du_i/dx_0; du_i/dx_1; du_i/dx_2]``, (4, N, N, N) float64 with
    node-major memory, from the velocity spectrum (4 inverse FFTs), in the array library ``xp``
    of ``u_hat`` and ``backward``.

    ``du_i/dx_j`` is computed spectrally as ``i k_j u_hat_i`` (exact for the retained modes;
    Nyquist derivatives set to 0). ``k_slices``: ``u_hat`` is the block ``k_slices`` (a slice
    per axis) of the spectrum and ``backward`` gives the matching block of the grid (a rank's
    share in a distributed run). One row of the gradient at a time holds a third of the grid
    memory of all 12 fields (:func:`flow_at_particles`).
    """
    kvec = _wavenumber_vectors(u_hat, xp, k_slices)
    u_i = backward(u_hat[i])
    out = xp.empty(u_i.shape + (4,), dtype=np.float64)
    out[..., 0] = u_i
    for j in range(3):
        out[..., 1 + j] = backward(1j * kvec[j] * u_hat[i])
    return xp.moveaxis(out, -1, 0)


def velocity_gradient_fields(u_hat: np.ndarray, backward: Backward, xp=np, k_slices=None) -> np.ndarray:
    """Physical ``[u; grad u]``, (12, N, N, N) float64 with node-major memory, from the
    velocity spectrum: the rows of :func:`velocity_gradient_row` (same arguments). Entry
    ``3 + 3*i + j`` is ``du_i/dx_j``.
    """
    out = None
    for i in range(3):
        row = velocity_gradient_row(u_hat, backward, i, xp, k_slices)
        if out is None:
            out = xp.empty(row.shape[1:] + (12,), dtype=np.float64)
        out[..., i] = row[0]
        for j in range(3):
            out[..., 3 + 3 * i + j] = row[1 + j]
    return xp.moveaxis(out, -1, 0)


class FlowAtParticles(NamedTuple):
    """Fluid quantities at the particle centres.

    u (M, 3) velocity;  omega (M, 3) vorticity curl u;  deformation (M, 3, 3) the rate of
    deformation D_ij = (du_i/dx_j + du_j/dx_i)/2;  s (M,) strain-rate measure S = (2 D:D)^(1/2)
    (paper section 3.2, Fig. 9b).  Units: velocity, 1/time.
    """

    u: np.ndarray
    omega: np.ndarray
    deformation: np.ndarray
    s: np.ndarray


def sample_flow(gradient_fields: np.ndarray, x: np.ndarray, scheme: str, interpolate=interpolate) -> FlowAtParticles:
    """u, omega, D and S at the points ``x`` from :func:`velocity_gradient_fields` output, with
    a backend's ``interpolate`` (this module's by default); the results are NumPy arrays.

    The 12 fields are interpolated (linear), then omega, D and S are formed at each particle
    from the interpolated gradient (:func:`flow_from_values`).
    """
    if gradient_fields.shape[0] != 12:
        raise ValueError(f"expected the 12 fields [u; grad u], got {gradient_fields.shape[0]}")
    return flow_from_values(interpolate(gradient_fields, x, scheme))


def flow_from_values(vals: np.ndarray) -> FlowAtParticles:
    """u, omega, D and S from the interpolated ``[u; grad u]`` (M, 12): omega and D are exactly
    the interpolants of the grid vorticity and strain (the interpolation is linear); S is the
    measure of the interpolated D (not an interpolated S, which would smear the square root).
    """
    u = np.ascontiguousarray(vals[:, :3])
    g = vals[:, 3:].reshape(-1, 3, 3)  # g[p, i, j] = du_i/dx_j
    omega = np.stack([g[:, 2, 1] - g[:, 1, 2],
                      g[:, 0, 2] - g[:, 2, 0],
                      g[:, 1, 0] - g[:, 0, 1]], axis=1)
    d = 0.5 * (g + g.transpose(0, 2, 1))
    s = strain_rate_measure(d)
    return FlowAtParticles(u=u, omega=omega, deformation=d, s=s)


def strain_rate_measure(d: np.ndarray) -> np.ndarray:
    """S = (2 D:D)^(1/2) = (2 sum_ij D_ij D_ij)^(1/2) for D of shape (..., 3, 3)."""
    return np.sqrt(2.0 * np.einsum("...ij,...ij->...", d, d))


def flow_at_particles(u_hat: np.ndarray, x: np.ndarray, scheme: str, backward: Backward,
                      interpolate=interpolate, gradient_row=velocity_gradient_row) -> FlowAtParticles:
    """u, omega, D and S at the points ``x`` from the velocity spectrum, one row of the
    gradient at a time (12 inverse FFTs, 4 grid fields held at once instead of 12; the same
    bits as :func:`sample_flow` of :func:`velocity_gradient_fields`, since each interpolated
    component is summed alone). ``interpolate`` and ``gradient_row`` are a backend's (this
    module's by default); the results are NumPy arrays.
    """
    vals = None
    for i in range(3):
        v = interpolate(gradient_row(u_hat, backward, i), x, scheme)
        if vals is None:
            vals = np.empty((v.shape[0], 12))
        vals[:, i] = v[:, 0]
        vals[:, 3 + 3 * i:6 + 3 * i] = v[:, 1:]
    return flow_from_values(vals)
