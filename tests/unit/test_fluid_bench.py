"""The fluid benchmark returns the documented keys with sane values (tiny size)."""
import pytest

from turbagg.bench.fluid import bench_fft_backends, bench_fluid


def test_bench_fluid_keys():
    r = bench_fluid(n=16, repeats=3, threads=1)
    for key in ("step_s", "fft_floor_s", "ratio", "peak_rss_mb", "n", "dtype", "threads",
                "backend", "fft_step_s", "ratio_step_ffts", "fft_floor_internal_s"):
        assert key in r
    assert r["n"] == 16 and r["dtype"] == "float64" and r["threads"] == 1
    assert r["backend"] == "pyfftw"
    assert 0 < r["fft_floor_s"] and 0 < r["step_s"]
    assert r["ratio"] == pytest.approx(r["step_s"] / r["fft_floor_s"])
    assert r["peak_rss_mb"] > 10


def test_bench_fft_backends_lists_all():
    r = bench_fft_backends(n=8, repeats=2, threads=1)
    assert set(r) == {"pyfftw", "scipy", "numpy"}
    assert all(v["forward_s"] > 0 and v["backward_s"] > 0 for v in r.values())
