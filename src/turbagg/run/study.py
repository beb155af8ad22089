"""Several runs as one resumable job: run each (skipping finished runs, resuming interrupted
ones from their checkpoints), analyse each, then draw the paper's figures of all together.

Used by ``turbagg demo`` and ``turbagg study NAME``; a study is a list of :class:`StudyRun`
entries (:data:`STUDIES`). An entry's overrides may contain ``{out}``, replaced by the
realisation's output folder (so a case can start from the spin-up checkpoint the same study
wrote); such an entry waits for that run to finish.

Realisations (``realisations=K``, first seed ``seed``): realisation i is the whole study again
with the spin-up seed ``fluid.seed = seed + i`` on every entry that starts from its own random
field (the spin-ups; the entries that start from a spin-up inherit its turbulence). Seeds give
independent realisations because the random initial field is drawn from each seed independently
and nothing else in a run is random; a bias that the common start (model spectrum, spin-up
length) gives every realisation is not removed by them (docs/reproduction.md, "Realisations"). The realisation with the preset's own seed lives in the output folder itself
(the layout of a single-realisation study), every other in ``<out>/seed-<S>``
(:func:`realisation_dirs`); the one-way and two-way runs of one realisation share its spin-up,
so their difference is paired.

``jobs=N > 1`` runs up to N runs side by side, each in its own process at one thread
(``fluid.threads = 1`` for new runs, ``NUMBA_NUM_THREADS=1``); ``jobs=1`` runs them one after
another in this process.
"""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["StudyRun", "run_study", "realisation_dirs", "find_realisations", "finished", "has_particles", "DEMO", "REDUCED", "SPECTRA", "CASE2",
           "COLLISION_STEPS", "STUDIES", "FIGURES"]


@dataclass(frozen=True)
class StudyRun:
    """One run of a study: sub-folder name, preset or TOML file, and ``--set`` overrides."""

    name: str
    case: str
    overrides: tuple[str, ...] = field(default_factory=tuple)

    @property
    def after(self) -> tuple[str, ...]:
        """The runs of the same study this one starts from (``{out}/<name>/`` in its overrides)."""
        return tuple(dict.fromkeys(m for o in self.overrides for m in re.findall(r"\{out\}/([^/'\"]+)/", o)))


#: The demo: the ``demo`` preset with both couplings.
DEMO = (
    StudyRun("one-way", "demo", ("coupling.mode=one-way",)),
    StudyRun("two-way", "demo", ("coupling.mode=two-way",)),
)

#: The reduced-scale reproduction (docs/reproduction.md): the 48³ spin-up, then case 2 and the
#: adhesion sweep (cases 9, 10, 11, 12), each with one-way and two-way coupling.
REDUCED = (StudyRun("hit48", "study-hit48"),) + tuple(
    StudyRun(f"case{c}-{mode}", f"study-case{c}",
             (f"coupling.mode={mode}", "fluid.init='{out}/hit48/checkpoint.h5'"))
    for c in (2, 9, 10, 11, 12) for mode in ("one-way", "two-way")
)

#: Figure 2b of the reduced-scale reproduction: cases 1-4 (Ad_0 = 12.3) and 5-8 (no adhesion), the
#: Stokes-number series, two-way only (the one-way fluid is the particle-free one).  Meant for the
#: same output folder as :data:`REDUCED`: it shares the spin-up and the two-way case-2 run, and
#: its comparison (examples/reproduction_series.py) takes the particle-free fluid from the
#: one-way case-2 run of :data:`REDUCED`.
SPECTRA = (StudyRun("hit48", "study-hit48"),) + tuple(
    StudyRun(f"case{c}-two-way", f"study-case{c}",
             ("coupling.mode=two-way", "fluid.init='{out}/hit48/checkpoint.h5'"))
    for c in (2, 6, 1, 5, 3, 7, 4, 8)  # pairs with and without adhesion; case 2 first (Fig. 2a)
)

#: Case 2 of the reduced-scale reproduction alone (the first three runs of :data:`REDUCED`): the
#: study for many realisations of the two couplings.
CASE2 = REDUCED[:3]

#: Collision-step sensitivity of the reduced two-way case 2: n_c = 10 (the preset's 22.7
#: collision sub-steps per contact time), 20 and 40. Shares the spin-up and the n_c = 10 run with
#: :data:`REDUCED`.
COLLISION_STEPS = REDUCED[:1] + REDUCED[2:3] + tuple(
    StudyRun(f"case2-two-way-nc{n_c}", "study-case2",
             ("coupling.mode=two-way", f"time.collision_substeps={n_c}", "fluid.init='{out}/hit48/checkpoint.h5'"))
    for n_c in (20, 40)
)

STUDIES = {"demo": DEMO, "reduced": REDUCED, "spectra": SPECTRA, "case2": CASE2, "collision-steps": COLLISION_STEPS}

#: Folder (inside the study's output folder) for each study's figures; default "figures".
FIGURES = {"spectra": "figures-spectra", "case2": "figures-case2", "collision-steps": "figures-collision-steps"}


