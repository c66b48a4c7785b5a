"""Smoke runs of the benchmark scripts (a few hundred frames), so that they keep working.

The figures themselves come from running the scripts, never from tests.
"""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).parents[1]


def run(*args, timeout=600):
    result = subprocess.run(
        [sys.executable, *args], capture_output=True, text=True, timeout=timeout, cwd=ROOT
    )
    assert result.returncode == 0, result.stderr[-2000:]
    return result.stdout


def test_env_throughput_smoke():
    out = run("benchmarks/env_throughput.py", "--steps", "10", "--repeats", "1")
    assert "make_env (TorchRL)" in out and "steps/s" in out


def test_training_throughput_smoke_with_peers():
    out = run("benchmarks/throughput.py", "--frames", "200", "--rounds", "1")
    for name in ("ours PPO dcrl", "torch-ac PPO", "sb3-contrib RecurrentPPO", "torch-ac A2C"):
        assert name in out
    assert "DCRL / recurrent, PPO (wall time)" in out


def test_suite_smoke_runs_reports_and_skips_finished_runs(tmp_path):
    args = [
        "benchmarks/suite.py",
        "--suite",
        "ablation",
        "--games",
        "MiniGrid-Empty-Random-6x6-v0",
        "--methods",
        "beta1-2,dcrl_state",
        "--seeds",
        "0,1",
        "--frames",
        "512",
        "--out",
        str(tmp_path),
    ]
    out = run(*args)
    assert "| Empty-Random-6x6-v0 |" in out and "(n=2)" in out
    summaries = sorted(tmp_path.glob("ablation/*/*/seed*/summary.json"))
    assert len(summaries) == 4
    stamps = [p.stat().st_mtime_ns for p in summaries]
    # a rerun finds every run finished and only reports, here with a paired comparison
    again = run(*args, "--compare", "beta1-2,dcrl_state")
    assert [p.stat().st_mtime_ns for p in summaries] == stamps
    assert "`dcrl_state` - `beta1-2`, paired by seed" in again and "| **all pairs** | 2 |" in again
    assert (tmp_path / "ablation" / "curves.png").read_bytes()[:4] == b"\x89PNG"


def test_suite_runs_sequentially_without_ray(tmp_path):
    code = (
        "import runpy, sys; sys.modules['ray'] = None; "
        "sys.argv = ['suite.py', '--suite', 'a2c', '--games', 'MiniGrid-Empty-Random-6x6-v0', "
        f"'--methods', 'dcrl_adaptive', '--seeds', '3', '--frames', '256', '--out', '{tmp_path}']; "
        "runpy.run_path('benchmarks/suite.py', run_name='__main__')"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=600, cwd=ROOT
    )
    assert result.returncode == 0, result.stderr[-2000:]
    assert "sequential: no Ray" in result.stderr and "(n=1)" in result.stdout
    summary = tmp_path / "a2c" / "MiniGrid-Empty-Random-6x6-v0" / "dcrl_adaptive" / "seed3"
    config = json.loads((summary / "summary.json").read_text())["config"]
    assert config["beta_schedule"] == "adaptive" and config["seed"] == 3
