"""Head-on collisions of two spheres with the full engine: Tsuji restitution, JKR capture."""
import math

import pytest

from turbagg.particles.material import Material, contact_scales
from turbagg.particles.twobody import head_on

RAD, RHO = 0.02, 10.0
MASS = 4 / 3 * math.pi * RHO * RAD ** 3
YOUNG = 2 * (1 - 0.3 ** 2) * 1e6  # effective modulus 1e6 (physics.md 2.2)
NORMAL_ONLY = dict(sliding="none", rolling="none", twisting="none")


@pytest.mark.parametrize("e", [0.3, 0.5, 0.9])
def test_tsuji_restitution(e):
    mat = Material(young_modulus=YOUNG, restitution=e)
    out = head_on(mat, dict(normal="hertz", damping="tsuji", **NORMAL_ONLY), 0.1)
    assert not out["captured"]
    assert out["restitution"] == pytest.approx(e, abs=0.01)


def test_undamped_hertz_is_elastic():
    mat = Material(young_modulus=YOUNG)
    out = head_on(mat, dict(normal="hertz", damping="none", **NORMAL_ONLY), 0.1)
    assert out["restitution"] == pytest.approx(1.0, abs=1e-4)
    sc = contact_scales(mat, RAD, RAD, MASS, MASS)
    assert out["t_contact"] == pytest.approx(sc.t_hertz(0.1), rel=0.03)


def _vc():
    mat = Material(young_modulus=YOUNG, surface_energy=0.2)
    return mat, contact_scales(mat, RAD, RAD, MASS, MASS).v_capture


def test_jkr_capture_velocity_within_3_percent():
    mat, vc = _vc()
    models = dict(normal="jkr", damping="none", **NORMAL_ONLY)
    below = head_on(mat, models, 0.97 * vc)
    above = head_on(mat, models, 1.03 * vc)
    assert below["captured"]
    assert not above["captured"] and above["restitution"] > 0


@pytest.mark.parametrize("factor", [0.5, 1.5, 4.0])
def test_jkr_e0_slow_collisions_stick(factor):
    mat = Material(young_modulus=YOUNG, surface_energy=0.2, restitution=0.0)
    _, vc = _vc()
    out = head_on(mat, dict(normal="jkr", damping="tsuji", **NORMAL_ONLY), factor * vc)
    assert out["captured"]