def finished(run_dir: Path) -> bool:
    """The run in ``run_dir`` ran to its end (its summary.json says so)."""
    s = run_dir / "summary.json"
    return s.is_file() and bool(json.loads(s.read_text()).get("finished"))


def _analysed(run_dir: Path) -> bool:
    """analysis.h5 exists and is newer than run.h5 (a finished run shared by two studies is
    analysed once)."""
    a, r = run_dir / "analysis.h5", run_dir / "run.h5"
    return a.is_file() and a.stat().st_mtime > r.stat().st_mtime


def has_particles(run_dir: Path) -> bool:
    """The run in ``run_dir`` has particles (a ``[particles]`` section in its config.toml)."""
    import tomllib

    return "particles" in tomllib.loads((run_dir / "config.toml").read_text())


@dataclass(frozen=True)
class _Planned:
    """One run of one realisation: its folder, entry, resolved overrides and the folders it waits for."""

    dir: Path
    entry: StudyRun
    overrides: tuple[str, ...]
    after: tuple[Path, ...]


def own_seed(runs: tuple[StudyRun, ...]) -> int:
    """The spin-up seed of the study's presets: ``fluid.seed`` of its first entry that starts
    from nothing of the study."""
    from turbagg.config import load_config

    first = next(r for r in runs if not r.after)
    return int(load_config(first.case, list(first.overrides)).fluid.seed)


def realisation_dirs(out: str | Path, seeds, own: int) -> list[Path]:
    """Output folder of each seed's realisation: ``out`` for the presets' own seed ``own``,
    ``out/seed-<S>`` for every other."""
    out = Path(out)
    return [out if s == own else out / f"seed-{s}" for s in seeds]


def find_realisations(out: str | Path) -> list[Path]:
    """The realisation folders of a study in ``out`` (:func:`realisation_dirs`): ``out`` itself
    when it holds runs, then every ``out/seed-<S>`` that does, in the order of S."""
    out = Path(out)

    def has_runs(d: Path) -> bool:
        return any((c / "config.toml").is_file() or (c / "run.h5").is_file() for c in d.iterdir() if c.is_dir())

    seeded = sorted((d for d in out.glob("seed-*") if d.is_dir() and d.name[5:].isdigit()), key=lambda d: int(d.name[5:]))
    return [d for d in ([out] if out.is_dir() else []) + seeded if has_runs(d)]


def _plan(runs, out: Path, realisations: int, seed: int | None) -> list[_Planned]:
    own = own_seed(runs)
    first = own if seed is None else seed
    if realisations < 1:
        raise ValueError(f"realisations must be at least 1, not {realisations}")
    seeds = range(first, first + realisations)
    plan = []
    for s, root in zip(seeds, realisation_dirs(out, seeds, own)):
        for r in runs:
            overrides = tuple(o.replace("{out}", str(root)) for o in r.overrides)
            if not r.after and s != own:
                overrides += (f"fluid.seed={s}",)
            plan.append(_Planned(root / r.name, r, overrides, tuple(root / a for a in r.after)))
    return plan


def _resumable(run_dir: Path) -> bool:
    """A started run: its config and a checkpoint (the newest, or the one before it when a crash
    came between the two renames of a checkpoint write; the resume picks the sound one)."""
    from turbagg.io.checkpoint import previous_path

    ck = run_dir / "checkpoint.h5"
    return (run_dir / "config.toml").is_file() and (ck.is_file() or previous_path(ck).is_file())


def _say(i: int, n: int, p: _Planned, what: str) -> None:
    print(f"[{i}/{n}] {p.dir}: {what}", file=sys.stderr)


def _run_here(plan: list[_Planned], progress, on_finished) -> bool:
    """Run the planned runs one after another in this process, calling ``on_finished(dir)``
    after each finished one; False when one was interrupted."""
    from turbagg.config import load_config
    from turbagg.run.simulation import Simulation

    for i, p in enumerate(plan, 1):
        if finished(p.dir):
            _say(i, len(plan), p, "finished earlier, kept")
            on_finished(p.dir)
            continue
        if _resumable(p.dir):
            _say(i, len(plan), p, "resuming from its checkpoint")
            sim = Simulation.resume(p.dir, progress=progress)
        else:
            _say(i, len(plan), p, f"{p.entry.case} {' '.join(p.overrides)}")
            sim = Simulation.create(load_config(p.entry.case, list(p.overrides)), p.dir, overwrite=True,
                                    progress=progress)
        if sim.run()["interrupted"]:
            return False
        on_finished(p.dir)
    return True


def _command(p: _Planned) -> list[str]:
    """The ``turbagg run`` command line of a planned run, at one thread, without progress bar."""
    base = [sys.executable, "-m", "turbagg", "run", "--quiet"]
    if _resumable(p.dir):
        return base + ["--resume", str(p.dir)]
    sets = [a for o in (*p.overrides, "fluid.threads=1") for a in ("--set", o)]
    return base + [p.entry.case, "--out", str(p.dir), "--overwrite", *sets]


