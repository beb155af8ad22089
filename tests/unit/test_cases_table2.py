"""The case presets reproduce the paper's Table 2 from their config and Table 1's turbulence."""
import json
import math
import tomllib

import pytest

from turbagg.cli import main
from turbagg.config import ConfigError, cases_dir, list_cases, load_config
from turbagg.run.particles import contact_models, material_from_config
from turbagg.particles.contact.compose import PARAM_FIELDS, build_contact_law

# Dizaji & Marshall, Table 2: r_p/l0, phi_bar, Z, St_K, St_0, Ad_K, Ad_0
TABLE2 = {
    1: (0.0129, 0.000788, 0.00789, 0.860, 0.082, 260, 12.3),
    2: (0.0259, 0.0063, 0.0634, 3.44, 0.328, 260, 12.3),
    3: (0.0389, 0.0213, 0.218, 7.74, 0.738, 260, 12.3),
    4: (0.0516, 0.0504, 0.531, 13.8, 1.31, 260, 12.3),
    5: (0.0129, 0.000788, 0.00789, 0.860, 0.082, 0, 0),
    6: (0.0259, 0.0063, 0.0634, 3.44, 0.328, 0, 0),
    7: (0.0389, 0.0213, 0.218, 7.74, 0.738, 0, 0),
    8: (0.0516, 0.0504, 0.531, 13.8, 1.31, 0, 0),
    9: (0.0259, 0.0063, 0.0634, 3.44, 0.328, 130, 6.16),
    10: (0.0259, 0.0063, 0.0634, 3.44, 0.328, 520, 24.6),
    11: (0.0259, 0.0063, 0.0634, 3.44, 0.328, 1041, 49.3),
    12: (0.0259, 0.0063, 0.0634, 3.44, 0.328, 2081, 98.5),
}
KEYS = ("r_p_over_l0", "phi_bar", "z", "st_k", "st_0", "ad_k", "ad_0")


@pytest.mark.parametrize("case", sorted(TABLE2))
def test_show_matches_table2(case, tmp_path, capsys):
    js = tmp_path / "d.json"
    # init = random: no spin-up checkpoint, so Table 1's turbulence statistics are used
    assert main(["show", f"case{case}", "--set", "fluid.init=random", "--json", str(js)]) == 0
    d = json.loads(js.read_text())["case"]
    assert d["turbulence_source"] == "Table 1 of the paper"
    for key, ref in zip(KEYS, TABLE2[case]):
        # Table 2 is printed to 3 significant figures; 2 % covers that and Table 1's rounding
        assert d[key] == pytest.approx(ref, rel=0.02, abs=1e-12), key


STUDY_CASES = (1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12)


def _show(name, tmp_path):
    js = tmp_path / f"{name}.json"
    assert main(["show", name, "--set", "fluid.init=random", "--json", str(js)]) == 0
    return json.loads(js.read_text())


@pytest.mark.parametrize("case", STUDY_CASES)
def test_study_presets_keep_table2_groups(case, tmp_path, capsys):
    """The reduced-scale presets (docs/reproduction.md) keep phi_bar, Z and Ad_0 of Table 2, and
    the ratio St_K / St_K(case 2) (same reduced fluid, so tau_p ratios), within Table 2's 2 %."""
    d = _show(f"study-case{case}", tmp_path)["case"]
    ref = dict(zip(KEYS, TABLE2[case]))
    for key in ("phi_bar", "z", "ad_0"):
        assert d[key] == pytest.approx(ref[key], rel=0.02, abs=1e-12), key
    d2 = _show("study-case2", tmp_path)["case"]
    assert d["st_k"] / d2["st_k"] == pytest.approx(ref["st_k"] / TABLE2[2][3], rel=0.02)


