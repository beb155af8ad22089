"""GPU measurements of the issue "GPU backend" (run by benchmarks/gpu/check.sh on a machine with
one NVIDIA GPU): component timings, agreement with the CPU backend, and a real run.

Writes one JSON file (argument 1) with the keys the issue names, so that scripts can read it:
``device``, ``fluid_step_s``, ``dem_substep_s``, ``coupled_step_s`` (per state),
``case2_two_way_minutes``, ``case2_run_minutes_per_time_unit``. ``dem_substep_s`` times the
sub-step kernels alone (turbagg.backends.cuda_particles), the neighbour list staying as built on
the CPU; ``coupled_step_s`` the whole coupled fluid step of ``turbagg bench coupled`` on the
GPU, per stand-in state, and ``case2_two_way_minutes`` its projection of the full case 2
(n_c = 40 and n_c = 12); ``case2_run_minutes_per_time_unit`` comes from a real two-way case-2 run
from a random field for the time left. Every figure is a median over repeats of one process,
with the device synchronised before each clock reading.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np


def agreement(steps: int = 200) -> dict:
    """hit128's solver from one random field on both backends for ``steps`` steps:
    max |u_hat_gpu - u_hat_cpu| / max |u_hat_cpu| (round-off growth, cuFFT against pyFFTW)."""
    from turbagg.backends import get_backend
    from turbagg.fluid import initial
    from turbagg.fluid.solver import FluidSolver

    kw = dict(forcing_power=0.015, k_f=5.0)
    cpu = FluidSolver(128, 0.001, 0.005, **kw)
    gpu = FluidSolver(128, 0.001, 0.005, backend=get_backend("cuda"), **kw)
    u0 = initial.random_field(cpu.grid, seed=1, energy=0.1, k_peak=3.0)
    a, b = cpu.make_state(u0), gpu.make_state(u0)
    out = {"steps": steps, "relative_difference": []}
    for i in range(1, steps + 1):
        cpu.step(a)
        gpu.step(b)
        if i in (1, 10, 50, steps):
            diff = np.abs(gpu.to_host(b.u_hat) - a.u_hat).max() / np.abs(a.u_hat).max()
            out["relative_difference"].append([i, float(diff)])
    return out


def dem_substep(repeats: int = 50, n_side: int = 36) -> dict:
    """One collision sub-step (pair kernel + particle pass, turbagg.backends.cuda_particles) of
    the full case 2's particles in the ``agglomerated_tree`` state of ``turbagg bench coupled``
    (46,656 particles, 729 trees of 64), its history made live by 5 CPU sub-steps first."""
    from turbagg.backends import cuda_particles, get_backend
    from turbagg.bench.coupled import tree_agglomerates_state
    from turbagg.config import load_config
    from turbagg.fluid.grid import BOX_LENGTH
    from turbagg.particles.integrator import advance
    from turbagg.particles.material import stiffest_pair_scales
    from turbagg.particles.records import Loads, bodies, pair_arrays, pair_list
    from turbagg.particles.system import DEMSystem
    from turbagg.run.particles import contact_models, material_from_config

    be = get_backend("cuda")
    cfg = load_config("case2", ["fluid.init=random"])
    p = cfg.particles
    mat = material_from_config(cfg)
    sc = stiffest_pair_scales(mat, np.array([p.radius]), np.array([p.density]))
    dem = DEMSystem(tree_agglomerates_state(n_side ** 3, p.radius, p.density, sc.delta_c, BOX_LENGTH), mat,
                    models=contact_models(cfg), overlap_tol=None)
    s, cs = dem.state, dem.contacts
    dt = cfg.fluid.dt / (cfg.time.particle_substeps * cfg.time.collision_substeps)
    advance(s, None, 5, dt, None, None, cs)

    def on_device(rec):
        return type(rec)(*(be.to_device(np.array(a)) if isinstance(a, np.ndarray) else a for a in rec))

    b = on_device(bodies(s, s.mass, 1.0 / s.mass, 1.0 / s.inertia))
    pl, pa = on_device(pair_list(cs.nlist)), on_device(pair_arrays(cs))
    ld = on_device(Loads(np.zeros((0, 3)), np.zeros((0, 3)), False))
    active, disp2 = be.to_device(np.ones(s.n, np.uint8)), be.to_device(np.zeros(s.n))
    cuda_particles.substep(cs.law, b, s.box, pl, active, pa, ld, dt, True, disp2)  # compiles
    times = []
    for _ in range(repeats):
        be.synchronize()
        t = time.perf_counter()
        cuda_particles.substep(cs.law, b, s.box, pl, active, pa, ld, dt, True, disp2)
        be.synchronize()
        times.append(time.perf_counter() - t)
    return {"particles": int(s.n), "listed_pairs": int(cs.nlist.pi.shape[0]), "bonded": dem.n_bonded(),
            "repeats": repeats, "substep_s": float(np.median(times))}


def coupling_pieces(repeats: int = 20, n: int = 128, n_side: int = 36) -> dict:
    """The coupling kernels of turbagg.backends.cuda_coupling at the full case 2's size
    (46,656 particles in the agglomerated-tree positions of ``bench coupled``, 128³ grid), each
    timed alone: median seconds per call (the coupled stepper calls them through
    ``cuda_coupling.coupling_kernels``, on device arrays; it copies the particle state up and the
    fluid load back once per particle step)."""
    from turbagg.backends import cuda_coupling, get_backend
    from turbagg.bench.coupled import tree_agglomerates_state
    from turbagg.coupling.forces import FluidForceParams
    from turbagg.coupling.interpolation import INTERPOLATION_SCHEMES
    from turbagg.fluid.grid import BOX_LENGTH

    be = get_backend("cuda")
    xp, dev = be.xp, be.to_device
    state = tree_agglomerates_state(n_side ** 3, 0.02, 10.0, 1e-4, BOX_LENGTH)
    m = state.n
    rng = np.random.default_rng(0)
    x, radius = dev(state.x), dev(state.radius)
    fields_nm = dev(rng.standard_normal((n, n, n, 6)))
    base, w, out = xp.empty((m, 3), dtype=xp.int64), xp.empty((m, 3, 2)), xp.empty((m, 6))
    u, vort, v, om, f, mo = (dev(rng.standard_normal((m, 3))) for _ in range(6))
    d, phi = dev(np.full(m, 0.04)), dev(np.zeros(m))
    grid = xp.zeros((3, n, n, n))
    lvf, spread = cuda_coupling.make_local_volume_fraction(xp), cuda_coupling.make_spread_add(xp)
    model = FluidForceParams(mu=0.001).model()
    calls = {
        "locate_trilinear": lambda: cuda_coupling.locate(x, n, INTERPOLATION_SCHEMES["trilinear"], base, w),
        "gather6": lambda: cuda_coupling.gather6_node_major(fields_nm, base, w, out),
        "fluid_forces": lambda: cuda_coupling.fluid_forces_kernel(u, vort, v, om, d, phi, model, f, mo),
        "local_volume_fraction": lambda: lvf(x, radius),
        "spread_add_roma": lambda: spread(grid, x, f, "roma", -0.1),
    }
    res = {"particles": int(m), "n": n, "repeats": repeats}
    for name, call in calls.items():
        call()  # compiles
        times = []
        for _ in range(repeats):
            be.synchronize()
            t = time.perf_counter()
            call()
            be.synchronize()
            times.append(time.perf_counter() - t)
        res[f"{name}_s"] = float(np.median(times))
    return res


def coupled(n_c: int) -> dict:
    """``turbagg bench coupled`` of the full case 2 on the GPU (two fluid steps per state after
    one warm-up; the projection from the default profile, f = 1/2)."""
    from turbagg.bench.coupled import bench_coupled
    from turbagg.config import load_config

    cfg = load_config("case2", ["run.backend=cuda", "fluid.init=random", f"time.collision_substeps={n_c}"])
    return bench_coupled(cfg, steps=2, warmup=1)


def case2_run(t_end: float, out_dir: Path) -> dict:
    """A real two-way case-2 run (n_c = 12, phi held over the fluid step) on the GPU from a
    random field to ``t_end``: wall minutes per unit of simulated time."""
    from turbagg import Simulation

    sim = Simulation.from_case("case2", set={"run.backend": "cuda", "fluid.init": "random", "time.t_end": t_end,
                                             "coupling.mode": "two-way", "time.collision_substeps": 12,
                                             "coupling.phi_update": "fluid_step", "output.progress": False},
                               out=out_dir, overwrite=True)
    t0 = time.perf_counter()
    sim.run()
    wall = time.perf_counter() - t0
    return {"case": "case2 two-way n_c=12", "t_end": t_end, "wall_s": wall,
            "minutes_per_time_unit": wall / 60.0 / t_end}


def real_run(t_end: float, out_dir: Path) -> dict:
    """hit128 (fluid only, the paper's grid) on the GPU from a random field to ``t_end``."""
    from turbagg import Simulation

    sim = Simulation.from_case("hit128", set={"run.backend": "cuda", "time.t_end": t_end,
                                              "output.progress": False}, out=out_dir, overwrite=True)
    t0 = time.perf_counter()
    sim.run()
    wall = time.perf_counter() - t0
    return {"case": "hit128", "t_end": t_end, "wall_s": wall, "minutes_per_time_unit": wall / 60.0 / t_end,
            "q_end": sim.fluid_statistics()["q"]}


def main(path: str) -> None:
    import cupy

    from turbagg.bench.fluid import bench_fluid

    res: dict = {"device": None, "dem_substep_s": None, "coupled_step_s": {"dispersed": None, "agglomerated": None},
                 "case2_two_way_minutes": None, "case2_run_minutes_per_time_unit": None}
    for dtype in ("float64", "float32"):
        r = bench_fluid(n=128, dtype=dtype, repeats=50, backend="cuda")
        res["device"] = r["device"]
        res[f"fluid_{dtype}"] = r
        print(json.dumps({dtype: r}), flush=True)
    res["fluid_step_s"] = res["fluid_float64"]["step_s"]
    cpu = bench_fluid(n=128, dtype="float64", repeats=10, backend="cpu")
    res["fluid_cpu_same_machine"] = cpu
    res["agreement"] = agreement()
    print(json.dumps(res["agreement"]), flush=True)
    res["dem"] = dem_substep()
    res["dem_substep_s"] = res["dem"]["substep_s"]
    print(json.dumps(res["dem"]), flush=True)
    res["coupling_pieces"] = coupling_pieces()
    print(json.dumps(res["coupling_pieces"]), flush=True)
    Path(path).write_text(json.dumps(res, indent=2) + "\n")  # what is done so far survives a timeout
    for n_c in (40, 12):
        r = coupled(n_c)
        res[f"coupled_nc{n_c}"] = r
        print(json.dumps({f"coupled_nc{n_c}": r}), flush=True)
        if n_c == 40:
            two = r["states"]["two_way"]
            res["coupled_step_s"] = {k: two[k]["step_s"] for k in ("dispersed", "agglomerated", "agglomerated_tree")}
        key = "case2_two_way_minutes" if n_c == 40 else "case2_two_way_minutes_nc12"
        res[key] = 60.0 * r["projected_hours_two_way"]
        Path(path).write_text(json.dumps(res, indent=2) + "\n")
    res["case2_run"] = case2_run(1.0, Path("/tmp/gpu-case2"))
    res["case2_run_minutes_per_time_unit"] = res["case2_run"]["minutes_per_time_unit"]
    Path(path).write_text(json.dumps(res, indent=2) + "\n")
    print(json.dumps(res["case2_run"]), flush=True)
    res["run"] = real_run(20.0, Path("/tmp/gpu-hit128"))
    res["run"]["fluid_minutes_per_time_unit"] = res["run"].pop("minutes_per_time_unit")
    free, total = cupy.cuda.runtime.memGetInfo()
    res["gpu_memory"] = {"pool_bytes": int(cupy.get_default_memory_pool().total_bytes()),
                         "device_used_bytes": int(total - free), "device_total_bytes": int(total)}
    Path(path).write_text(json.dumps(res, indent=2) + "\n")
    print(json.dumps(res["run"]), json.dumps(res["gpu_memory"]), flush=True)


if __name__ == "__main__":
    main(sys.argv[1])
