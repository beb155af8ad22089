"""The CUDA lowering of the fluid force and torque against the CPU kernel, every model
switch, including particles in still fluid (zero vorticity: no Saffman force) and without slip
(Re_p = 0)."""
import numpy as np
import pytest

from turbagg.coupling.forces import FluidForceParams, fluid_forces_kernel

SWITCHES = [{}, {"crowding": False}, {"saffman": False, "magnus": False}, {"torque": False}, {"drag": False}]


@pytest.mark.parametrize("switches", SWITCHES)
def test_fluid_forces_match_the_cpu(cuda_backend, on_simulator, switches):
    from turbagg.backends import cuda_coupling

    rng = np.random.default_rng(0)
    m = 300
    u, vort, v, omega = (rng.standard_normal((m, 3)) for _ in range(4))
    vort[:10] = 0.0
    v[10:20] = u[10:20]
    d, phi = 0.01 + 0.05 * rng.random(m), 0.3 * rng.random(m)
    model = FluidForceParams(mu=0.001, **switches).model()
    f_cpu, m_cpu = np.empty((m, 3)), np.empty((m, 3))
    fluid_forces_kernel(u, vort, v, omega, d, phi, model, f_cpu, m_cpu)
    dev, host = cuda_backend.to_device, cuda_backend.to_host
    f_gpu, m_gpu = dev(np.full((m, 3), np.nan)), dev(np.full((m, 3), np.nan))
    cuda_coupling.fluid_forces_kernel(dev(u), dev(vort), dev(v), dev(omega), dev(d), dev(phi), model, f_gpu, m_gpu)
    for got, want in ((host(f_gpu), f_cpu), (host(m_gpu), m_cpu)):
        np.testing.assert_allclose(got, want, rtol=1e-15 if on_simulator else 1e-13, atol=1e-300)
    assert np.abs(f_cpu).max() > 0


PTX_CHECK = r"""
import numba
import numpy as np
from numba.cuda import compile_ptx

from turbagg.backends import cuda_coupling
from turbagg.coupling.forces import FluidForceParams

a3, a1 = np.zeros((4, 3)), np.zeros(4)
args = (a3, a3, a3, a3, a1, a1, FluidForceParams(mu=0.001).model(), a3, a3)
compile_ptx(cuda_coupling.KERNELS["fluid_forces"], tuple(numba.typeof(a) for a in args), cc=(9, 0))
print("compiled")
"""


def test_kernels_compile_for_a_device():
    """Types and compiles the kernel to PTX for compute capability 9.0 (no GPU needed)."""
    from conftest import compile_for_device

    assert "compiled" in compile_for_device(PTX_CHECK)
