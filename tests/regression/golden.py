"""Golden timeseries of a very short version of the reduced-scale study preset.

The regression test compares against ``data/study_case2_short.json``; regenerate it only on
purpose, after a change that is meant to alter the numbers, with

    python tests/regression/golden.py

and say why in the commit message.
"""
from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

DATA = Path(__file__).parent / "data" / "study_case2_short.json"
#: study-case2 from a random field (no spin-up), 5 fluid steps, one FFT thread.
OVERRIDES = ["fluid.init=random", "fluid.spinup=0", "fluid.threads=1", "time.t_end=0.05",
             "output.interval=0.01", "output.snapshot_interval=0.05", "output.progress=false"]
#: Quantities compared (scalars per sample; momenta as 3-vectors).
KEYS = ("q", "epsilon", "cfl", "kinetic_energy", "n_contacts", "n_bonded", "drag_dissipation",
        "power_to_particles", "v_rel", "momentum_fluid", "momentum_particles")


def run_short(out: Path) -> dict:
    from turbagg.cli import main
    from turbagg.io.h5 import read_timeseries

    code = main(["run", "study-case2", "--out", str(out), "--quiet"] + [a for o in OVERRIDES for a in ("--set", o)])
    if code != 0:
        raise RuntimeError(f"short study run failed with exit status {code}")
    ts = read_timeseries(out / "run.h5")
    return {"t": ts["t"].tolist(), **{k: ts[k].tolist() for k in KEYS}}


if __name__ == "__main__":
    with tempfile.TemporaryDirectory() as tmp:
        data = run_short(Path(tmp) / "run")
    DATA.parent.mkdir(parents=True, exist_ok=True)
    DATA.write_text(json.dumps({"overrides": OVERRIDES, "timeseries": data}, indent=1) + "\n")
    print(f"wrote {DATA}", file=sys.stderr)
