"""A coupled run from Python with a custom diagnostic: the capture rate against Saffman & Turner.

    python examples/collision_rate.py --out runs/collision-example                 # the demo preset
    python examples/collision_rate.py --out /tmp/c --set time.t_end=1 --set coupling.mode=one-way

A callback every fluid step (:meth:`turbagg.Simulation.add_callback`) reads the bonded pairs
(:meth:`Simulation.particles`) and counts the pairs that are new since the step before: the
collisions that ended in adhesion (captures). Rebounds, and pairs that touch and part within one
fluid step, are not counted, so the count is the collision count times the capture efficiency.

Saffman & Turner (1956, J. Fluid Mech. 1, 16–30) give the collision rate per unit volume of equal
spheres of radius a that follow the flow in isotropic turbulence:

    N_c = ½ n² β,   β = (8π/15)^{1/2} (2a)³ / τ_η,   τ_η = (ν/ε)^{1/2},

with n = N/V the number density of the primary particles. The script compares the capture rate
in the first ``--early`` time units (before agglomeration depletes the free particles) with
N_c·V at the run's mean ε over that time. Inertial particles (St_K ≳ 1) collide more often than
tracers, through preferential concentration and their relative velocities (Sundaram & Collins
1997, J. Fluid Mech. 335, 75–109), and a capture efficiency below 1 lowers the count, so the ratio
is a measure of the case, not a check of the code. Writes ``captures.csv`` (t, cumulative
captures, ε) and ``captures.png``: the cumulative captures against the Saffman–Turner line.
"""
from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

import numpy as np

import turbagg
from turbagg.config import parse_overrides


def saffman_turner_rate(n_particles: int, radius: float, volume: float, epsilon: float, nu: float) -> float:
    """Collisions per unit time in ``volume``: ½ n² β V with β = (8π/15)^{1/2} (2a)³ (ε/ν)^{1/2}."""
    n = n_particles / volume
    beta = math.sqrt(8 * math.pi / 15) * (2 * radius) ** 3 * math.sqrt(epsilon / nu)
    return 0.5 * n**2 * beta * volume


class Captures:
    """A callback: the cumulative number of bonded pairs that are new since the previous call."""

    def __init__(self):
        self.seen: set = set()
        self.rows: list[tuple[float, int, float]] = []
        self.total = 0

    def __call__(self, sim) -> None:
        pairs = sim.particles()["contacts"]
        now = {(int(min(i, j)), int(max(i, j))) for i, j in pairs}
        if self.rows:  # the bonds present at the first call are not captures of this run
            self.total += len(now - self.seen)
        self.seen = now
        self.rows.append((sim.t, self.total, sim.fluid_statistics()["epsilon"]))


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="demo")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--early", type=float, default=1.0, help="time units over which the rates are compared")
    args = ap.parse_args(argv)
    values = dict(parse_overrides(args.set))
    sim = turbagg.Simulation.from_case(args.case, set={"output.progress": False, **values}, out=args.out,
                                       overwrite=True)
    captures = Captures()
    sim.add_callback(captures, every=sim.dt)
    sim.run()
    t, total, eps = (np.array(c) for c in zip(*captures.rows))
    p = sim.particles()
    radius = float(np.mean(p["radius"]))
    volume = sim.part("particles").system.state.box ** 3
    early = t <= min(args.early, t[-1]) + 1e-9
    t_e = float(t[early][-1])
    st = saffman_turner_rate(len(p["x"]), radius, volume, float(eps[early].mean()), sim.cfg.fluid.nu)
    measured = float(total[early][-1]) / t_e if t_e > 0 else float("nan")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4))
    ax.plot(t, total, "b-", label=f"captures ({sim.cfg.coupling.mode})")
    ax.plot(t[early], st * t[early], "k--", lw=0.9, label="Saffman–Turner, all particles free")
    ax.set_xlabel("t"), ax.set_ylabel("cumulative captures"), ax.legend(fontsize=8)
    ax.set_title(f"first {t_e:g} time units: {measured:.3g} per unit time, {measured / st:.2f} × Saffman–Turner",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(args.out / "captures.png", dpi=110)
    plt.close(fig)
    with open(args.out / "captures.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t", "captures", "epsilon"])
        w.writerows(captures.rows)
    print(f"captures in the first {t_e:g} time units: {int(total[early][-1])} "
          f"({measured:.4g} per unit time); Saffman-Turner for {len(p['x'])} free particles of radius "
          f"{radius:g}: {st:.4g} per unit time; ratio {measured / st:.3f}")
    print(f"wrote {args.out / 'captures.png'} and {args.out / 'captures.csv'}")
    return {"t": t, "captures": total, "saffman_turner": st, "measured": measured, "sim": sim,
            "bonded_end": len(captures.seen)}


if __name__ == "__main__":
    main()
