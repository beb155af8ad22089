"""The contact-model tables are the one source of the config's choices, of the allowed
combinations and of the history row layout."""
import itertools

import pytest

from turbagg.config import ConfigError, ContactConfig, load_config
from turbagg.particles.contact import compose
from turbagg.particles.contact.normal import BREAK_RATIOS
from turbagg.particles.material import Material


def _choices(key):
    return ContactConfig.model_fields[key].annotation.__args__


def test_config_choices_are_the_table_keys():
    for axis, table in compose.FAMILIES.items():
        assert _choices(axis) == tuple(table), axis
    assert _choices("lever_arm") == compose.LEVER_ARMS
    assert _choices("jkr_break") == tuple(BREAK_RATIOS)


COMBOS = list(itertools.product(*(sorted(t) for t in compose.FAMILIES.values())))


@pytest.mark.parametrize("gamma", [0.0, 0.2])
def test_config_accepts_exactly_the_laws_compose_builds(gamma):
    """Over every combination of models and an adhesive and a non-adhesive material, the config
    refuses a [contact] section exactly when build_contact_law refuses the law."""
    accepted = refused = 0
    for combo in COMBOS:
        names = dict(zip(compose.FAMILIES, combo))
        try:
            compose.build_contact_law(Material(young_modulus=1e6, surface_energy=gamma), **names)
            builds = True
        except ValueError:
            builds = False
        try:
            ContactConfig(**names, young_modulus=1e6, surface_energy=gamma)
            valid = True
        except ValueError:
            valid = False
        assert valid == builds, names
        accepted += builds
        refused += not builds
    assert accepted and refused  # both sides of the rules are exercised


def test_config_names_the_field_and_the_rule():
    with pytest.raises(ConfigError, match=r"contact.*rolling = 'marshall' \(rolling resistance"):
        load_config("study-case2", ["contact.normal='hertz'", "contact.surface_energy=0.0"])


def test_history_row_is_the_axes_slots():
    slots = []
    for axis in ("sliding", "rolling", "twisting", "damping", "normal"):
        slots += getattr(compose, axis).HISTORY
    assert compose.HIST_FIELDS == tuple(slots) and compose.HIST_SIZE == 9
    named = {compose.H_XI_S: "xi_s_x", compose.H_XI_S_Y: "xi_s_y", compose.H_XI_S_Z: "xi_s_z",
             compose.H_XI_R: "xi_r_x", compose.H_XI_R_Y: "xi_r_y", compose.H_XI_R_Z: "xi_r_z",
             compose.H_XI_T: "xi_t", compose.H_A: "a", compose.H_BONDED: "bonded"}
    assert [compose.HIST_FIELDS[i] for i in sorted(named)] == [named[i] for i in sorted(named)]
    assert sorted(named) == list(range(compose.HIST_SIZE))


def test_models_read_only_declared_parameters():
    for axis, table in compose.FAMILIES.items():
        for name, model in table.items():
            assert set(model.params) <= set(compose.PARAM_FIELDS), (axis, name)
