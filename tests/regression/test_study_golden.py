"""A very short run of the reduced-scale study preset reproduces its stored timeseries.

Tolerance: the FFTW plans chosen by FFTW_MEASURE can differ between processes, which changes
results at round-off (~1e-16 relative per transform); over 5 steps that stays far below 1e-9
relative, while any change of the physics or numerics moves these quantities by much more.
Integer counts must match exactly.
"""
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from golden import DATA, KEYS, OVERRIDES, run_short  # noqa: E402


def test_short_study_run_matches_golden(tmp_path):
    stored = json.loads(DATA.read_text())
    assert stored["overrides"] == OVERRIDES, "golden data was made with other overrides: regenerate it"
    got = run_short(tmp_path / "run")
    ref = stored["timeseries"]
    np.testing.assert_array_equal(got["t"], ref["t"])
    for k in KEYS:
        a, b = np.asarray(got[k], float), np.asarray(ref[k], float)
        if k in ("n_contacts", "n_bonded"):
            np.testing.assert_array_equal(a, b, err_msg=k)
        else:
            scale = np.nanmax(np.abs(b)) if np.isfinite(b).any() else 1.0
            np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9 * scale, equal_nan=True, err_msg=k)
