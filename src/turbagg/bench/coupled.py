"""``turbagg bench coupled``: cost of a full coupled case per fluid step, split by phase, and the
projected wall time of the whole run for each coupling.

Three particle states are timed with the case's own fluid, particles and contact law:

* ``dispersed``: the case's initial lattice (no contacts; the start of every run);
* ``agglomerated``: the same number of particles packed as compact cubes (4×4×4 for the paper's
  36³ particles) at the JKR equilibrium overlap (1.211 δ_c, every neighbour pair bonded), the
  cubes on a uniform lattice: 2.25 bonded contacts per particle for 4×4×4, every particle
  sub-stepped (the pessimistic stand-in);
* ``agglomerated_tree``: as many random-tree agglomerates of the same m³ particles (each
  particle grown onto one earlier particle of its agglomerate at the equilibrium overlap, none
  touching any other): (m³ - 1)/m³ bonded contacts per particle (63/64 for 36³), every
  particle sub-stepped.  The paper's agglomerates (d_f ≈ 2.1) lie between the two; the
  reduced-scale two-way case 2 has 1.26 bonded contacts per sub-stepped particle (ratio of the
  time means).

The bonded contacts per particle reported for each state are counted after its timed steps, so
a few bonds that the fluid forces broke are missing (2.24 instead of 2.25 for the cubes).

The fluid is the spin-up checkpoint named by ``fluid.init`` when it exists, else the random
initial field (the cost of a step does not depend on the flow).
The multiple-time-step speed-up is measured on the dispersed state against the same step with
every particle taking the collision sub-steps (uniform Δt_c).

Projection.  Each state's ``projected_hours`` is its median fluid-step time times the number of
fluid steps to ``time.t_end``.  A run goes from the first state towards the agglomerated ones;
the cost of a step is close to linear in the fraction ``f`` of the particles that take collision
sub-steps and, for those, in their bonded contacts per particle ``c``.  So the run's projection
(``projected_hours_*``, and the ``split``) is

    (1 - f) dispersed + f agglomerated(c),

with ``agglomerated(c)`` linear between the tree (``c_tree``) and cube (``c_cube``) states
(``c`` is clipped to that range: the model is not extrapolated),
``f`` the time mean of the ``substepped_fraction`` timeseries and ``c`` the ratio of the time
means of ``n_bonded`` and ``f N`` of a finished run with the same phi_bar, St_K and Ad
(:func:`substep_profile`; e.g. the reduced-scale case 2, which keeps those groups).  Without a
run: ``f = 1/2`` (or the ``substepped_fraction`` given) and ``c = c_cube``, the plain mean of
the dispersed and compact states.  The per-state projections are reported too.

Two assumptions of this model are not measured here: the linearity in ``f`` (no mixed state is
timed), and that the reference run's ``f(t)`` carries over to the full case.  The full case has
the reduced run's phi_bar and St_K, but its collision rate per particle and unit time is
higher (about phi_bar / tau_eta, Saffman–Turner, and tau_eta is 1.9× smaller at 128³), so its ``f``
rises sooner: ``f = 0.85`` from the reduced run is likely a lower bound.
"""
from __future__ import annotations

import time

import numpy as np

from turbagg.coupling.stepper import TIMING_KEYS

__all__ = ["bench_coupled", "agglomerated_state", "tree_agglomerates_state", "substep_profile"]

#: Bonded-overlap factor of the stand-in states: the JKR equilibrium overlap is 1.211 δ_c.
_EQ_OVERLAP = 1.211


