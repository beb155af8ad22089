"""docs/api.md is what the docstrings give: the reference cannot drift from the code."""
from pathlib import Path

from turbagg.apidoc import render

API_MD = Path(__file__).resolve().parents[2] / "docs" / "api.md"


def test_the_committed_api_reference_is_current():
    text = render()
    assert "### class `turbagg.Simulation`" in text and "#### `turbagg.Simulation.agglomerates(" in text
    assert "### `turbagg.analysis.estimate(values)" in text
    assert API_MD.read_text() == text, "docs/api.md is stale: python -m turbagg.apidoc > docs/api.md"
