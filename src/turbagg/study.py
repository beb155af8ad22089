"""Several runs as one resumable job: run each (skipping finished runs, resuming interrupted
ones from their checkpoints), analyse each, then draw the paper's figures of all together.

Used by ``turbagg demo`` (the demo preset with one-way and two-way coupling); a study is just a
list of :class:`StudyRun` entries.
"""
from __future__ import annotations

import json
import sys
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["StudyRun", "run_study", "DEMO"]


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


def _finished(run_dir: Path) -> bool:
    s = run_dir / "summary.json"
    return s.is_file() and bool(json.loads(s.read_text()).get("finished"))


def run_study(runs: tuple[StudyRun, ...], out: str | Path, *, progress: bool | None = None) -> dict:
    """Run, analyse and plot; returns {"runs": [dirs], "figures": dir, "written": [...],
    "skipped": [...]}. Safe to call again after an interruption: finished runs are kept,
    interrupted ones continue from their checkpoints."""
    from turbagg.config import load_config
    from turbagg.plots import plot_all
    from turbagg.postprocess import analyze_run
    from turbagg.simulation import Simulation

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
            print(f"[{i}/{len(runs)}] {r.name}: {r.case} {' '.join(r.overrides)}", file=sys.stderr)
            sim = Simulation.create(load_config(r.case, list(r.overrides)), d, overwrite=True, progress=progress)
        summary = sim.run()
        if summary["interrupted"]:
            return {"runs": dirs, "interrupted": True}
    for d in dirs:
        analyze_run(d)
    figures = out / "figures"
    written, skipped = plot_all(dirs, figures)
    return {"runs": dirs, "figures": figures, "written": written, "skipped": skipped, "interrupted": False}
