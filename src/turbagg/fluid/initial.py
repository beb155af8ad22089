"""Initial velocity fields as pure functions returning ``u_hat`` of shape (3, N, N, N//2+1).

All fields use the package normalisation ``u_hat = FFT(u)/N^3`` (see grid.py) and the grid's
complex dtype; all are solenoidal.  Analytic fields are written mode by mode (exact, no FFT
round-off): a real wave ``a exp(i k.x) + c.c.`` is stored at k when ``k_z > 0``, and at both k
and -k when ``k_z = 0`` (that plane holds both halves).

References: Taylor & Green (1937); Brachet et al. (1983, J. Fluid Mech. 130, 411) for the 3-D
Taylor-Green vortex at Re = 100; Arnold-Beltrami-Childress flow (Dombre et al. 1986) for the
Beltrami field.
"""
from __future__ import annotations

import numpy as np

from .grid import Grid


def _empty(grid: Grid) -> np.ndarray:
    return np.zeros((3,) + grid.spectral_shape, dtype=np.complex128)


def _add_wave(u_hat: np.ndarray, comp: int, k: tuple[int, int, int], a: complex, n: int):
    """Add the real wave ``a exp(i k.x) + conj(a) exp(-i k.x)`` to component ``comp``."""
    kx, ky, kz = (int(v) for v in k)
    if kz < 0:
        kx, ky, kz, a = -kx, -ky, -kz, np.conj(a)
    if max(abs(kx), abs(ky)) >= n // 2 or kz >= n // 2:
        raise ValueError(f"wavenumber {k} does not fit on a {n}^3 grid (|k_i| < N/2 needed)")
    u_hat[comp, kx % n, ky % n, kz] += a
    if kz == 0:
        u_hat[comp, (-kx) % n, (-ky) % n, 0] += np.conj(a)


_SIN = -0.5j  # sin(theta) = -i/2 e^{i theta} + c.c.
_COS = 0.5    # cos(theta) = 1/2 e^{i theta} + c.c.


def taylor_green(grid: Grid, amplitude: float = 1.0) -> np.ndarray:
    """3-D Taylor-Green vortex: u = A sin x cos y cos z, v = -A cos x sin y cos z, w = 0.

    Uses ``sin x cos y cos z = 1/4 sum_{+-,+-} sin(x +- y +- z)``.  Kinetic energy A^2/8,
    dissipation at t = 0: epsilon = 2 nu * 3 * A^2/8 = 3 nu A^2 / 4 (0.0075 at nu = 0.01, A = 1).
    """
    u = _empty(grid)
    a = amplitude / 4.0
    for sy in (1, -1):
        for sz in (1, -1):
            _add_wave(u, 0, (1, sy, sz), a * _SIN, grid.n)    # u: sin(x + sy y + sz z)
            # v: cos x sin y cos z = 1/4 sum_{sx, sz} sin(y + sx x + sz z); sy plays sx here
            _add_wave(u, 1, (sy, 1, sz), -a * _SIN, grid.n)
    return u.astype(grid.complex_dtype)


def taylor_green_2d(grid: Grid, amplitude: float = 1.0) -> np.ndarray:
    """2-D Taylor-Green: u = A sin x cos y, v = -A cos x sin y, w = 0.

    An exact solution of the Navier-Stokes equations (u x omega is a gradient): it decays as
    exp(-2 nu t) with unchanged shape.
    """
    u = _empty(grid)
    a = amplitude / 2.0
    for s in (1, -1):
        _add_wave(u, 0, (1, s, 0), a * _SIN, grid.n)    # sin x cos y = 1/2 [sin(x+y) + sin(x-y)]
        _add_wave(u, 1, (s, 1, 0), -a * _SIN, grid.n)   # cos x sin y = 1/2 [sin(y+x) + sin(y-x)]
    return u.astype(grid.complex_dtype)


def abc(grid: Grid, k: int = 1, A: float = 1.0, B: float = 1.0, C: float = 1.0) -> np.ndarray:
    """ABC (Beltrami) flow with curl u = k u, decaying as exp(-nu k^2 t):

        u = A sin kz + C cos ky,   v = B sin kx + A cos kz,   w = C sin ky + B cos kx.
    """
    k = int(k)
    if k < 1:
        raise ValueError(f"ABC wavenumber k must be a positive integer, got {k}")
    u = _empty(grid)
    n = grid.n
    _add_wave(u, 0, (0, 0, k), A * _SIN, n)
    _add_wave(u, 0, (0, k, 0), C * _COS, n)
    _add_wave(u, 1, (k, 0, 0), B * _SIN, n)
    _add_wave(u, 1, (0, 0, k), A * _COS, n)
    _add_wave(u, 2, (0, k, 0), C * _SIN, n)
    _add_wave(u, 2, (k, 0, 0), B * _COS, n)
    return u.astype(grid.complex_dtype)


def model_spectrum(k: np.ndarray, k_peak: float) -> np.ndarray:
    """Unnormalised E(k) = k^4 exp(-2 (k/k_peak)^2)."""
    k = np.asarray(k, dtype=np.float64)
    return k ** 4 * np.exp(-2.0 * (k / k_peak) ** 2)