def substep_profile(run_dir) -> dict:
    """``{"substepped_fraction": f, "bonded_per_substepped": c, "source": path}`` from the
    timeseries of a finished coupled run (module docstring, Projection); c is None when no
    particle was ever sub-stepped."""
    import json
    from pathlib import Path

    import h5py

    path = Path(run_dir) / "run.h5"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no run output to take the sub-stepped fraction from")
    summary = Path(run_dir) / "summary.json"
    if not (summary.is_file() and json.loads(summary.read_text()).get("finished")):
        raise ValueError(f"{run_dir}: the run is not finished (summary.json), so its time means "
                         "would be biased towards the dispersed start")
    with h5py.File(path, "r") as f:
        for name in ("substepped_fraction", "n_bonded"):
            if f"timeseries/{name}" not in f:
                raise ValueError(f"{path}: not a coupled run (no timeseries/{name})")
        frac = f["timeseries/substepped_fraction"][:]
        bonded = f["timeseries/n_bonded"][:]
        n = f["snapshots"][next(iter(f["snapshots"]))]["x"].shape[0] if "snapshots" in f else None
    if n is None:
        raise ValueError(f"{path}: no particle snapshot to count the particles from")
    f_mean = float(np.mean(frac))
    c = float(np.mean(bonded) / (f_mean * n)) if f_mean > 0 else None
    return {"substepped_fraction": f_mean, "bonded_per_substepped": c, "source": str(path)}


def _cluster_lattice(n_particles: int, extent, radius: float, box: float):
    """Side ``m`` of the m³-particle clusters (divisor of N^(1/3) closest to 4) and the centres
    of the (N^(1/3)/m)³ cluster cells; ``extent(m)`` (a callable) is the size a cluster needs
    in its cell."""
    side = int(round(n_particles ** (1 / 3)))
    if side**3 != n_particles:
        raise ValueError(f"{n_particles} particles are not a cube number")
    m = min((d for d in range(1, side + 1) if side % d == 0), key=lambda d: (abs(d - 4), -d))
    n_cells = side // m
    spacing = box / n_cells
    if spacing < extent(m) + 2 * radius:
        raise ValueError("agglomerates would overlap: too many particles for this box")
    c = (np.arange(n_cells) + 0.5) * spacing
    centres = np.stack(np.meshgrid(c, c, c, indexing="ij"), axis=-1).reshape(-1, 3)
    return m, spacing, centres


def _state(x, radius, density, delta_c, box):
    from turbagg.particles.state import ParticleState, validate_state

    n = len(x)
    st = ParticleState(x, np.zeros_like(x), np.zeros_like(x), np.full(n, radius), np.full(n, density), box)
    return validate_state(st, overlap_tol=max(3.0 * delta_c / radius, 1e-3))


def agglomerated_state(n_particles: int, radius: float, density: float, delta_c: float, box: float):
    """Compact m×m×m cubes of touching particles (overlap 1.211 δ_c) on a cubic lattice; m is the
    divisor of the lattice side n = N^(1/3) closest to 4 (4 for 36³ and 20³, 2 for 14³)."""
    h = 2 * radius - _EQ_OVERLAP * delta_c
    m, _, centres = _cluster_lattice(n_particles, lambda m: m * h, radius, box)
    g = (np.arange(m) - 0.5 * (m - 1)) * h
    cube = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    x = (centres[:, None, :] + cube[None, :, :]).reshape(-1, 3)
    return _state(x, radius, density, delta_c, box)


def _grow_tree(m: int, h: float, radius: float, r_max: float, rng) -> np.ndarray:
    """m positions around the origin: each new particle at distance h from a random earlier one,
    in a random direction, at least 2.2 r from every other and within r_max of the origin.
    Raises ValueError when 1000 m random tries do not place them all (r_max too small)."""
    if r_max < h:
        raise ValueError(f"an agglomerate does not fit its cell: r_max = {r_max:g} < h = {h:g}")
    pts = np.zeros((m, 3))
    k = 1
    tries = 0
    while k < m:
        tries += 1
        if tries > 1000 * m:
            raise ValueError(f"could not grow a tree of {m} particles within r_max = {r_max:g} "
                             f"({k} placed): the box is too crowded for this stand-in")
        parent = pts[rng.integers(k)]
        d = rng.normal(size=3)
        cand = parent + h * d / np.linalg.norm(d)
        dist = np.linalg.norm(pts[:k] - cand, axis=1)
        near = dist < 2.2 * radius
        if np.linalg.norm(cand) <= r_max and near.sum() == 1:  # touches its parent only
            pts[k] = cand
            k += 1
    return pts


