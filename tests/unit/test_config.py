"""Config validation: every kind of invalid input names its field; overrides; round trip."""
import tomllib
from pathlib import Path

import pytest

from turbagg.config import (
    ConfigError,
    config_reference_markdown,
    list_cases,
    load_config,
    parse_overrides,
    to_toml,
    validate_config,
)

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(
    "override, field, words",
    [
        ("fluid.nn=3", "fluid.nn", "unknown key"),
        ("fluid.n='big'", "fluid.n", "integer"),
        ("fluid.nu=-0.001", "fluid.nu", "greater than 0"),
        ("fluid.n=127", "fluid.n", "even"),
        ("fluid.dt=0", "fluid.dt", "greater than 0"),
        ("fluid.dt=-1e-3", "fluid.dt", "greater than 0"),
        ("forcing.power=-1", "forcing.power", "greater than or equal to 0"),
        ("fluid.dealias='1/2'", "fluid.dealias", "2/3"),
        ("bogus.key=1", "bogus", "unknown key"),
    ],
)
def test_invalid_field_is_named(override, field, words):
    with pytest.raises(ConfigError) as exc:
        load_config("hit64", [override])
    msg = str(exc.value)
    line = next(line for line in msg.splitlines() if line.strip().startswith(field + ":"))
    assert words in line


def test_all_errors_in_one_message():
    with pytest.raises(ConfigError) as exc:
        load_config("hit64", ["fluid.nu=-1", "fluid.n=9", "time.t_end=0", "output.nope=1"])
    msg = str(exc.value)
    for field in ("fluid.nu", "fluid.n", "time.t_end", "output.nope"):
        assert f"  {field}:" in msg
    assert "4 problem" in msg


def test_override_types():
    ov = dict(parse_overrides(["fluid.nu=0.002", "fluid.init=abc", "output.progress=false", "fluid.n=32"]))
    assert ov == {"fluid.nu": 0.002, "fluid.init": "abc", "output.progress": False, "fluid.n": 32}
    cfg = load_config("hit64", ["fluid.nu=0.002", "fluid.n=32"])
    assert cfg.fluid.nu == 0.002 and cfg.fluid.n == 32
    with pytest.raises(ConfigError, match="expected dotted.key=value"):
        parse_overrides(["fluid.nu"])


@pytest.mark.parametrize("name", [n for n, _ in list_cases()])
def test_presets_valid_and_round_trip(name):
    cfg = load_config(name)
    assert cfg.description
    again = validate_config(tomllib.loads(to_toml(cfg)))
    assert again == cfg


def test_table1_preset():
    cfg = load_config("hit128")
    assert (cfg.fluid.n, cfg.fluid.nu, cfg.fluid.dt, cfg.forcing.k_f, cfg.forcing.power) == (128, 0.001, 0.005, 5.0, 0.015)


def test_unknown_case_lists_presets():
    with pytest.raises(ConfigError, match="hit128"):
        load_config("no-such-case")


def test_docs_config_is_current():
    """docs/config.md embeds the generated field table; regenerate with
    `python -m turbagg.config_docs` when a field changes."""
    text = (ROOT / "docs" / "config.md").read_text()
    assert config_reference_markdown() in text
