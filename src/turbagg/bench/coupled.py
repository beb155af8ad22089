"""``turbagg bench coupled``: cost of a full coupled case per fluid step, split by phase, and the
projected wall time of the whole run for each coupling.

Two particle states are timed with the case's own fluid, particles and contact law:

* ``dispersed``: the case's initial lattice (no contacts; the start of every run);
* ``agglomerated``: the same number of particles packed as compact cubes (4×4×4 for the paper's
  36³ particles) at the JKR equilibrium overlap (1.211 δ_c, every neighbour pair bonded), the
  cubes on a uniform lattice. The paper's agglomerates at t = 87.5 are fractal (d_f ≈ 2.1) and mostly
  smaller; compact cubes are a pessimistic stand-in: all their particles are sub-stepped.

The fluid is the spin-up checkpoint named by ``fluid.init`` when it exists, else the random
initial field (the cost of a step does not depend on the flow).
The multiple-time-step speed-up is measured on the dispersed state against the same step with
every particle taking the collision sub-steps (uniform Δt_c).
The projection multiplies the median time of a fluid step by the number of fluid steps to
``time.t_end``.  A run goes from the first state to the second, and the cost of a fluid step is
close to linear in the fraction ``f`` of the particles that take collision sub-steps, so
``projected_hours_*`` weight the two states by the run's time-mean sub-stepped fraction:
``(1 - f) dispersed + f agglomerated``.  ``f`` is ``substepped_fraction`` (a number, or the mean
of the ``substepped_fraction`` timeseries of a finished run with the same phi_bar and St_K, e.g.
the reduced-scale case 2, via :func:`mean_substepped_fraction`); without it ``f = 1/2``, the plain
mean of the two states.  The per-state projections are reported too.
"""
from __future__ import annotations

import time

import numpy as np

from turbagg.coupled_part import TIMING_KEYS

__all__ = ["bench_coupled", "agglomerated_state", "mean_substepped_fraction"]


def mean_substepped_fraction(run_dir) -> float:
    """Time mean of the ``substepped_fraction`` timeseries in ``run_dir/run.h5`` (a coupled run)."""
    from pathlib import Path

    import h5py

    path = Path(run_dir) / "run.h5"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no run output to take the sub-stepped fraction from")
    with h5py.File(path, "r") as f:
        if "timeseries/substepped_fraction" not in f:
            raise ValueError(f"{path}: not a coupled run (no timeseries/substepped_fraction)")
        return float(np.mean(f["timeseries/substepped_fraction"][:]))


def agglomerated_state(n_particles: int, radius: float, density: float, delta_c: float, box: float):
    """Compact m×m×m cubes of touching particles (overlap 1.211 δ_c) on a cubic lattice; m is the
    divisor of the lattice side n = N^(1/3) closest to 4 (4 for 36³ and 20³, 2 for 14³)."""
    from turbagg.particles.state import ParticleState, validate_state

    side = int(round(n_particles ** (1 / 3)))
    if side**3 != n_particles:
        raise ValueError(f"{n_particles} particles are not a cube number")
    m = min((d for d in range(1, side + 1) if side % d == 0), key=lambda d: (abs(d - 4), -d))
    n_cubes = side // m
    h = 2 * radius - 1.211 * delta_c
    g = np.arange(m) * h
    cube = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    spacing = box / n_cubes
    if spacing < m * h + 2 * radius:
        raise ValueError("cubes would overlap: too many particles for this box")
    c = (np.arange(n_cubes) + 0.5) * spacing - 0.5 * (m - 1) * h
    corners = np.stack(np.meshgrid(c, c, c, indexing="ij"), axis=-1).reshape(-1, 3)
    x = (corners[:, None, :] + cube[None, :, :]).reshape(-1, 3)
    n = len(x)
    st = ParticleState(x, np.zeros_like(x), np.zeros_like(x), np.full(n, radius), np.full(n, density), box)
    return validate_state(st, overlap_tol=max(3.0 * delta_c / radius, 1e-3))