def tree_agglomerates_state(n_particles: int, radius: float, density: float, delta_c: float, box: float,
                            seed: int = 0):
    """As many agglomerates as :func:`agglomerated_state`, of the same m³ particles, each a random
    tree (:func:`_grow_tree`): m³ - 1 bonded contacts per agglomerate. Reproducible from ``seed``."""
    h = 2 * radius - _EQ_OVERLAP * delta_c
    rng = np.random.default_rng(seed)
    m, spacing, centres = _cluster_lattice(n_particles, lambda m: 0.0, radius, box)
    r_max = 0.5 * spacing - 2.0 * radius
    x = np.concatenate([c + _grow_tree(m**3, h, radius, r_max, rng) for c in centres])
    return _state(x, radius, density, delta_c, box)


def _time_state(cfg, solver, state, fluid_state, mode, steps, warmup, substepping="adaptive"):
    from dataclasses import replace

    from turbagg.run.coupled import coupled_stepper, coupling_settings
    from turbagg.run.particles import dem_system

    be = solver.backend
    dem, stepper = coupled_stepper(solver, dem_system(cfg, state, backend=be),
                                   replace(coupling_settings(cfg), mode=mode, substepping=substepping))
    fs = fluid_state.copy()
    stepper.init_particles_from_fluid(fs)
    for _ in range(warmup):
        stepper.step(fs)
    totals, splits, sub = [], [], []
    for _ in range(steps):
        be.synchronize()
        t0 = time.perf_counter()
        stats = stepper.step(fs)
        be.synchronize()
        totals.append(time.perf_counter() - t0)
        splits.append([stats["timing"].get(k, 0.0) for k in TIMING_KEYS])
        sub.append(stats["substepped_fraction"])
    stepper.settle()  # the particles back where dem reads them (a copy from a GPU; untimed, as a run's outputs)
    split = dict(zip(TIMING_KEYS, np.median(np.array(splits), axis=0).tolist()))
    split["other"] = max(0.0, float(np.median(totals)) - sum(split.values()))
    out = {"step_s": float(np.median(totals)), "split_s": split, "substepped_fraction": float(np.mean(sub)),
           "contacts": dem.n_bonded()}
    if be.comm is not None and be.comm.Get_size() > 1:  # the particles each rank holds after the last step
        out["owned_per_rank"] = be.comm.allgather(int(dem.own_idx.size))
        out["ghosts_per_rank"] = be.comm.allgather(int(dem.ghost_idx.size))
    return out


def bench_states(cfg, backend=None):
    """The fluid part of case ``cfg`` started (its initial field) on ``backend`` (default CPU)
    and the three particle states of the benchmark (module docstring): ``(fluid, {"dispersed",
    "agglomerated", "agglomerated_tree": ParticleState})``."""
    from turbagg.fluid.grid import BOX_LENGTH
    from turbagg.particles.material import stiffest_pair_scales
    from turbagg.run.fluid import FluidPart
    from turbagg.run.particles import DEMPart, material_from_config

    from turbagg.backends import get_backend

    fluid = FluidPart(cfg, None, backend or get_backend("cpu"))
    fluid.start(progress=False)
    p = cfg.particles
    particles = DEMPart(cfg)
    particles.start(progress=False)
    dispersed = particles.system.state
    sc = stiffest_pair_scales(material_from_config(cfg), np.array([p.radius]), np.array([p.density]))
    return fluid, {"dispersed": dispersed,
                   "agglomerated": agglomerated_state(dispersed.n, p.radius, p.density, sc.delta_c, BOX_LENGTH),
                   "agglomerated_tree": tree_agglomerates_state(dispersed.n, p.radius, p.density, sc.delta_c,
                                                                BOX_LENGTH)}


