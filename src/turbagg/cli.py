"""The ``turbagg`` command: run | demo | cases | show | analyze | plot | bench.

Exit status (docs/output.md):

* 0 success;
* 2 invalid input (config, files), also a ``--resume`` that finds no sound checkpoint, and a
  backend (``run.backend``) that cannot run here or lacks a part the run needs;
* 3 a run stopped on a numerical failure (the last good checkpoint is kept);
* 74 an output could not be written (full disk, any OSError; sysexits' EX_IOERR): the partial
  write is removed, the last good checkpoint and every earlier output are kept;
* 130 interrupted: in a run's loop a checkpoint was written (continue with ``--resume``);
  outside it (setting up, closing), no new checkpoint, and the message says so.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from turbagg import __version__
from turbagg.backends import BACKENDS
from turbagg.config import ConfigError

__all__ = ["main"]


def _write_json(path: str | None, data: dict) -> None:
    if path:
        Path(path).write_text(json.dumps(data, indent=2, default=_jsonable) + "\n")


def _jsonable(o):
    import numpy as np

    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o).__name__)


# -- commands ---------------------------------------------------------------------------------

def cmd_cases(args) -> int:
    from turbagg.config import list_cases

    cases = list_cases()
    width = max(len(n) for n, _ in cases)
    for name, desc in cases:
        print(f"{name:<{width}}  {desc}")
    return 0


def cmd_show(args) -> int:
    from turbagg.config import load_config, to_toml
    from turbagg.run.derived import coupled_derived, dem_derived, fluid_derived

    cfg = load_config(args.case, args.set)
    print(to_toml(cfg), end="")
    derived = {}
    if cfg.kind != "dem":
        derived["fluid"] = fluid_derived(cfg)
    if cfg.particles is not None:
        derived["particles"] = dem_derived(cfg)
    if cfg.kind == "coupled":
        derived["case"] = coupled_derived(cfg)
    print("\n# derived")
    for section, values in derived.items():
        for k, v in values.items():
            print(f"# {section}.{k} = {_fmt(v)}")
    _write_json(args.json, derived)
    return 0


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def cmd_run(args) -> int:
    from turbagg.config import load_config, parse_overrides
    from turbagg.run.simulation import Simulation

    if args.resume:
        if args.case:
            raise ConfigError("give either a case or --resume DIR, not both")
        sim = Simulation.resume(args.resume, parse_overrides(args.set), progress=False if args.quiet else None)
        out = Path(args.resume)
    else:
        if not args.case or not args.out:
            raise ConfigError("usage: turbagg run NAME_OR_FILE --out DIR  (or turbagg run --resume DIR)")
        cfg = load_config(args.case, args.set)
        sim = Simulation.create(cfg, args.out, overwrite=args.overwrite, progress=False if args.quiet else None)
        out = Path(args.out)
    summary = sim.run()
    if not sim.ranks.root:
        return 130 if summary["interrupted"] else 0
    state = "finished" if summary["finished"] else "interrupted" if summary["interrupted"] else "stopped"
    print(f"{state} at t = {summary['t']:.6g} after {summary['steps']} steps "
          f"({summary['wall_s']:.1f} s wall, {summary['s_per_step'] or 0:.4g} s/step); output in {out}/")
    return 130 if summary["interrupted"] else 0


def cmd_analyze(args) -> int:
    from turbagg.run.postprocess import analyze_file, analyze_run, summary_json

    target = Path(args.target)
    tol = {}
    if target.is_dir():
        if args.box is not None:
            raise ConfigError("--box is for external particle files; a run directory knows its box")
        results, out = analyze_run(target)
    else:
        if args.box is None:
            raise ConfigError(f"{target} is a particle file: give its periodic box side with --box L")
        from turbagg.analysis import TOUCH_RTOL

        rel = TOUCH_RTOL if args.rel_tolerance is None else args.rel_tolerance
        tol = {"tolerance": args.tolerance, "rel_tolerance": rel}
        results, out = analyze_file(target, args.box, args.tolerance, rel_tolerance=rel)
        print(f"contacts inferred from touching: |x_i - x_j| <= (r_i + r_j)(1 + {rel:g}) + {args.tolerance:g}"
              " (periodic minimum image)")

    def f(v, w=7, p=3):
        return f"{'-':>{w}}" if v is None or (isinstance(v, float) and v != v) else f"{v:>{w}.{p}f}"

    print(f"{'t':>10} {'N_agg':>7} {'N_span':>6} {'mean N':>8} {'(all)':>8} {'max N':>7} {'Rgyr/rp':>8} "
          f"{'(all)':>8} {'d_f':>7} {'V_par':>7} {'V_rel':>7}")
    for r in results:
        print(f"{f(r.get('t'), 10, 4)} {r['n_agglomerates']:>7d} {r['n_spanning']:>6d} {f(r['mean_n'], 8, 2)} "
              f"{f(r['mean_n_all'], 8, 2)} {r['max_n'] or 0:>7d} {f(r['rgyr_weighted'], 8, 2)} "
              f"{f(r['rgyr_weighted_all'], 8, 2)} {f(r['d_f'])} {f(r['v_par'])} {f(r['v_rel'])}")
    last = results[-1]
    print("mean N and Rgyr/rp (particle-weighted) leave out the N_span box-spanning agglomerates "
          "(no R_gyr); (all) keeps them")
    if last["d_f"] is None and last.get("d_f_reason"):
        print(f"d_f at the last snapshot: {last['d_f_reason']}")
    if last["phi_slope"] is not None:
        binned = (f"{last['phi_slope_binned']:.3f}" if last["phi_slope_binned"] is not None
                  else f"- ({last['phi_binned_fit_reason']})")
        df3 = f"{last['d_f'] - 3:.3f}" if last["d_f"] is not None else "-"
        print(f"phi slope (eq. 29) at the last snapshot: {last['phi_slope']:.3f}, d_f - 3 = {df3}: derived from "
              f"d_f (phi_i is N_i times a power of R_gyr,i), not a test of eq. 29; fit on the bin means of "
              f"Fig. 7a: {binned} (differs from d_f - 3 only by the binning)")
    print(f"wrote {out}")
    _write_json(args.json, summary_json(results, **tol))
    return 0


def cmd_plot(args) -> int:
    from turbagg.plots import plot_all

    for d in args.runs:
        if not (Path(d) / "run.h5").is_file():
            raise ConfigError(f"{d} is not a run directory (no run.h5)")
    written, skipped = plot_all(args.runs, args.out)
    for p in written:
        print(f"wrote {p}")
    for fig, why in skipped:
        print(f"skipped {fig}: {why}")
    return 0


def cmd_demo(args) -> int:
    args.name = "demo"
    return cmd_study(args)


def cmd_study(args) -> int:
    from turbagg.run.study import FIGURES, STUDIES, run_study

    if args.name not in STUDIES:
        raise ConfigError(f"unknown study {args.name!r}; studies: {', '.join(STUDIES)}")
    out = args.out or f"runs/{'demo' if args.name == 'demo' else 'study'}"
    args.out = out
    res = run_study(STUDIES[args.name], out, progress=False if args.quiet else None,
                    figures=FIGURES.get(args.name, "figures"), realisations=getattr(args, "realisations", 1),
                    seed=getattr(args, "seed", None), jobs=getattr(args, "jobs", 1), keep=getattr(args, "keep", None))
    if res["interrupted"]:
        print(f"interrupted; run the same command again to continue ({args.out})")
        return 130
    for d in res["runs"]:
        print(f"run output: {d}/ (run.h5, analysis.h5, summary.json)")
    for fig, why in res["skipped"]:
        print(f"skipped {fig}: {why}")
    print(f"figures: {res['figures']}/ ({len(res['written'])} PNG with their CSV data)")
    return 0


def cmd_bench(args) -> int:
    if args.what == "fluid":
        from turbagg.backends.mpi import world_rank
        from turbagg.bench.fluid import bench_fluid
        from turbagg.run.compose import backend_name

        res = bench_fluid(n=args.n, dtype=args.dtype, threads=args.threads or None, fft=args.fft,
                          repeats=args.repeats or 20, backend=backend_name(args.backend))
        if world_rank() != 0:  # on MPI ranks, rank 0 reports
            return 0
        print(f"fluid step at N={res['n']} {res['dtype']} threads={res['threads']} fft={res['backend']} on "
              f"{res['run_backend']} ({res['device']}):")
        print(f"  step_s      {res['step_s'] * 1e3:9.2f} ms (median)")
        print(f"  fft_floor_s {res['fft_floor_s'] * 1e3:9.2f} ms (9 transforms, median)")
        print(f"  ratio       {res['ratio']:9.2f}")
        largest = f" (largest of {res['ranks']} ranks)" if res["ranks"] > 1 else ""
        print(f"  peak_rss_mb {res['peak_rss_mb']:9.1f}{largest}")
        if "comm_bytes_per_step" in res:
            print(f"  sent per rank and step {res['comm_bytes_per_step'] / 2**20:.2f} MiB "
                  f"(model {res['comm_bytes_per_step_model'] / 2**20:.2f} MiB)")
        _write_json(args.json, res)
        return 0
    if args.what == "dem":
        from turbagg.backends.mpi import world_size
        from turbagg.bench.dem import _ranks_table, _table, bench_dem, bench_dem_ranks

        if world_size() > 1:
            from turbagg.backends import get_backend

            comm = get_backend("mpi").comm
            res = bench_dem_ranks(comm)
            if comm.Get_rank() == 0:
                print(_ranks_table(res))
                _write_json(args.json, res)
            return 0
        res = bench_dem()
        print(_table(res))
        _write_json(args.json, res)
        return 0
    if args.what == "coupled":
        from turbagg.backends.mpi import world_rank
        from turbagg.bench.coupled import bench_coupled, substep_profile
        from turbagg.config import load_config

        if args.fraction_from is not None and args.substepped_fraction is not None:
            raise ConfigError("give --substepped-fraction or --fraction-from, not both")
        profile = None
        if args.fraction_from is not None:
            try:
                profile = substep_profile(args.fraction_from)
            except (OSError, ValueError) as e:
                raise ConfigError(f"--fraction-from: {e}") from None
        elif args.substepped_fraction is not None:
            if not 0.0 <= args.substepped_fraction <= 1.0:
                raise ConfigError(f"--substepped-fraction must lie in [0, 1], got {args.substepped_fraction}")
            profile = {"substepped_fraction": args.substepped_fraction, "source": "--substepped-fraction"}
        if args.bonded_per_substepped is not None:
            if args.fraction_from is not None or args.substepped_fraction is None:
                raise ConfigError("--bonded-per-substepped goes with --substepped-fraction (--fraction-from "
                                  "measures both)")
            if not args.bonded_per_substepped > 0.0:
                raise ConfigError(f"--bonded-per-substepped must be > 0, got {args.bonded_per_substepped}")
            profile["bonded_per_substepped"] = args.bonded_per_substepped
            profile["source"] = "--substepped-fraction, --bonded-per-substepped"
        res = bench_coupled(load_config(args.case, args.set), steps=args.repeats or 3, profile=profile)
        if world_rank() != 0:  # on MPI ranks, rank 0 reports
            return 0
        print(f"coupled {args.case}: N = {res['n']}^3, {res['n_particles']} particles, "
              f"{res['fluid_steps_to_t_end']} fluid steps to t = {res['t_end']:g}")
        for mode, states in res["states"].items():
            for name, r in states.items():
                split = ", ".join(f"{k} {v:.3f}" for k, v in r["split_s"].items())
                print(f"  {mode:8s} {name:12s} {r['step_s']:.3f} s/step (sub-stepped {r['substepped_fraction']:.2f}; "
                      f"{split}) -> {r['projected_hours']:.1f} h")
        print(f"multiple time stepping vs uniform dt_c (dispersed, two-way): "
              f"{res['uniform_dt_c_dispersed_two_way']['step_s']:.3f} s/step -> speed-up {res['mts_speedup_dispersed']:.1f}x")
        pr = res["projection"]
        print(f"projection: sub-stepped fraction {pr['substepped_fraction']:.3f}, "
              f"{pr['bonded_per_substepped']:.2f} bonded contacts per sub-stepped particle ({pr['source']})")
        print(f"projected hours: "
              f"one-way {res['projected_hours_one_way']:.1f}, "
              f"two-way {res['projected_hours_two_way']:.1f}; largest term: {res['largest_term']}")
        _write_json(args.json, res)
        return 0
    raise ConfigError(f"unknown benchmark {args.what!r}")


# -- parser -----------------------------------------------------------------------------------

def _positive(text: str) -> int:
    v = int(text)
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, not {v}")
    return v


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="turbagg", description="Turbulent agglomeration of adhesive particles.")
    p.add_argument("--version", action="version", version=f"turbagg {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("demo", help="run the demo (one-way and two-way), analyse and plot it")
    s.add_argument("--out", default="runs/demo", help="output folder (default runs/demo)")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.set_defaults(func=cmd_demo)

    s = sub.add_parser("study", help="run a whole study (resumable): 'reduced' is the reduced-scale reproduction, "
                       "'spectra' its Stokes-number series (Fig. 2b), 'case2' its case 2 alone, "
                       "'collision-steps' the two-way case 2 at n_c = 10, 20, 40")
    s.add_argument("name", help="study name: demo | reduced | spectra | case2 | collision-steps")
    s.add_argument("--out", default=None, help="output folder (default runs/study)")
    s.add_argument("--realisations", type=_positive, default=1, metavar="K",
                   help="realisations: the study with spin-up seeds S, S+1, ..., S+K-1 (default 1)")
    s.add_argument("--seed", type=int, default=None, metavar="S",
                   help="first spin-up seed (default: the presets' own; other seeds go to OUT/seed-S)")
    s.add_argument("--jobs", type=_positive, default=1, metavar="N",
                   help="runs side by side, each in its own process at one thread (default 1: one after another)")
    s.add_argument("--keep", default=None, metavar="DIR",
                   help="keep the small results of each finished run in DIR (timeseries, spectra, analysis; "
                   "the spin-ups' final fields), and restore the runs kept there instead of running them again")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.set_defaults(func=cmd_study)

    s = sub.add_parser("cases", help="list the shipped presets")
    s.set_defaults(func=cmd_cases)

    s = sub.add_parser("show", help="print a resolved config and derived quantities")
    s.add_argument("case", help="preset name or TOML file")
    s.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a field (repeatable)")
    s.add_argument("--json", metavar="FILE", help="write the derived quantities as JSON")
    s.set_defaults(func=cmd_show)

    s = sub.add_parser("run", help="run a case, or continue one with --resume")
    s.add_argument("case", nargs="?", help="preset name or TOML file")
    s.add_argument("--out", help="run directory")
    s.add_argument("--resume", metavar="DIR", help="continue the run in DIR (optionally with --set time.t_end=...)")
    s.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a field (repeatable)")
    s.add_argument("--overwrite", action="store_true", help="replace a run already in --out")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.set_defaults(func=cmd_run)

    s = sub.add_parser("analyze", help="agglomerate analysis of a run directory or a particle file")
    s.add_argument("target", help="run directory, or a CSV/HDF5 particle file (then give --box)")
    s.add_argument("--box", type=float, help="periodic box side of an external particle file")
    s.add_argument("--tolerance", type=float, default=0.0,
                   help="contact inference for external files, absolute: touching when distance <= "
                        "(r_i + r_j)(1 + rel_tolerance) + tolerance (default 0)")
    s.add_argument("--rel-tolerance", type=float, default=None,
                   help="contact inference for external files, relative to r_i + r_j (default "
                        "turbagg.analysis.TOUCH_RTOL = 1e-9: exactly touching spheres touch despite round-off)")
    s.add_argument("--json", metavar="FILE", help="write the summary as JSON")
    s.set_defaults(func=cmd_analyze)

    s = sub.add_parser("plot", help="draw the paper's Figures 1-10 from run directories")
    s.add_argument("runs", nargs="+", help="run directories (one-way and two-way runs are overlaid)")
    s.add_argument("--out", required=True, help="folder for the PNG and CSV files")
    s.set_defaults(func=cmd_plot)

    s = sub.add_parser("bench", help="benchmarks")
    s.add_argument("what", choices=["fluid", "dem", "coupled"])
    s.add_argument("--case", default="case2", help="coupled: the case to time")
    s.add_argument("--set", action="append", metavar="KEY=VALUE", help="coupled: override a field of the case")
    s.add_argument("--substepped-fraction", type=float, default=None, metavar="F",
                   help="coupled: time-mean fraction of sub-stepped particles that weights the "
                        "dispersed against the compact-cube state in the projection (default 0.5)")
    s.add_argument("--fraction-from", metavar="RUN_DIR", default=None,
                   help="coupled: take that fraction and the bonded contacts per sub-stepped particle "
                        "from a finished coupled run's timeseries")
    s.add_argument("--bonded-per-substepped", type=float, default=None, metavar="C",
                   help="coupled, with --substepped-fraction: bonded contacts per sub-stepped particle, "
                        "which places the agglomerated state between the tree and the cube states "
                        "(default: the cubes)")
    s.add_argument("--n", type=int, default=128, help="fluid: grid size N")
    s.add_argument("--dtype", default="float64", choices=["float64", "float32"])
    s.add_argument("--threads", type=int, default=0, help="threads (0 = all cores)")
    s.add_argument("--fft", default="auto", choices=["auto", "pyfftw", "scipy", "numpy"])
    s.add_argument("--backend", default="cpu", choices=list(BACKENDS),
                   help="fluid: where the step runs (run.backend; cuda needs a GPU and the [cuda] extra)")
    s.add_argument("--repeats", type=int, default=None, help="timed steps (fluid: 20, coupled: 3)")
    s.add_argument("--json", metavar="FILE", help="write the results as JSON")
    s.set_defaults(func=cmd_bench)
    return p


#: Exit status when an output could not be written (sysexits' EX_IOERR).
EXIT_OUTPUT = 74

#: What Ctrl-C outside a run's loop says.
INTERRUPTED = "turbagg: interrupted outside the run's loop (no new checkpoint)"


def main(argv: list[str] | None = None) -> int:
    from turbagg.backends import BackendError
    from turbagg.run.simulation import OutputError, RunError

    args = build_parser().parse_args(argv)
    try:
        return _on_ranks(args.func, args)
    except BrokenPipeError:  # the reader went away (``turbagg show hit128 | head``): end quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # the interpreter's last flush must not fail again
        return 0
    except (ConfigError, BackendError) as err:
        _say(f"turbagg: error: {err}")
        return 2
    except RunError as err:
        _say(f"turbagg: run stopped: {err}")
        return 3
    except OutputError as err:
        _say(f"turbagg: output failed: {err}")
        return EXIT_OUTPUT
    except KeyboardInterrupt:  # Ctrl-C outside a run's loop (inside, the loop ends with a checkpoint)
        _say(INTERRUPTED)
        return 130


def _say(message: str) -> None:
    """An error on stderr: once for a run on MPI ranks (where every rank has the same one), from
    rank 0."""
    from turbagg.backends.mpi import world_rank

    if world_rank() == 0:
        print(message, file=sys.stderr)


def _on_ranks(func, args) -> int:
    """``func(args)``; on R > 1 MPI ranks an error that is not one of turbagg's own (which every
    rank raises together) prints its traceback and aborts every rank (exit status 1), instead of
    leaving the other ranks waiting for this one; Ctrl-C outside the run's loop aborts them with
    status 130."""
    from turbagg.backends import BackendError
    from turbagg.backends.mpi import world_size
    from turbagg.run.simulation import OutputError, RunError

    if world_size() == 1:
        return func(args)
    try:
        return func(args)
    except (ConfigError, BackendError, RunError, OutputError, BrokenPipeError):
        raise
    except KeyboardInterrupt:  # a rank may wait in a collective, where Python cannot take a signal
        from mpi4py import MPI

        _say(INTERRUPTED)
        sys.stderr.flush()
        MPI.COMM_WORLD.Abort(130)
        raise
    except BaseException:
        import traceback
        from mpi4py import MPI

        traceback.print_exc()
        sys.stderr.flush()
        MPI.COMM_WORLD.Abort(1)
        raise


if __name__ == "__main__":
    sys.exit(main())
