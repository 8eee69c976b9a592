"""The benchmark scripts still run: each one's ``--quick`` smoke run exits 0 and prints its
table (the numbers themselves are measured by hand, never asserted here)."""

import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.mark.slow  # 15–50 s each: a benchmark's smallest shapes, compiled
@pytest.mark.parametrize(
    "script, shows",
    [
        ("bench_core.py", "pairs/s JAX f32"),
        ("bench_likelihood.py", "JAX f32 pairs/s"),
        ("bench_map.py", "build: cells"),
        ("bench_costmap.py", "costmap 4 cm"),
        ("bench_cells.py", "centroids, cells"),
        ("bench_query_calls.py", "map_trajectory_values"),
    ],
)
def test_a_benchmark_runs_quick(script, shows):
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    out = subprocess.run(
        [sys.executable, os.path.join(ROOT, "benchmarks", script), "--quick"],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    assert shows in out.stdout, out.stdout[-2000:]