# The presets without particles (pure turbulence); every other preset must build a contact law.
FLUID_ONLY = ("hit64", "hit128", "study-hit48", "tgv")
PARTICLE_PRESETS = [n for n, _ in list_cases() if n not in FLUID_ONLY]
# docs/config.md, [contact]: the documented value of every key a preset may leave out
CONTACT_DEFAULTS = {"normal": "jkr", "damping": "tsuji", "sliding": "marshall",
                    "rolling": "marshall", "twisting": "marshall", "lever_arm": "contact_point",
                    "jkr_break": "delta_c", "young_modulus": 1.82e6, "poisson": 0.3,
                    "surface_energy": 0.2, "friction": 0.3, "restitution": 0.0,
                    "rolling_angle_crit": 0.01}
# physics.md section 0 (the paper's cases in its units): r_p and gamma; all cases share
# E_eff = 1e6, sigma = 0.3, mu_f = 0.3, theta_crit = 0.01, e = 0 (physics.md 2.2)
PHYSICS_CASES = {1: (0.01, 0.1), 2: (0.02, 0.2), 3: (0.03, 0.3), 4: (0.04, 0.4),
                 5: (0.01, 0.0), 6: (0.02, 0.0), 7: (0.03, 0.0), 8: (0.04, 0.0),
                 9: (0.02, 0.1), 10: (0.02, 0.4), 11: (0.02, 0.8), 12: (0.02, 1.6)}


def _raw(name):
    with open(cases_dir() / f"{name}.toml", "rb") as fh:
        return tomllib.load(fh)


def _tsuji_alpha(e):
    """physics.md 2.2, written out again here."""
    c = (1.2728, -4.2783, 11.087, -22.348, 27.467, -18.022, 4.8218)
    return sum(ck * e ** k for k, ck in enumerate(c))


def test_fluid_only_presets_are_the_ones_without_particles():
    """The exclusion list below is explicit: a preset gaining or losing its [particles] section
    must be moved in or out of it on purpose."""
    for name, _ in list_cases():
        raw = _raw(name)
        cfg = load_config(name, ["fluid.init=random"])
        has = name not in FLUID_ONLY
        assert ("particles" in raw) == has and (cfg.particles is not None) == has, name
        if not has:
            assert "contact" not in raw, name


@pytest.mark.parametrize("name", PARTICLE_PRESETS)
def test_every_preset_builds_its_contact_law(name):
    """The built law carries the preset's TOML (documented defaults for keys it omits): model
    names, effective moduli (1/E = 2(1 - sigma^2)/E_p, 1/G = 2(2 - sigma)/G_p), gamma, mu_f,
    the Tsuji alpha(e) and the break ratio (delta = -delta_c, or max tension at x^(3/2) = 1/2);
    and its compiled kernel gives physics.md's normal force at first touch: -(8/9) F_c with
    F_c = 3 pi gamma R for JKR, (4/3) E R^(1/2) delta^(3/2) for Hertz.

    Tolerances: parameters are the same arithmetic on the same inputs, so 1e-12 relative; the
    kernel is evaluated at delta = 1e-9 r, where JKR's force differs from its delta = 0 value by
    O(delta/delta_c) ~ 1e-6 relative (delta_c ~ 1e-3 r): 1e-5 relative."""
    raw = _raw(name)
    want = {**CONTACT_DEFAULTS, **raw.get("contact", {})}
    cfg = load_config(name, ["fluid.init=random"])
    law = build_contact_law(material_from_config(cfg), jkr_break=cfg.contact.jkr_break,
                            lever_arm=cfg.contact.lever_arm, **contact_models(cfg))
    axes = ("normal", "damping", "sliding", "rolling", "twisting")
    assert law.names == {a: want[a] for a in axes}
    assert (law.jkr_break, law.lever_arm) == (want["jkr_break"], want["lever_arm"])

    assert "el" not in want  # every preset gives E_p and gamma (extend this test otherwise)
    e_p, sigma, gamma = want["young_modulus"], want["poisson"], want["surface_energy"]
    e_eff = e_p / (2 * (1 - sigma ** 2))
    g_eff = e_p / (2 * (1 + sigma)) / (2 * (2 - sigma))
    x_max = 0.5 ** (2 / 3)  # physics.md 2.2: maximum tension at x = a/a0 with x^(3/2) = 1/2
    ratio = {"delta_c": 1.0,
             "max_tension": -(6 ** (1 / 3)) * (2 * x_max ** 2 - 4 / 3 * x_max ** 0.5)}
    p = dict(zip(PARAM_FIELDS, law.params))
    assert p["e_eff"] == pytest.approx(e_eff, rel=1e-12)
    assert p["g_eff"] == pytest.approx(g_eff, rel=1e-12)
    assert p["surface_energy"] == pytest.approx(gamma, rel=1e-12, abs=0)
    assert p["friction"] == want["friction"]
    assert p["rolling_angle_crit"] == want["rolling_angle_crit"]
    assert p["alpha"] == pytest.approx(_tsuji_alpha(want["restitution"]), rel=1e-12)
    assert p["break_ratio"] == pytest.approx(ratio[want["jkr_break"]], abs=1e-4)
    assert law.adhesive == (gamma > 0)

    r = raw["particles"]["radius"]
    r_eff, m = r / 2, 4 / 3 * math.pi * raw["particles"]["density"] * r ** 3
    delta = 1e-9 * r
    zero = (0.0, 0.0, 0.0)
    f, _, _, hist = law.pair((2 * r - delta, 0.0, 0.0), zero, zero, zero, zero, r, r, m, m,
                             law.params, (0.0,) * 9, 0.0)
    if gamma > 0:  # attraction towards j (+x): the force on i is +(8/9) F_c
        expect = 8 / 9 * 3 * math.pi * gamma * r_eff
    else:
        expect = -4 / 3 * e_eff * math.sqrt(r_eff) * delta ** 1.5
    assert f[0] == pytest.approx(expect, rel=1e-5) and f[1:] == (0.0, 0.0)
    assert hist[8] == 1.0  # bonded from the first touch


