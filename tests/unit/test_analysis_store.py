"""analysis.h5 round trip and the JSON form of a snapshot result."""
import json

import numpy as np

from turbagg.analysis import analyze_snapshot, read_analysis, to_jsonable, write_analysis
from turbagg.analysis.snapshot import SCALAR_KEYS

L = 2 * np.pi


def some_snapshot(rng, n_chains, t):
    xs, cs, off = [], [], 0
    for k in range(n_chains):
        n = 2 + k
        xs.append(0.02 * np.arange(n)[:, None] * [1.0, 0, 0] + [0.3 + 0.3 * k, 1.0, 1.0])
        cs.append(np.c_[np.arange(n - 1), np.arange(1, n)] + off)
        off += n
    x = np.concatenate(xs)
    v = rng.normal(size=x.shape)
    return analyze_snapshot(
        x, 0.01, np.concatenate(cs), L, v=v, u=0.5 * v, strain_rate=np.ones(len(x)), t=t
    )


def test_write_read_roundtrip(tmp_path):
    rng = np.random.default_rng(0)
    results = [some_snapshot(rng, 3, 0.5), some_snapshot(rng, 9, 1.0)]
    p = write_analysis(tmp_path / "analysis.h5", results, attrs={"config": "[coupling]\nmode='one-way'\n"})
    back = read_analysis(p)
    ts = back["timeseries"]
    assert ts["t"].tolist() == [0.5, 1.0] and ts["snapshot"] == ["0", "1"]
    assert ts["n_agglomerates"].tolist() == [3, 9]
    assert np.isnan(ts["d_f"][0]) and "3 agglomerate(s)" in ts["d_f_reason"][0]
    assert ts["d_f"][1] == results[1]["d_f"] and ts["d_f_reason"][1] == ""
    assert ts["penetration"][1] == results[1]["penetration"]
    assert set(SCALAR_KEYS) <= set(ts)
    last = back["snapshots"]["1"]
    assert np.array_equal(last["size_bins"]["count"], results[1]["size_bins"]["count"])
    assert np.array_equal(last["agglomerates"]["n"], results[1]["agglomerates"]["n"])
    assert np.allclose(last["agglomerates"]["mu_slip"], results[1]["agglomerates"]["mu_slip"])
    assert "agglomerates" not in back["snapshots"]["0"]  # table only for the last snapshot by default
    assert back["attrs"]["config"].startswith("[coupling]") and back["last_snapshot"] == "1"
    assert not (tmp_path / "analysis.h5.tmp").exists()


def test_json_form_has_no_nan():
    res = some_snapshot(np.random.default_rng(1), 3, 2.0)
    text = json.dumps(to_jsonable(res), allow_nan=False)
    back = json.loads(text)
    assert back["d_f"] is None and back["agglomerates"]["n"] == [4, 3, 2]
    assert "agglomerate_id" not in back
