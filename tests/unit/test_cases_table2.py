"""The case presets reproduce the paper's Table 2 from their config and Table 1's turbulence."""
import json

import pytest

from turbagg.cli import main
from turbagg.config import ConfigError, list_cases, load_config
from turbagg.dem_part import contact_models, material_from_config
from turbagg.particles.contact.compose import build_contact_law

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


@pytest.mark.parametrize("name", [n for n, _ in list_cases()])
def test_every_preset_builds_its_contact_law(name):
    """Config validation and the contact-law builder agree for every shipped preset (a preset
    without adhesion must use normal = 'hertz' and rolling = 'none')."""
    cfg = load_config(name, ["fluid.init=random"])
    if cfg.particles is None:
        return
    law = build_contact_law(material_from_config(cfg), jkr_break=cfg.contact.jkr_break,
                            lever_arm=cfg.contact.lever_arm, **contact_models(cfg))
    assert law is not None


@pytest.mark.parametrize("contact, field", [
    ({"normal": "jkr", "surface_energy": 0.0}, "normal = 'jkr' needs surface_energy > 0"),
    ({"normal": "hertz", "rolling": "none", "surface_energy": 0.1}, "normal = 'hertz' has no adhesion"),
    ({"normal": "hertz", "surface_energy": 0.0}, "rolling = 'marshall'"),
])
def test_contact_models_must_match_adhesion(contact, field):
    with pytest.raises(ConfigError, match=field):
        load_config("study-case2", [f"contact.{k}={v!r}" if isinstance(v, str) else f"contact.{k}={v}"
                                    for k, v in contact.items()])