def _run_side_by_side(plan: list[_Planned], jobs: int, on_finished) -> bool:
    """Run the planned runs in up to ``jobs`` processes at a time, each waiting for the runs it
    starts from; each process writes its log to ``<run>/study.log``; ``on_finished(dir)``
    follows each finished run. False when one was interrupted; a run that fails stops the
    study (RunError) after the others end. However this function ends (Ctrl-C, SIGTERM,
    SIGHUP, an error), every run still going gets one SIGINT, writes its checkpoint and is
    waited for: no run outlives the study to meet a second writer when the study is started
    again."""
    from turbagg.config import ConfigError
    from turbagg.run.simulation import RunError

    env = {**os.environ, "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    todo = [p for p in plan if not finished(p.dir)]
    for i, p in enumerate(plan, 1):
        if p not in todo:
            _say(i, len(plan), p, "finished earlier, kept")
            on_finished(p.dir)
    running: dict = {}
    failed, interrupted = [], False
    handlers = _interrupt_on_termination()
    try:
        while todo or running:
            for p, proc in list(running.items()):
                rc = proc.poll()
                if rc is None:
                    continue
                del running[p]
                if rc == 130:
                    interrupted = True
                elif rc != 0 or not finished(p.dir):
                    failed.append(f"{p.dir} (exit {rc}; see {p.dir / 'study.log'})")
                else:
                    on_finished(p.dir)
            if failed or interrupted:
                todo = []
            ready = [p for p in todo if all(finished(a) for a in p.after)]
            for p in ready[: max(0, jobs - len(running))]:
                todo.remove(p)
                cmd = _command(p)
                _say(plan.index(p) + 1, len(plan), p, " ".join(cmd[3:]))
                p.dir.mkdir(parents=True, exist_ok=True)
                with open(p.dir / "study.log", "a") as log:
                    # a session of its own: a Ctrl-C here reaches each run once, forwarded below
                    running[p] = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env,
                                                  start_new_session=True)
            if todo and not running and not ready:
                raise ConfigError("study: runs wait for runs that are not in it: "
                                  + ", ".join(f"{p.dir} after {[str(a) for a in p.after]}" for p in todo))
            time.sleep(0.5)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        for proc in running.values():  # each run writes a checkpoint on SIGINT
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for proc in running.values():
            proc.wait()
        for sig, handler in handlers.items():
            signal.signal(sig, handler)
    if failed:
        raise RunError("study: runs failed: " + "; ".join(failed))
    return not interrupted


def _interrupt_on_termination() -> dict:
    """Make SIGTERM and SIGHUP raise KeyboardInterrupt in this (main) thread; returns the
    handlers they had, to put back."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        return {}

    def stop(signum, frame):
        raise KeyboardInterrupt

    return {sig: signal.signal(sig, stop) for sig in (signal.SIGTERM, signal.SIGHUP)}


def run_study(runs: tuple[StudyRun, ...], out: str | Path, *, progress: bool | None = None,
              figures: str = "figures", realisations: int = 1, seed: int | None = None, jobs: int = 1,
              keep: str | Path | None = None) -> dict:
    """Run, analyse and plot ``realisations`` realisations of the study (spin-up seeds ``seed``,
    ``seed + 1``, …; default: the presets' own seed first), ``jobs`` runs at a time; returns
    {"runs": [dirs], "figures": dir, "written": [...], "skipped": [...], "interrupted": bool}.
    Safe to call again after an interruption: finished runs are kept, interrupted ones continue
    from their checkpoints. ``figures``: sub-folder of ``out`` for the figures, drawn from the
    runs of every realisation (the realisations of a case as their mean ± 1 SE).

    ``keep``: a folder for the kept results of the runs (:mod:`turbagg.run.keep`). Kept runs
    missing from ``out`` are restored into it first (and so not run again); each run, once
    finished (and analysed, if it has particles), is kept there."""
    from turbagg.plots import plot_all
    from turbagg.run.keep import keep_run, restore
    from turbagg.run.postprocess import analyze_run

    out = Path(out)
    if keep is not None:
        for d in restore(keep, out):
            print(f"{d}: restored from the kept results in {keep}", file=sys.stderr)

    def on_finished(d: Path) -> None:
        if keep is None:
            return
        if has_particles(d) and not _analysed(d):
            analyze_run(d)
        dest = Path(keep) / d.relative_to(out)
        kept = dest / "summary.json"
        if not kept.is_file() or kept.read_bytes() != (d / "summary.json").read_bytes():
            keep_run(d, dest)

    plan = _plan(runs, out, realisations, seed)
    dirs = [p.dir for p in plan]
    done = _run_here(plan, progress, on_finished) if jobs <= 1 else _run_side_by_side(plan, jobs, on_finished)
    if not done:
        return {"runs": dirs, "interrupted": True}
    particle_runs = [d for d in dirs if has_particles(d)]
    for d in particle_runs:
        if not _analysed(d):
            analyze_run(d)
    figures = out / figures
    written, skipped = plot_all(particle_runs or dirs, figures)
    return {"runs": dirs, "figures": figures, "written": written, "skipped": skipped, "interrupted": False}
