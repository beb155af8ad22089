"""turbagg.plots: the paper's figures, drawn from run output files only (never a solver).

``plot_all(run_dirs, out_dir)`` draws every figure the runs' data allow and names the others.
"""
from __future__ import annotations

from pathlib import Path

from .figures import DRAW, FIGURES, Skipped, artist_gid
from .load import RunRecord, last_result, load_run, load_snapshot, series


def plot_all(run_dirs, out_dir) -> tuple[list[Path], list[tuple[str, str]]]:
    """Draw Figures 1–10 for the runs in ``run_dirs`` (each a directory with run.h5 and optionally
    analysis.h5) into ``out_dir`` as figNN.png + figNN.csv.

    Returns (written PNG paths, [(figure, reason)] for the figures skipped for lack of data).
    """
    runs = [load_run(d) for d in run_dirs]
    if not runs:
        raise ValueError("plot_all needs at least one run directory")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written, skipped = [], []
    for name, fn in FIGURES.items():
        res = fn(runs, out_dir)
        if isinstance(res, Skipped):
            skipped.append((res.figure, res.reason))
        else:
            written.append(Path(res))
    return written, skipped


__all__ = ["DRAW", "FIGURES", "RunRecord", "Skipped", "artist_gid", "last_result", "load_run", "load_snapshot",
           "plot_all", "series"]