def bench_coupled(cfg, steps: int = 3, warmup: int = 1, profile: dict | None = None) -> dict:
    """Time ``steps`` coupled fluid steps (after ``warmup``) of case ``cfg`` per state and
    coupling; see the module docstring.  ``profile``: ``{"substepped_fraction": f,
    "bonded_per_substepped": c or None}`` for the projection (:func:`substep_profile`), None for
    f = 1/2 on the compact state.  Returns the JSON record of ``turbagg bench coupled``."""
    from turbagg.backends import get_backend
    from turbagg.run.compose import backend_name

    profile = dict(profile or {})
    f = float(profile.get("substepped_fraction", 0.5))
    if not 0.0 <= f <= 1.0:
        raise ValueError(f"substepped_fraction must lie in [0, 1], got {f}")
    backend = get_backend(backend_name(cfg.run.backend))  # run.backend, as a run chooses it (mpi on ranks)
    backend.set_threads(cfg.fluid.threads)  # the kernels' threads, as a run sets them
    fluid, states = bench_states(cfg, backend)
    fluid_state = fluid.state
    dispersed = states["dispersed"]
    n_steps = int(round(cfg.time.t_end / cfg.fluid.dt))
    out: dict = {"n": cfg.fluid.n, "n_particles": int(dispersed.n), "fluid_steps_to_t_end": n_steps,
                 "t_end": cfg.time.t_end, "threads": fluid.solver.threads,
                 "collision_substeps": cfg.time.collision_substeps,
                 "interpolation": cfg.coupling.interpolation, "run_backend": backend.name,
                 "device": backend.device(), "states": {}}
    for mode in ("one-way", "two-way"):
        key = mode.replace("-", "_")
        per_state = {}
        for name, st in states.items():
            r = _time_state(cfg, fluid.solver, st.copy(), fluid_state, mode, steps, warmup)
            r["projected_hours"] = r["step_s"] * n_steps / 3600
            r["bonded_per_particle"] = r["contacts"] / dispersed.n
            per_state[name] = r
        out["states"][key] = per_state
    c_cube = out["states"]["two_way"]["agglomerated"]["bonded_per_particle"]
    c_tree = out["states"]["two_way"]["agglomerated_tree"]["bonded_per_particle"]
    c = profile.get("bonded_per_substepped")
    c = c_cube if c is None else float(c)
    # weight of the cube state within agglomerated(c), c clipped to [c_tree, c_cube]
    w = float(np.clip((c - c_tree) / (c_cube - c_tree), 0.0, 1.0)) if c_cube > c_tree else 1.0
    out["projection"] = {"substepped_fraction": f, "bonded_per_substepped": c, "cube_weight": w,
                         "source": profile.get("source", "default: f = 1/2, compact cubes")}
    for key, per_state in out["states"].items():
        def mix(get):
            agg = (1.0 - w) * get(per_state["agglomerated_tree"]) + w * get(per_state["agglomerated"])
            return (1.0 - f) * get(per_state["dispersed"]) + f * agg
        out[f"projected_hours_{key}"] = float(mix(lambda r: r["projected_hours"]))
        out[f"projected_split_{key}"] = {k: float(mix(lambda r, k=k: r["split_s"][k]))
                                         for k in per_state["dispersed"]["split_s"]}
    # the multiple-time-step speed-up: the dispersed state with every particle taking the
    # collision sub-steps (uniform Δt_c, the reference of tests/validation/test_coupling_mts.py)
    uniform = _time_state(cfg, fluid.solver, states["dispersed"].copy(), fluid_state, "two-way", steps, warmup,
                          substepping="all")
    out["uniform_dt_c_dispersed_two_way"] = uniform
    out["mts_speedup_dispersed"] = uniform["step_s"] / out["states"]["two_way"]["dispersed"]["step_s"]
    split = out["projected_split_two_way"]
    out["split"] = split
    out["largest_term"] = max(split, key=split.get)
    return out
