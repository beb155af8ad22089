"""The DEM's ``advance`` on the cuda backend: the collision sub-steps on the device
(:mod:`turbagg.backends.cuda_particles`), the neighbour list and its history merge on the host.

:func:`make_advance` returns a function with the contract of
:func:`turbagg.particles.integrator.advance` for the whole particle set or a subset whose held
particles are obstacles (``held="obstacles"``, no ``watch``: every DEM-only run). The free
flight and hand-over of the coupled multiple-time-step loop are not on the device yet and are
refused with a BackendError.

One call: the list is checked and rebuilt on the host as on the CPU; the particles and the
contact arrays are copied to the device; the opening evaluation and the ``k`` sub-steps run
there in the CPU's order (per sub-step the particle pass, the rebuild test on the largest
displacement, the pair kernel); a rebuild copies the state and the pair arrays back, rebuilds
and merges on the host (:func:`turbagg.particles.contacts.rebuild`) and copies the new list up;
at the end the state, the history, the pair results and the forces come back to the host,
where outputs, checkpoints and the next call find them. So between calls the ContactSet and the
ParticleState are the CPU's, and a checkpoint is the same on both backends.
"""
from __future__ import annotations

import numpy as np

from turbagg.particles import integrator
from turbagg.particles.contacts import check_scales, rebuild, update_list
from turbagg.particles.records import bodies, pair_arrays, pair_list

from . import cuda_particles

__all__ = ["make_advance"]


def make_advance(to_device, to_host):
    """``advance`` for the entry whose arrays ``to_device`` makes and ``to_host`` reads back."""

    def up(rec):
        return type(rec)(*(to_device(a) if isinstance(a, np.ndarray) else a for a in rec))

    def down_state(state, b):
        for name in ("x", "v", "omega", "image"):
            getattr(state, name)[...] = to_host(getattr(b, name))

    def down_pairs(cs, pa):
        for name in ("hist", "f_pair", "ti_pair", "tj_pair", "force", "torque"):
            getattr(cs, name)[...] = to_host(getattr(pa, name))

    def advance(state, subset, k, dt, f_ext, m_ext, contacts, masses=None, reuse_forces=False, held="obstacles",
                watch=None):
        """:func:`turbagg.particles.integrator.advance` with its sub-steps on the device
        (module docstring); ``held`` must be "obstacles" and ``watch`` None."""
        from turbagg.backends import BackendError

        if held != "obstacles" or watch is not None:
            raise BackendError("the cuda backend runs the DEM with held particles as obstacles only; the "
                               "multiple-time-step free flight and hand-over are not on the GPU yet")
        if k < 0 or int(k) != k:
            raise ValueError(f"k must be a non-negative integer, got {k}")
        integrator._check_dt(dt)
        k, n, cs = int(k), state.n, contacts
        active = integrator.active_mask(n, subset)
        ld = up(integrator._external_loads(f_ext, m_ext, n))
        rebuilds = int(update_list(cs, state, active))
        check_scales(cs)
        b = up(bodies(state, *integrator._mass_terms(state, masses)))
        act, disp2 = to_device(active), to_device(np.zeros(n))
        pl, pa = up(pair_list(cs.nlist)), up(pair_arrays(cs))
        law, box = cs.law, state.box

        def evaluate(step_dt):
            cuda_particles.pair_kernel(law)[cuda_particles._blocks(pl.pi.shape[0]), cuda_particles.THREADS](
                b, box, pl, act, pa, step_dt, True)
            cs.n_evaluations += 1
            cs._since_rebuild += 1

        if not (reuse_forces and cs.current):  # forces at the current state, springs frozen
            evaluate(0.0)
        cs.current = False
        for s in range(k):
            m2 = cuda_particles.gather_kick_drift(pl, pa, b, ld, act, dt, box, s > 0, True, disp2)
            due = cs.rebuild_every > 0 and cs._since_rebuild >= cs.rebuild_every
            if m2 > (0.5 * cs.nlist.skin) ** 2 or due:  # the skin the list was built with (neighbors.py)
                down_state(state, b)
                down_pairs(cs, pa)
                rebuild(cs, state)
                rebuilds += 1
                pl, pa = up(pair_list(cs.nlist)), up(pair_arrays(cs))
            evaluate(dt)
        cuda_particles.gather_kick_drift(pl, pa, b, ld, act, dt, box, k > 0, False, disp2)
        down_state(state, b)
        down_pairs(cs, pa)
        cs.current = True
        return rebuilds

    return advance
