"""turbagg.fluid: pseudo-spectral DNS of forced homogeneous turbulence in a 2*pi periodic box.

Knows nothing of particles.  Modules (one job each):

grid         wavenumbers, dealias mask, counting weights (real-FFT half-spectrum layout)
fft          FFT backends behind one interface (pyfftw | scipy | numpy), wisdom for restarts
initial      initial fields: random, Taylor-Green (3-D, 2-D), ABC, from HDF5
forcing      linear low-wavenumber forcing coefficient (eq. 18, physics.md fix)
kernels      fused numba kernels of the step;  reference: their NumPy twins
solver       FluidState, FluidSolver (AB2 + integrating factor, eq. 15), FluidInstabilityError
diagnostics  spectrum, energy, dissipation and derived turbulence scales (eq. 20)

Normalisation everywhere: ``u_hat = FFT(u)/N^3`` (``u_hat[:, 0, 0, 0]`` is the mean velocity).
"""
from .grid import Grid
from .solver import FluidInstabilityError, FluidSolver, FluidState

__all__ = ["Grid", "FluidSolver", "FluidState", "FluidInstabilityError"]
