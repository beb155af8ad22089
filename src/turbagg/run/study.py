"""Several runs as one resumable job: run each (skipping finished runs, resuming interrupted
ones from their checkpoints), analyse each, then draw the paper's figures of all together.

Used by ``turbagg demo`` and ``turbagg study NAME``; a study is a list of :class:`StudyRun`
entries (:data:`STUDIES`). An entry's overrides may contain ``{out}``, replaced by the study's
output folder (so a case can start from the spin-up checkpoint the same study wrote).
"""
from __future__ import annotations

import json
import sys
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["StudyRun", "run_study", "DEMO", "REDUCED", "SPECTRA", "STUDIES", "FIGURES"]


@dataclass(frozen=True)
class StudyRun:
    """One run of a study: sub-folder name, preset or TOML file, and ``--set`` overrides."""

    name: str
    case: str
    overrides: tuple[str, ...] = field(default_factory=tuple)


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

STUDIES = {"demo": DEMO, "reduced": REDUCED, "spectra": SPECTRA}

#: Folder (inside the study's output folder) for each study's figures; default "figures".
FIGURES = {"spectra": "figures-spectra"}


def _finished(run_dir: Path) -> bool:
    s = run_dir / "summary.json"
    return s.is_file() and bool(json.loads(s.read_text()).get("finished"))


def _analysed(run_dir: Path) -> bool:
    """analysis.h5 exists and is newer than run.h5 (a finished run shared by two studies is
    analysed once)."""
    a, r = run_dir / "analysis.h5", run_dir / "run.h5"
    return a.is_file() and a.stat().st_mtime > r.stat().st_mtime


def _has_particles(run_dir: Path) -> bool:
    import tomllib

    return "particles" in tomllib.loads((run_dir / "config.toml").read_text())


def run_study(runs: tuple[StudyRun, ...], out: str | Path, *, progress: bool | None = None,
              figures: str = "figures") -> dict:
    """Run, analyse and plot; returns {"runs": [dirs], "figures": dir, "written": [...],
    "skipped": [...]}. Safe to call again after an interruption: finished runs are kept,
    interrupted ones continue from their checkpoints.  ``figures``: sub-folder of ``out`` for the
    figures."""
    from turbagg.config import load_config
    from turbagg.plots import plot_all
    from turbagg.run.postprocess import analyze_run
    from turbagg.run.simulation import Simulation

    out = Path(out)
    dirs = []
    for i, r in enumerate(runs, 1):
        d = out / r.name
        dirs.append(d)
        if _finished(d):
            print(f"[{i}/{len(runs)}] {r.name}: finished earlier, kept ({d})", file=sys.stderr)
            continue
        if (d / "checkpoint.h5").is_file() and (d / "config.toml").is_file():
            print(f"[{i}/{len(runs)}] {r.name}: resuming from its checkpoint", file=sys.stderr)
            sim = Simulation.resume(d, progress=progress)
        else:
            overrides = [o.replace("{out}", str(out)) for o in r.overrides]
            print(f"[{i}/{len(runs)}] {r.name}: {r.case} {' '.join(overrides)}", file=sys.stderr)
            sim = Simulation.create(load_config(r.case, overrides), d, overwrite=True, progress=progress)
        summary = sim.run()
        if summary["interrupted"]:
            return {"runs": dirs, "interrupted": True}
    particle_runs = [d for d in dirs if _has_particles(d)]
    for d in particle_runs:
        if not _analysed(d):
            analyze_run(d)
    figures = out / figures
    written, skipped = plot_all(particle_runs or dirs, figures)
    return {"runs": dirs, "figures": figures, "written": written, "skipped": skipped, "interrupted": False}
