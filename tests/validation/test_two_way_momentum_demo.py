"""The two-way momentum identity in a production-like run: the shipped ``demo`` preset (8,000
adhesive particles agglomerating in 32^3 forced turbulence, two-way), 150 fluid steps after a
short spin-up, by which time about 1,700 bonds have formed.

The forcing excludes k = 0, so fluid plus particle momentum is constant.  With the exact
hand-over it is conserved to round-off (measured: 3e-16 of the momentum scale sum m |v|); the
bound 1e-12 leaves room for the growth of round-off over longer runs.  The scheme before the
fix, in which a sub-stepped particle catches up with the held position of a free neighbour
moving ahead of it in the same flow and the pair law pushes it off that frozen obstacle,
drifts by 3e-5 within these steps (the control below: it shows the case exercises the path).
"""

import numpy as np
import pytest

from turbagg.config import load_config
from turbagg.coupling.momentum import fluid_momentum
from turbagg.run.simulation import Simulation

pytestmark = pytest.mark.slow

STEPS = 150
SETTINGS = ["fluid.spinup=2"]


def _drift(handover):
    sim = Simulation(load_config("demo", SETTINGS), "unused", progress=False)
    st = sim.part("coupling").stepper
    st.handover = handover
    fs, ps = sim.part("fluid").state, st.dem.state

    def momentum():
        return fluid_momentum(fs.u_hat, st.rho_f) + (ps.mass[:, None] * ps.v).sum(axis=0)

    scale = float((ps.mass * np.linalg.norm(ps.v, axis=1)).sum())
    p0 = momentum()
    frozen = 0
    for _ in range(STEPS):
        frozen += st.step(fs)["frozen_contacts"]
    return float(np.abs(momentum() - p0).max()) / scale, frozen, st.dem.n_bonded()


def test_demo_run_conserves_two_way_momentum():
    drift, _, bonded = _drift("join")
    assert bonded > 1000  # the run agglomerates
    assert drift < 1e-12, drift


def test_demo_run_drifts_with_the_scheme_before_the_fix():
    drift, frozen, _ = _drift("count")
    assert frozen > 0
    assert drift > 1e-7, drift