def _time_state(cfg, solver, state, fluid_state, mode, steps, warmup, substepping="adaptive"):
    from turbagg.coupling.stepper import CoupledStepper
    from turbagg.dem_part import contact_models, material_from_config
    from turbagg.particles.system import DEMSystem

    dem = DEMSystem(state, material_from_config(cfg), models=contact_models(cfg), jkr_break=cfg.contact.jkr_break,
                    lever_arm=cfg.contact.lever_arm,
                    overlap_tol=None)
    c = cfg.coupling
    stepper = CoupledStepper(solver, dem, mode=mode, particle_substeps=cfg.time.particle_substeps,
                             collision_substeps=cfg.time.collision_substeps, interpolation=c.interpolation,
                             kernel=c.kernel, lift=c.lift, drag_crowding=c.drag_crowding,
                             phi_radius_factor=c.phi_radius, substepping=substepping)
    fs = fluid_state.copy()
    stepper.init_particles_from_fluid(fs)
    for _ in range(warmup):
        stepper.step(fs)
    totals, splits, sub = [], [], []
    for _ in range(steps):
        t0 = time.perf_counter()
        stats = stepper.step(fs)
        totals.append(time.perf_counter() - t0)
        splits.append([stats["timing"].get(k, 0.0) for k in TIMING_KEYS])
        sub.append(stats["substepped_fraction"])
    split = dict(zip(TIMING_KEYS, np.median(np.array(splits), axis=0).tolist()))
    split["other"] = max(0.0, float(np.median(totals)) - sum(split.values()))
    return {"step_s": float(np.median(totals)), "split_s": split, "substepped_fraction": float(np.mean(sub)),
            "contacts": dem.n_bonded()}


def bench_coupled(cfg, steps: int = 3, warmup: int = 1, substepped_fraction: float | None = None) -> dict:
    """Time ``steps`` coupled fluid steps (after ``warmup``) of case ``cfg`` per state and
    coupling; see the module docstring (``substepped_fraction``: the ``f`` of the projection,
    None for 1/2). Returns the JSON record of ``turbagg bench coupled``."""
    f = 0.5 if substepped_fraction is None else float(substepped_fraction)
    if not 0.0 <= f <= 1.0:
        raise ValueError(f"substepped_fraction must lie in [0, 1], got {substepped_fraction}")
    from turbagg.dem_part import BOX_LENGTH, DEMPart, material_from_config
    from turbagg.particles.material import stiffest_pair_scales
    from turbagg.simulation import FluidPart

    fluid = FluidPart(cfg)
    fluid_state = fluid.initial_state()
    p = cfg.particles
    dispersed = DEMPart(cfg).system.state
    sc = stiffest_pair_scales(material_from_config(cfg), np.array([p.radius]), np.array([p.density]))
    states = {"dispersed": dispersed,
              "agglomerated": agglomerated_state(dispersed.n, p.radius, p.density, sc.delta_c, BOX_LENGTH)}
    n_steps = int(round(cfg.time.t_end / cfg.fluid.dt))
    out: dict = {"n": cfg.fluid.n, "n_particles": int(dispersed.n), "fluid_steps_to_t_end": n_steps,
                 "t_end": cfg.time.t_end, "threads": fluid.solver.threads,
                 "collision_substeps": cfg.time.collision_substeps,
                 "interpolation": cfg.coupling.interpolation,
                 "substepped_fraction_assumed": f, "states": {}}
    for mode in ("one-way", "two-way"):
        key = mode.replace("-", "_")
        per_state = {}
        for name, st in states.items():
            r = _time_state(cfg, fluid.solver, st.copy(), fluid_state, mode, steps, warmup)
            r["projected_hours"] = r["step_s"] * n_steps / 3600
            per_state[name] = r
        out["states"][key] = per_state
        out[f"projected_hours_{key}"] = float((1.0 - f) * per_state["dispersed"]["projected_hours"]
                                              + f * per_state["agglomerated"]["projected_hours"])
    # the multiple-time-step speed-up: the dispersed state with every particle taking the
    # collision sub-steps (uniform Δt_c, the reference of tests/validation/test_coupling_mts.py)
    uniform = _time_state(cfg, fluid.solver, states["dispersed"].copy(), fluid_state, "two-way", steps, warmup,
                          substepping="all")
    out["uniform_dt_c_dispersed_two_way"] = uniform
    out["mts_speedup_dispersed"] = uniform["step_s"] / out["states"]["two_way"]["dispersed"]["step_s"]
    split = out["states"]["two_way"]["agglomerated"]["split_s"]
    out["split"] = split
    out["largest_term"] = max(split, key=split.get)
    return out
