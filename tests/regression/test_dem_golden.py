"""A short adhesive DEM collision run (contacts form, break and roll) reproduces its stored
end state: per-pair forces and torques, the contact history, positions and velocities.

Tolerance. The pair loops write only their own rows and the per-particle sums run in a fixed
order, so the run is bit-identical for any thread count (checked: 1 and 2 threads agree bit for
bit). What can differ between machines is the last bit of single operations: the contact
kernels allow fused multiply-add (numba fastmath "contract"), so a CPU without FMA, another LLVM
or another libm (cbrt, sqrt) rounds differently. The collision amplifies such differences: the
run on the same machine with FMA-free code (NUMBA_CPU_NAME=generic), or with the initial x and
v perturbed by 1e-16 relative, ends at most 7e-12 of each array's largest value away (forces,
torques, history columns; positions 5e-15). A change of the physics is far larger: friction,
theta_crit or gamma changed by 1e-6 relative moves the forces, torques and springs by 2e-7 to
3e-6 of their scale. So each array is compared with an absolute tolerance of 1e-9 of its
largest stored value (per history column): over 100x above the round-off seen, 200x below the
effect of a 1e-6 change of a material constant. Pair keys, bonded flags, box images and bond
events are integers and must match exactly (a round-off difference that moved a bond's
breaking across a sampling point would show here; none did in the runs above).
"""
import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from golden_dem import DATA, RADIUS, SETTINGS, run  # noqa: E402

RTOL_SCALE = 1e-9  # of each array's (column's) largest stored magnitude, see the docstring
XI_R_CRIT = SETTINGS["material"]["rolling_angle_crit"] * RADIUS / 2  # theta_crit R_eff


@pytest.fixture(scope="module")
def stored():
    data = json.loads(DATA.read_text())
    assert data["settings"] == SETTINGS, "golden data was made with other settings: regenerate it"
    return data["run"]


@pytest.fixture(scope="module")
def fresh():
    return run()


def test_golden_run_forms_breaks_and_rolls(stored):
    """The stored run exercises what it guards: bonds form after the start and bonds break
    (pairs of two agglomerates and single particles), rolling springs load up to the rolling
    limit xi_crit = theta_crit R_eff (and never beyond it, physics.md 2.2), sliding and
    twisting springs load, and bonds remain at the end."""
    s = stored["series"]
    assert stored["n_steps"] == SETTINGS["chunk"] * SETTINGS["n_chunks"]
    assert stored["n_bonded_initial"] == 15  # 12 bonds of the cube, 3 of the chain
    assert len(stored["pairs_formed"]) >= 5 and s["n_formed"][-1] >= 5
    assert len(stored["pairs_broken"]) >= 3 and s["n_broken"][-1] >= 3
    assert s["n_bonded"][-1] == stored["n_bonded_initial"] + s["n_formed"][-1] - s["n_broken"][-1]
    hist = np.asarray(stored["hist"])
    assert np.count_nonzero(hist[:, 8]) == s["n_bonded"][-1]
    assert max(s["max_xi_r"]) > 0.5 * XI_R_CRIT
    assert max(s["max_xi_r"]) <= XI_R_CRIT * (1 + 1e-12)
    assert max(s["max_xi_s"]) > 0 and max(s["max_xi_t"]) > 0
    assert np.linalg.norm(hist[:, 3:6], axis=1).max() > 0.1 * XI_R_CRIT  # still rolling at the end


def _close(got, ref, name):
    got, ref = np.asarray(got, float), np.asarray(ref, float)
    assert got.shape == ref.shape, name
    if name == "hist":  # columns of different units and sizes: one scale each
        for c in range(ref.shape[1]):
            _close(got[:, c], ref[:, c], f"hist column {c}")
        return
    atol = RTOL_SCALE * float(np.abs(ref).max(initial=0.0))
    np.testing.assert_allclose(got, ref, rtol=0, atol=atol, err_msg=name)


def test_dem_run_matches_golden(stored, fresh):
    """End state, per-pair results and history of a fresh run against the stored ones."""
    assert fresh["n_steps"] == stored["n_steps"] and fresh["t"] == pytest.approx(stored["t"])
    assert fresh["pair_keys"] == stored["pair_keys"]
    assert fresh["pairs_formed"] == stored["pairs_formed"]
    assert fresh["pairs_broken"] == stored["pairs_broken"]
    for k in ("n_bonded", "n_formed", "n_broken"):
        assert fresh["series"][k] == stored["series"][k], k
    np.testing.assert_array_equal(fresh["image"], stored["image"])
    np.testing.assert_array_equal(np.asarray(fresh["hist"])[:, 8], np.asarray(stored["hist"])[:, 8])
    for k in ("x", "v", "omega", "f_pair", "ti_pair", "tj_pair", "hist"):
        _close(fresh[k], stored[k], k)
    for k in ("max_xi_s", "max_xi_r", "max_xi_t", "e_kin"):
        _close(fresh["series"][k], stored["series"][k], k)
