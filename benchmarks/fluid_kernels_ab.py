"""The fluid kernels of one checkout, each timed alone: median of 15 calls at 128³ float64 on
one numba thread, and the whole step. For A/B comparisons of two checkouts, alternate runs in
separate processes:

    python benchmarks/fluid_kernels_ab.py OLD_CHECKOUT/src before
    python benchmarks/fluid_kernels_ab.py NEW_CHECKOUT/src after
"""
import sys
import time

import numba
import numpy as np

sys.path.insert(0, sys.argv[1])
import turbagg  # noqa: E402
from turbagg.fluid import initial  # noqa: E402
from turbagg.fluid.solver import FluidSolver  # noqa: E402

assert turbagg.__file__.startswith(sys.argv[1]), turbagg.__file__


def median_ms(f, n=15):
    t = []
    for _ in range(n):
        t0 = time.perf_counter()
        f()
        t.append(time.perf_counter() - t0)
    return np.median(t) * 1e3


numba.set_num_threads(1)
s = FluidSolver(128, 0.001, 0.005, forcing_power=0.015, k_f=5.0, threads=1)
st = s.make_state(initial.random_field(s.grid, seed=1, energy=0.1, k_peak=3.0))
for _ in range(3):
    s.step(st)
k = s._k
times = {
    "step": median_ms(lambda: s.step(st)),
    "spectral_update": median_ms(lambda: k.spectral_update(st.u_hat, s._fhat, st.rhs_prev, s._fhat, False, False,
                                                           s._modes, s._factors, 0.0, s._kf2)),
    "build_inverse_inputs": median_ms(lambda: k.build_inverse_inputs(st.u_hat, s._modes, s._nz_end, s._iu, s._spec)),
    "cross_product": median_ms(lambda: k.cross_product(s._phys, s._lamb)),
    "low_mode_energy": median_ms(lambda: k.low_mode_energy(st.u_hat, s._modes, s._weight_z, s._kf2)),
}
print(sys.argv[2], " ".join(f"{name} {ms:.3f}" for name, ms in times.items()))
