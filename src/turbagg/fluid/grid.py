"""Triply periodic spectral grid: box side 2*pi, N^3 points, real-FFT (half-spectrum) layout.

Layout
------
Physical arrays have shape ``(N, N, N)`` indexed ``[i, j, l]`` with ``x_i = i * dx``,
``dx = 2*pi/N`` (axis 0 is x, axis 1 is y, axis 2 is z).  Spectral arrays have the shape of a
real-to-complex FFT over all three axes, ``(N, N, N//2 + 1)``: the z wavenumber runs over
``0 .. N/2`` only, the missing half is the complex conjugate (Hermitian symmetry of the FFT of
a real field).  Wavenumbers are integers because the box side is 2*pi.

Normalisation (shared with :mod:`turbagg.fluid.fft`): ``u_hat = FFT(u) / N^3``, so
``u(x) = sum_k u_hat(k) exp(i k.x)`` over the full spectrum and ``u_hat[..., 0, 0, 0]`` is the
mean of ``u``.

Counting weights
----------------
A sum over the full spectrum of a quantity even in k (e.g. ``|u_hat|^2``) equals the sum over
the stored half-spectrum with weight 2 for ``0 < kz < N/2`` and weight 1 on the planes
``kz = 0`` and ``kz = N/2``: those planes hold both k and -k themselves.  With this weight,
Parseval reads ``<u.u>/2 = 1/2 sum_half w |u_hat|^2`` (``<.>`` the box average).

Dealiasing
----------
``"2/3"`` (Orszag 1971): keep the modes with ``|k_x|, |k_y|, |k_z| < N/3`` (each component,
strictly); a product of two such fields then aliases only onto discarded modes.  ``"none"``
keeps every mode except the Nyquist planes ``|k_i| = N/2``.  The Nyquist planes are removed
even then because the Nyquist mode has no sign: the derivative ``i k u_hat`` of a real
Nyquist mode is not the transform of a real field (``d/dx cos(N x/2)`` vanishes at every grid
point), so keeping it breaks Hermitian symmetry of ``omega_hat`` and the projection's
``k.u_hat = 0``.  The k = 0 mode is always kept (mean momentum, see physics.md section 1).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Side L of the periodic box of every run (paper §2.2): the one definition.
BOX_LENGTH = 2.0 * np.pi

DEALIAS_RULES = ("2/3", "none")
DTYPES = {"float64": (np.float64, np.complex128), "float32": (np.float32, np.complex64)}


def _resolve_dtype(dtype) -> tuple[np.dtype, np.dtype]:
    name = np.dtype(dtype).name if not isinstance(dtype, str) else dtype
    if name not in DTYPES:
        raise ValueError(f"dtype must be one of {sorted(DTYPES)}, got {dtype!r}")
    real, cplx = DTYPES[name]
    return np.dtype(real), np.dtype(cplx)


@dataclass(frozen=True, eq=False)
class Grid:
    """Wavenumbers, dealias mask and counting weights for an N^3 periodic box of side 2*pi.

    Parameters
    ----------
    n : int
        Points per side; even and >= 8 (ValueError otherwise).
    dtype : ``"float64"`` or ``"float32"``
        Real dtype of physical fields; spectral fields use the matching complex dtype.
    dealias : ``"2/3"`` or ``"none"``
        Truncation rule, see the module docstring.

    Attributes (all wavenumber arrays are integer-valued floats of the real dtype)
    ----------
    kx, ky, kz : 1-D arrays of length N, N, N//2+1 (``kx = ky = fftfreq(N) * N``, ``kz = 0..N/2``).
    keep_x, keep_y, keep_z : 1-D bool arrays; the 3-D mask is their outer product (separable).
    weight_z : 1-D float array over kz, the counting weight (1 or 2).
    """

    n: int
    dtype: str = "float64"
    dealias: str = "2/3"
    real_dtype: np.dtype = field(init=False)
    complex_dtype: np.dtype = field(init=False)

    def __post_init__(self):
        n = self.n
        if not isinstance(n, (int, np.integer)) or isinstance(n, bool):
            raise ValueError(f"grid size n must be an integer, got {n!r}")
        if n < 8 or n % 2:
            raise ValueError(f"grid size n must be even and >= 8, got {n}")
        if self.dealias not in DEALIAS_RULES:
            raise ValueError(f"dealias must be one of {DEALIAS_RULES}, got {self.dealias!r}")
        real, cplx = _resolve_dtype(self.dtype)
        object.__setattr__(self, "n", int(n))
        object.__setattr__(self, "dtype", real.name)
        object.__setattr__(self, "real_dtype", real)
        object.__setattr__(self, "complex_dtype", cplx)

    # --- shapes and spacing -------------------------------------------------------------
    @property
    def length(self) -> float:
        """Box side L = 2*pi (:data:`BOX_LENGTH`)."""
        return BOX_LENGTH

    @property
    def dx(self) -> float:
        """Grid spacing 2*pi/N."""
        return BOX_LENGTH / self.n

    @property
    def real_shape(self) -> tuple[int, int, int]:
        return (self.n, self.n, self.n)

    @property
    def spectral_shape(self) -> tuple[int, int, int]:
        return (self.n, self.n, self.n // 2 + 1)

    @property
    def n_modes_full(self) -> int:
        """N^3, the number of modes of the full (non-Hermitian-reduced) spectrum."""
        return self.n**3

    # --- 1-D wavenumbers ----------------------------------------------------------------
    @property
    def k_int(self) -> np.ndarray:
        """Signed integer wavenumbers along a full axis: 0, 1, .., N/2-1, -N/2, .., -1."""
        return (np.fft.fftfreq(self.n) * self.n).round().astype(np.int64)

    @property
    def kx(self) -> np.ndarray:
        return self.k_int.astype(self.real_dtype)

    @property
    def ky(self) -> np.ndarray:
        return self.k_int.astype(self.real_dtype)

    @property
    def kz(self) -> np.ndarray:
        return np.arange(self.n // 2 + 1).astype(self.real_dtype)

    def _keep_1d(self, k: np.ndarray) -> np.ndarray:
        ka = np.abs(k.astype(np.int64))
        if self.dealias == "2/3":
            return 3 * ka < self.n  # |k| < N/3 in exact integer arithmetic
        return ka < self.n // 2  # drop only the Nyquist plane

    @property
    def keep_x(self) -> np.ndarray:
        return self._keep_1d(self.k_int)

    @property
    def keep_y(self) -> np.ndarray:
        return self._keep_1d(self.k_int)

    @property
    def keep_z(self) -> np.ndarray:
        return self._keep_1d(np.arange(self.n // 2 + 1))

    @property
    def k_keep_max(self) -> int:
        """Largest |k_i| kept by the dealias rule (N/3 rounded down, strictly below N/3)."""
        if self.dealias == "2/3":
            return (self.n - 1) // 3
        return self.n // 2 - 1

    @property
    def weight_z(self) -> np.ndarray:
        """Counting weight per kz: 1 on kz = 0 and kz = N/2, 2 elsewhere (module docstring)."""
        w = np.full(self.n // 2 + 1, 2.0, dtype=self.real_dtype)
        w[0] = 1.0
        w[-1] = 1.0
        return w

    # --- 3-D broadcast arrays (for NumPy reference code and diagnostics) -----------------
    def k_vectors(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """kx, ky, kz reshaped to broadcast over the spectral shape."""
        return (self.kx[:, None, None], self.ky[None, :, None], self.kz[None, None, :])

    def k2(self) -> np.ndarray:
        """|k|^2 on the spectral grid (exact integers stored as floats), shape spectral_shape."""
        kx, ky, kz = self.k_vectors()
        return kx * kx + ky * ky + kz * kz

    def dealias_mask(self) -> np.ndarray:
        """Boolean mask of retained modes, shape spectral_shape (k = 0 included)."""
        return (self.keep_x[:, None, None] & self.keep_y[None, :, None]
                & self.keep_z[None, None, :])

    def weights(self) -> np.ndarray:
        """Counting weight broadcastable to spectral_shape, shape (1, 1, N//2+1)."""
        return self.weight_z[None, None, :]

    def shell_index(self) -> np.ndarray:
        """Integer shell ``round(|k|)`` per mode, shape spectral_shape (int64)."""
        return np.rint(np.sqrt(self.k2().astype(np.float64))).astype(np.int64)

    def coordinates(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Grid coordinates x, y, z (each 1-D, length N) in [0, 2*pi)."""
        x = np.arange(self.n, dtype=np.float64) * self.dx
        return x, x.copy(), x.copy()

    def mesh(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Broadcastable coordinate arrays X (N,1,1), Y (1,N,1), Z (1,1,N), float64."""
        x, y, z = self.coordinates()
        return x[:, None, None], y[None, :, None], z[None, None, :]