@pytest.mark.parametrize("case", sorted(PHYSICS_CASES))
def test_paper_presets_have_table2_materials(case):
    """The paper's presets against physics.md's Table 2 reconstruction: r_p and gamma per case,
    E_eff = 1e6 (to the 1e-12 of E_p = 1.82e6 / 1.82), sigma = mu_f = 0.3, theta_crit = 0.01,
    e = 0; adhesive cases JKR with rolling resistance, cases 5-8 Hertz without."""
    r_p, gamma = PHYSICS_CASES[case]
    cfg = load_config(f"case{case}", ["fluid.init=random"])
    law = build_contact_law(material_from_config(cfg), jkr_break=cfg.contact.jkr_break,
                            lever_arm=cfg.contact.lever_arm, **contact_models(cfg))
    assert cfg.particles.radius == r_p and cfg.particles.density == 10.0
    p = dict(zip(PARAM_FIELDS, law.params))
    assert p["surface_energy"] == gamma
    assert p["e_eff"] == pytest.approx(1e6, rel=1e-12)
    assert (law.material.poisson, p["friction"], p["rolling_angle_crit"]) == (0.3, 0.3, 0.01)
    assert law.material.restitution == 0.0
    expect = (dict(normal="jkr", rolling="marshall") if gamma > 0
              else dict(normal="hertz", rolling="none"))
    assert law.names == dict(damping="tsuji", sliding="marshall", twisting="marshall", **expect)


@pytest.mark.parametrize("contact, field", [
    ({"normal": "jkr", "surface_energy": 0.0}, "normal = 'jkr' needs surface_energy > 0"),
    ({"normal": "hertz", "rolling": "none", "surface_energy": 0.1}, "normal = 'hertz' has no adhesion"),
    ({"normal": "hertz", "surface_energy": 0.0}, "rolling = 'marshall'"),
])
def test_contact_models_must_match_adhesion(contact, field):
    with pytest.raises(ConfigError, match=field):
        load_config("study-case2", [f"contact.{k}={v!r}" if isinstance(v, str) else f"contact.{k}={v}"
                                    for k, v in contact.items()])