def random_field(grid: Grid, seed: int, energy: float, k_peak: float) -> np.ndarray:
    """Seeded random solenoidal field with E(k) ~ k^4 exp(-2 (k/k_peak)^2), q = energy, <u> = 0.

    Construction: Gaussian white noise in physical space (``numpy.random.default_rng(seed)``,
    float64, so Hermitian symmetry holds by construction), transformed, projected onto
    k.u_hat = 0, each mode scaled by ``sqrt(E(|k|) / (4 pi |k|^2))`` (a shell holds ~4 pi k^2
    modes), truncated to the retained modes, k = 0 set to zero, and the whole field scaled so
    that 1/2 <u.u> = energy exactly.  The result depends only on (N, seed, energy, k_peak).
    """
    if not energy > 0.0 or not k_peak > 0.0:
        raise ValueError(f"energy and k_peak must be > 0, got {energy}, {k_peak}")
    n = grid.n
    rng = np.random.default_rng(seed)
    noise = rng.standard_normal((3, n, n, n))
    u = np.fft.rfftn(noise, axes=(1, 2, 3)) / n ** 3
    kx = grid.k_int.astype(np.float64)[:, None, None]
    ky = grid.k_int.astype(np.float64)[None, :, None]
    kz = np.arange(n // 2 + 1, dtype=np.float64)[None, None, :]
    k2 = kx * kx + ky * ky + kz * kz
    k2s = np.where(k2 == 0, 1.0, k2)
    s = (kx * u[0] + ky * u[1] + kz * u[2]) / k2s
    u = np.stack([u[0] - kx * s, u[1] - ky * s, u[2] - kz * s])
    kmag = np.sqrt(k2)
    amp = np.sqrt(model_spectrum(kmag, k_peak) / (4.0 * np.pi * k2s))
    u *= amp
    u *= grid.dealias_mask()
    u[:, 0, 0, 0] = 0.0
    w = np.where(np.arange(n // 2 + 1) % (n // 2) == 0, 1.0, 2.0)[None, None, :]
    q = 0.5 * float((w * (np.abs(u) ** 2).sum(axis=0)).sum())
    if not q > 0.0:
        raise ValueError(f"random_field: no retained modes carry energy for k_peak={k_peak}")
    u *= np.sqrt(energy / q)
    return u.astype(grid.complex_dtype)


def resample(u_hat: np.ndarray, n_new: int) -> np.ndarray:
    """Spectral truncation or zero-padding of (3, N, N, N//2+1) to (3, M, M, M//2+1).

    Copies the modes with |k_i| < min(N, M)/2 (the Nyquist planes of the smaller grid are
    dropped: they have no sign, see grid.py).  Normalisation FFT/N^3 is resolution-independent,
    so the values are copied as they are.
    """
    n_old = u_hat.shape[1]
    m = min(n_old, n_new) // 2  # keep |k| < m
    out = np.zeros((u_hat.shape[0], n_new, n_new, n_new // 2 + 1), dtype=u_hat.dtype)
    idx_old = np.r_[0:m, n_old - m + 1:n_old]
    idx_new = np.r_[0:m, n_new - m + 1:n_new]
    src = u_hat[:, idx_old[:, None], idx_old[None, :], :m]
    out[:, idx_new[:, None], idx_new[None, :], :m] = src
    return out


def project(u_hat: np.ndarray) -> np.ndarray:
    """Solenoidal part ``P u_hat`` (P = I - k k/k^2, identity at k = 0), Nyquist planes zeroed."""
    n = u_hat.shape[1]
    k = (np.fft.fftfreq(n) * n).round()
    kx, ky = k[:, None, None], k[None, :, None]
    kz = np.arange(n // 2 + 1, dtype=np.float64)[None, None, :]
    k2 = kx * kx + ky * ky + kz * kz
    s = (kx * u_hat[0] + ky * u_hat[1] + kz * u_hat[2]) / np.where(k2 == 0, 1.0, k2)
    out = np.stack([u_hat[0] - kx * s, u_hat[1] - ky * s, u_hat[2] - kz * s])
    out[:, n // 2] = 0
    out[:, :, n // 2] = 0
    out[:, :, :, n // 2] = 0
    return out


def from_hdf5(path, grid: Grid) -> np.ndarray:
    """Read an initial field from HDF5: ``fluid/u_hat`` (spectral, this package's
    normalisation, any even N: truncated/zero-padded to the grid, values otherwise as stored)
    or ``u`` (physical, shape (3, N', N', N'): transformed, projected onto div u = 0 with its
    Nyquist planes removed, and resampled likewise).  Raises ValueError naming the file and
    the missing dataset otherwise."""
    import h5py

    with h5py.File(path, "r") as f:
        if "fluid/u_hat" in f:
            data = f["fluid/u_hat"][...]
            if data.ndim != 4 or data.shape[0] != 3 or data.shape[1] != data.shape[2] \
                    or data.shape[3] != data.shape[1] // 2 + 1:
                raise ValueError(f"{path}: dataset 'fluid/u_hat' has shape {data.shape}, "
                                 f"expected (3, N, N, N//2+1)")
            u_hat = data.astype(np.complex128)
        elif "u" in f:
            data = f["u"][...]
            if data.ndim != 4 or data.shape[0] != 3 or len(set(data.shape[1:])) != 1:
                raise ValueError(f"{path}: dataset 'u' has shape {data.shape}, "
                                 f"expected (3, N, N, N)")
            n_old = data.shape[1]
            u_hat = project(np.fft.rfftn(data.astype(np.float64), axes=(1, 2, 3)) / n_old ** 3)
        else:
            names = []
            f.visit(names.append)
            raise ValueError(f"{path}: no initial field found; expected dataset 'fluid/u_hat' "
                             f"(spectral, shape (3, N, N, N//2+1)) or 'u' (physical, shape "
                             f"(3, N, N, N)); the file holds {names}")
    if u_hat.shape[1] != grid.n:
        u_hat = resample(u_hat, grid.n)
    return u_hat.astype(grid.complex_dtype)
