"""The CUDA lowering of the coupling's per-particle physics, the first piece of the coupled
step on the GPU: the fluid force and torque (:func:`turbagg.coupling.forces.fluid_load`, eqs.
6-8 with Saffman and Magnus lift), one thread per particle.

Not yet here (the next step of the GPU work, so the cuda entry still refuses a coupled run):
interpolation of the fluid fields to the particles, the local volume fraction, the
multiple-time-step selection and hand-over, and the spreading of the reaction onto the grid.
"""
from __future__ import annotations

from numba import cuda

from turbagg.coupling.forces import fluid_load

__all__ = ["fluid_forces_kernel", "THREADS"]

#: Threads per block.
THREADS = 128


def _fluid_forces(u, vorticity, v, omega, diameter, phi, model, force, moment):
    p = cuda.grid(1)
    if p >= u.shape[0]:
        return
    f0, f1, f2, m0, m1, m2 = fluid_load((u[p, 0] - v[p, 0], u[p, 1] - v[p, 1], u[p, 2] - v[p, 2]),
                                        (vorticity[p, 0], vorticity[p, 1], vorticity[p, 2]),
                                        (omega[p, 0], omega[p, 1], omega[p, 2]), diameter[p], phi[p], model)
    force[p, 0] = f0
    force[p, 1] = f1
    force[p, 2] = f2
    moment[p, 0] = m0
    moment[p, 1] = m1
    moment[p, 2] = m2


#: The Python functions of the kernels (the tests compile each to PTX).
KERNELS = {"fluid_forces": _fluid_forces}
_FLUID_FORCES = cuda.jit(_fluid_forces)


def fluid_forces_kernel(u, vorticity, v, omega, diameter, phi, model, force, moment):
    """See :func:`turbagg.coupling.forces.fluid_forces_kernel` (device arrays)."""
    _FLUID_FORCES[max(1, -(-u.shape[0] // THREADS)), THREADS](u, vorticity, v, omega, diameter, phi, model, force,
                                                              moment)
