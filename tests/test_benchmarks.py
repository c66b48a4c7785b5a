"""Smoke runs of the benchmark scripts (a few hundred frames), so that they keep working.

The figures themselves come from running the scripts, never from tests.
"""

import dataclasses
import importlib.util
import json
import math
import runpy
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from torchrl_dcrl.training import TrainConfig
from torchrl_dcrl.training.summary import machine

ROOT = Path(__file__).parents[1]


def run(*args, timeout=600):
    result = subprocess.run(
        [sys.executable, *args], capture_output=True, text=True, timeout=timeout, cwd=ROOT
    )
    assert result.returncode == 0, result.stderr[-2000:]
    return result.stdout


def benchmark(name: str):
    """The module ``benchmarks/<name>.py``, imported as the scripts import each other."""
    if str(ROOT / "benchmarks") not in sys.path:
        sys.path.insert(0, str(ROOT / "benchmarks"))
    return importlib.import_module(name)


def benchmark_script(name: str) -> dict:
    """The globals of ``benchmarks/<name>.py``, run as a module that can import ``suite``."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        return runpy.run_path(str(ROOT / "benchmarks" / f"{name}.py"))
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))


def tables(printed: str) -> list[str]:
    """The markdown table rows of a suite's console output."""
    return [line for line in printed.splitlines() if line.startswith("|")]


def test_env_throughput_smoke():
    out = run("benchmarks/env_throughput.py", "--steps", "10", "--repeats", "1")
    assert "make_env (TorchRL)" in out and "steps/s" in out


@pytest.mark.slow  # about 140 s (three libraries' PPO and A2C start up): `pytest -m slow`
def test_training_throughput_smoke_with_peers():
    out = run("benchmarks/throughput.py", "--frames", "200", "--rounds", "1")
    for name in ("ours PPO dcrl", "torch-ac PPO", "sb3-contrib RecurrentPPO", "torch-ac A2C"):
        assert name in out
    assert "DCRL / recurrent, PPO (wall time)" in out


@pytest.mark.skipif(
    importlib.util.find_spec("miniworld") is None, reason="MiniWorld is not installed"
)
def test_miniworld_views_draws_each_suite_task_at_both_sizes(tmp_path):
    out = tmp_path / "views.png"
    assert run("benchmarks/miniworld_views.py", "--out", str(out)).strip() == f"wrote {out}"
    from PIL import Image

    width, height = Image.open(out).size  # 4 panels across, one row per task
    assert width > height > 0


@pytest.mark.xdist_group("ray")  # its suite starts a local Ray cluster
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
        "--eval-episodes",
        "3",
        "--out",
        str(tmp_path),
        "--records",
        str(tmp_path / "records"),
    ]
    out = run(*args)
    assert "| Empty-Random-6x6-v0 |" in out and "(n=2)" in out and "kept 4 new runs" in out
    speed = out[out.index("learning speed") :].splitlines()
    assert next(x for x in speed if x.startswith("| Empty-Random-6x6-v0 |")).count("+-") == 2
    summaries = sorted(tmp_path.glob("ablation/*/*/seed*/summary.json"))
    assert len(summaries) == 4
    for path in summaries:  # the evaluation the flag asked for, the suite's budget otherwise
        summary = json.loads(path.read_text())
        assert summary["episodes"] == 3 and summary["config"]["eval_episodes"] == 3
        assert summary["config"]["total_frames"] == 512
        assert summary["machine"] == machine()  # which processor's returns these are
    # the suite's own evaluation (100 episodes) over these runs would read them, not rerun them
    mixed = subprocess.run([sys.executable, *[a for a in args if a not in ("--eval-episodes", "3")],
                            "--report-only"], capture_output=True, text=True, cwd=ROOT)  # fmt: skip
    assert mixed.returncode == 2 and "4 finished runs" in mixed.stderr
    assert "run otherwise than this suite asks" in mixed.stderr
    assert "--eval-episodes 3 (asked 100)" in mixed.stderr
    stamps = [p.stat().st_mtime_ns for p in summaries]
    # a rerun finds every run finished and only reports, here with a paired comparison
    again = run(*args, "--compare", "beta1-2,dcrl_state")
    assert [p.stat().st_mtime_ns for p in summaries] == stamps
    assert "`dcrl_state` - `beta1-2`, paired by seed" in again and "| **all pairs** | 2 |" in again
    assert (tmp_path / "ablation" / "curves.png").read_bytes()[:4] == b"\x89PNG"
    # the records alone (summaries and curves, no checkpoints) remake the same tables
    records = sorted(p.relative_to(tmp_path / "records") for p in
                     (tmp_path / "records").rglob("*") if p.is_file())  # fmt: skip
    assert {p.parents[3] for p in records if p.name == "episode_return.csv"} == {
        p.parent for p in records if p.name == "summary.json"
    } and len({p.parent for p in records if p.name == "summary.json"}) == 4
    assert not any(p.suffix in (".pt", ".png") for p in records)
    inside_before = run("benchmarks/inside.py", str(tmp_path / "ablation")).splitlines()[1:]
    shutil.rmtree(tmp_path / "ablation")
    remade = run(*args, "--report-only")
    assert "restored 4 finished runs" in remade and "kept" not in remade
    assert tables(remade) == tables(out)
    # ... and what benchmarks/inside.py reads: it sees the same inside the restored runs
    inside = run("benchmarks/inside.py", str(tmp_path / "ablation")).splitlines()[1:]
    assert inside == inside_before and "| entropy | grad actor | sat actor |" in inside[1]
    # --doc writes the tables between the suite's markers, keeps the rest, copies the curves
    doc = tmp_path / "docs" / "results.md"
    doc.parent.mkdir()
    doc.write_text("# Results\n<!-- suite:ablation -->\nstale\n<!-- /suite:ablation -->\nend\n")
    run(*args, "--report-only", "--doc", str(doc))
    text = doc.read_text()
    assert text.startswith("# Results\n<!-- suite:ablation -->\n**training return (last 100")
    assert "stale" not in text and text.endswith("<!-- /suite:ablation -->\nend\n")
    assert "| Empty-Random-6x6-v0 |" in text and "### Suite" not in text
    assert (doc.parent / "ablation_curves.png").read_bytes()[:4] == b"\x89PNG"
    assert (doc.parent / "ablation_profiles.png").read_bytes()[:4] == b"\x89PNG"


def test_a_suite_finds_the_runs_of_its_cells_run_otherwise_than_it_asks(tmp_path):
    # the suite's own settings (its defaults, budget, view and --eval-episodes) are what its
    # finished runs are checked against, --report-only included
    suite = benchmark("suite")
    runs = benchmark("suites").runs_of("a2c", ["MiniGrid-DoorKey-5x5-v0"], ["dcrl", "uaac"],
                                       [0, 1], 100_000, 3)  # fmt: skip
    base = suite.suite_base("a2c", 100_000, 3)
    assert base["total_frames"] == 100_000 and "eval_episodes" not in base  # TrainConfig's 100
    # the suites train the paper's layout, as their records were run, whatever the default
    assert runs[0].config(base, tmp_path).trunks == "separate"
    assert runs[0].config({**base, "trunks": "auto"}, tmp_path).trunks == "critics"
    for run, episodes in zip(runs, (100, 3, None), strict=False):  # the last: no summary
        if episodes is not None:
            config = {**run.config(base, tmp_path).to_dict(), "eval_episodes": episodes}
            (tmp_path / run.name).mkdir(parents=True)
            (tmp_path / run.name / "summary.json").write_text(json.dumps({"config": config}))
    assert suite.finished_otherwise(runs, base, tmp_path) == [
        f"{runs[1].name}: --eval-episodes 3 (asked 100)"
    ]
    smoke = suite.suite_base("a2c", 100_000, 3, eval_episodes=3)
    assert suite.finished_otherwise(runs, smoke, tmp_path) == [
        f"{runs[0].name}: --eval-episodes 100 (asked 3)"
    ]
    assert suite.finished_otherwise(runs, suite.suite_base("a2c", 200_000, 3), tmp_path) == [
        f"{runs[0].name}: --total-frames 100000 (asked 200000)",
        f"{runs[1].name}: --total-frames 100000 (asked 200000)",
    ]


def test_suite_runs_sequentially_without_ray(tmp_path):
    code = (
        "import runpy, sys; sys.modules['ray'] = None; sys.path.insert(0, 'benchmarks'); "
        "sys.argv = ['suite.py', '--suite', 'a2c', '--games', 'MiniGrid-Empty-Random-6x6-v0', "
        f"'--methods', 'dcrl_adaptive', '--seeds', '3', '--frames', '256', '--eval-episodes', '2', "
        f"'--out', '{tmp_path}']; "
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
    assert config["eval_episodes"] == 2 and config["total_frames"] == 256


def test_suite_keeps_each_runs_record_as_it_finishes_not_only_at_the_end(tmp_path, monkeypatch):
    # a machine lost with its run directories loses no finished run: the record of each run is
    # copied when that run ends, while the sweep goes on
    suite = benchmark("suite")
    game, out, records = "MiniGrid-DoorKey-5x5-v0", tmp_path / "runs", tmp_path / "records"
    seen = []

    def fake_sweep(runs, base, out_dir, *, on_finished, num_cpus, **_):
        assert num_cpus == 1
        for run in runs:
            _write_summary((out_dir / run.name).parent, run.seed, 0.5, 0.5)
            on_finished()
            seen.append(sorted(p.parent.name for p in records.rglob("summary.json")))
        return []

    monkeypatch.setattr(suite, "run_sweep", fake_sweep)
    suite.run_all("a2c", [game], ["dcrl"], [0, 1], 100_000, out, 3, 1, 1, records)
    assert seen == [["seed0"], ["seed0", "seed1"]]


def _write_summary(
    cell: Path, seed: int, train: float, evaluate: float, fps: float | None = None
) -> None:
    (cell / f"seed{seed}").mkdir(parents=True, exist_ok=True)
    summary = {"train_return": train, "eval_return": evaluate, "config": {"seed": seed}}
    if fps is not None:
        summary["fps"] = fps
    (cell / f"seed{seed}" / "summary.json").write_text(json.dumps(summary))


def test_suite_reads_shared_cells_from_the_other_suite_only_at_its_budget(tmp_path):
    game = "MiniGrid-DoorKey-5x5-v0"
    # the A2C suite's dcrl runs (beta 1/2, 1e5 frames, view 3) are the ablation's beta1-2 cell
    for seed, (train, ev) in enumerate([(0.5, 0.4), (0.7, 0.6)]):
        _write_summary(tmp_path / "a2c" / game / "dcrl", seed, train, ev)
    _write_summary(tmp_path / "ablation" / game / "beta1-3", 0, 0.1, 0.2)
    common = ["--suite", "ablation", "--games", game, "--report-only", "--out", str(tmp_path)]
    out = run("benchmarks/suite.py", *common, "--methods", "beta1-3,beta1-2")
    row = next(line for line in out.splitlines() if line.startswith("| DoorKey-5x5-v0 |"))
    assert row.split(" | ")[1:] == [
        "0.10 / 0.20 (n=1)",  # one seed: no standard error
        "0.60 +- 0.10 / 0.50 +- 0.10 (n=2) |",
    ]
    assert "`beta1-2` = `a2c/dcrl`" in out
    reach = out[out.index("first reaches 0.8") :].splitlines()
    row = next(line for line in reach if line.startswith("| DoorKey-5x5-v0 |"))
    assert row == "| DoorKey-5x5-v0 | 0: no log | 0: no log, 1: no log |"  # no metrics written
    # at another budget the cell is the ablation's own (nothing there yet)
    other = run("benchmarks/suite.py", *common, "--methods", "beta1-2", "--frames", "512")
    assert "- / - (n=0)" in other and "a2c/dcrl" not in other


def test_suite_reports_only_the_seeds_it_is_given(tmp_path):
    game = "MiniGrid-DoorKey-5x5-v0"
    for seed, train in enumerate([0.2, 0.4, 0.9]):  # seed 2 ran for another report only
        _write_summary(tmp_path / "a2c" / game / "dcrl", seed, train, train)
    common = ["--suite", "a2c", "--games", game, "--methods", "dcrl", "--report-only"]
    for seeds, expected in (
        ("0,1", "0.30 +- 0.10 / 0.30 +- 0.10 (n=2)"),
        ("2", "0.90 / 0.90 (n=1)"),
    ):
        out = run("benchmarks/suite.py", *common, "--out", str(tmp_path), "--seeds", seeds)
        row = next(line for line in out.splitlines() if line.startswith("| DoorKey-5x5-v0 |"))
        assert row.split(" | ")[1].rstrip(" |") == expected, (seeds, row)


def test_suite_names_shared_runs_after_the_suite_they_run_in():
    suite = vars(benchmark("suites"))
    g = "MiniGrid-DoorKey-5x5-v0"
    runs = suite["runs_of"]("ablation", [g], ["beta1-3", "orc_critic_only"], [4], 100_000, 3)
    assert [r.name for r in runs] == [f"ablation/{g}/beta1-3/seed4", f"a2c/{g}/uaac/seed4"]
    assert runs[1].algo == "uaac" and runs[0].overrides == (("beta", 1 / 3),)
    at_view_5 = suite["runs_of"]("ablation", [g], ["orc_critic_only"], [4], 100_000, 5)
    assert [r.name for r in at_view_5] == [f"ablation/{g}/orc_critic_only/seed4"]


def test_paper_suites_read_the_image_only_and_share_cells_only_on_the_other_suites_games():
    suite = vars(benchmark("suites"))
    assert len(suite["GAMES_27"]) == len(set(suite["GAMES_27"])) == 27
    shared, own = "MiniGrid-DoorKey-5x5-v0", "MiniGrid-Empty-8x8-v0"  # in paper_a2c / not
    runs = suite["runs_of"]("paper_27", [shared, own], ["dcrl"], [1], 100_000, 3)
    assert [r.name for r in runs] == [
        f"paper_a2c/{shared}/dcrl/seed1",
        f"paper_27/{own}/dcrl/seed1",
    ]
    image = ("observation_keys", "observation")
    for name in ("paper_a2c", "paper_27", "paper_ablation", "paper_ppo", "paper_authors_nets"):
        for r in suite["runs_of"](name, [shared], list(suite["SUITES"][name][3]), [0], 1, 3):
            assert image in r.overrides, (name, r.name)
    for r in suite["runs_of"]("a2c", [shared], ["dcrl", "dcrl_adaptive"], [0], 100_000, 3):
        assert image not in r.overrides  # the other suites observe the heading too


def test_trunk_suites_reuse_the_separate_runs_and_change_only_the_layout():
    suite = vars(benchmark("suites"))
    suites = suite["SUITES"]
    for name, home, game, frames, view in (
        ("trunks_a2c", "paper_a2c", "MiniGrid-DoorKey-5x5-v0", 100_000, 3),
        ("trunks_control", "control", "Hopper-P-v5", 1_000_000, 3),
    ):
        assert suites[name][0] is suites[home][0] and suites[name][1] == suites[home][1]
        methods = ["dcrl", "uaac", "dcrl-critics", "dcrl-all", "uaac-all"]
        runs = suite["runs_of"](name, [game], methods, [2], frames, view)
        assert [r.name for r in runs[:2]] == [
            f"{home}/{game}/dcrl/seed2",
            f"{home}/{game}/uaac/seed2",
        ]
        separate = {r.algo: set(r.overrides) for r in runs[:2]}
        for r in runs[2:]:
            assert r.name.startswith(f"{name}/{game}/") and r.algo in separate
            # the same run as the separate one of its method, but for the layout
            assert set(r.overrides) - separate[r.algo] == {("trunks", r.label.split("-")[1])}
            assert separate[r.algo] <= set(r.overrides)


def test_miniworld_suites_read_the_overhead_view_but_the_vector_cells_and_share_the_recurrent():
    suite = vars(benchmark("suites"))
    wallgap, frames = "MiniWorld-WallGap-v0", suite["MINIWORLD_FRAMES"]
    assert wallgap in suite["MINIWORLD_GAMES"] and len(suite["MINIWORLD_GAMES"]) == 4
    three = ["recurrent", "uaac", "dcrl"]
    for r in suite["runs_of"]("miniworld", [wallgap], three, [0], frames, 3):
        assert dict(r.overrides) == {"obs_size": "30x40", "miniworld_state": "top_view"}, r.name
    methods = ["recurrent", "uaac_vector", "dcrl_vector"]
    runs = suite["runs_of"]("miniworld_vector", [wallgap], methods, [2], frames, 3)
    assert [r.name for r in runs] == [
        # reads no state: the same run as miniworld's, which is the probe's
        f"miniworld_probe/{wallgap}/recurrent/seed2",
        f"miniworld_vector/{wallgap}/uaac_vector/seed2",
        f"miniworld_vector/{wallgap}/dcrl_vector/seed2",
    ]
    assert [r.algo for r in runs] == ["recurrent", "uaac", "dcrl"]
    assert [dict(r.overrides)["miniworld_state"] for r in runs] == ["top_view", "vector", "vector"]
    assert suite["home"]("miniworld", "recurrent", frames, 3, wallgap) == (
        "miniworld_probe",
        "recurrent",
    )
    # a chain stops where a link does not hold: at another budget each suite runs its own
    assert suite["home"]("miniworld_vector", "recurrent", 4096, 3, wallgap) == (
        "miniworld_vector",
        "recurrent",
    )
    probe = suite["SUITES"]["miniworld_probe"]
    assert probe[0] is suite["SUITES"]["miniworld"][0] and probe[1] == frames
    assert probe[3]["recurrent"] == suite["SUITES"]["miniworld"][3]["recurrent"]
    popgym = suite["SUITES"]["popgym"]
    assert suite["SUITES"]["popgym_probe"][3]["recurrent"] == popgym[3]["recurrent"]
    game = popgym[2][0]
    assert suite["home"]("popgym", "recurrent", popgym[1], 3, game) == ("popgym_probe", "recurrent")
    # POPGym standardizes the advantage (popgym_defaults); the first probe did not
    assert popgym[0]()["normalize_advantage"] and suite["SUITES"]["popgym_probe"][0] is popgym[0]
    assert not TrainConfig(**suite["SUITES"]["popgym_probe_entropy"][0]()).normalize_advantage


def test_bootstrap_interval_matches_the_normal_approximation_of_the_mean():
    import numpy as np

    bootstrap = benchmark("curves").bootstrap_interval
    values = np.random.default_rng(1).normal(0.3, 2.0, 400)
    low, high = bootstrap(list(values), resamples=20_000)
    half = 1.96 * values.std(ddof=1) / np.sqrt(len(values))  # the CLT interval, ~0.196
    assert abs(low - (values.mean() - half)) < 0.02 and abs(high - (values.mean() + half)) < 0.02
    assert bootstrap([0.5] * 7) == (0.5, 0.5)  # no spread, no interval
    assert all(np.isnan(bootstrap([0.5])))


def test_versus_pairs_by_game_and_seed_and_counts_the_games_won(tmp_path):
    versus = benchmark("report").versus
    a, b = "MiniGrid-DoorKey-5x5-v0", "MiniGrid-LavaGapS5-v0"
    cells = {  # (game, method): {seed: training return}; eval = training - 0.1
        (a, "dcrl"): {0: 0.9, 1: 0.8, 2: 0.7},
        (a, "recurrent"): {0: 0.5, 1: 0.6},  # seed 2 unfinished: not paired
        (b, "dcrl"): {0: 0.30, 1: 0.30},
        (b, "recurrent"): {0: 0.305, 1: 0.30},
    }
    for (game, method), seeds in cells.items():
        for seed, train in seeds.items():
            _write_summary(tmp_path / "a2c" / game / method, seed, train, train - 0.1)
            # a flat training curve at half the final return: its learning speed is that half
            curve = tmp_path / "a2c" / game / method / f"seed{seed}" / "metrics" / "scalars"
            (curve / "train").mkdir(parents=True)
            rows = (f"{step},{train / 2}" for step in range(1000, 100_001, 1000))
            (curve / "train" / "episode_return.csv").write_text("\n".join(rows) + "\n")
    methods = ["recurrent", "dcrl"]
    cells = benchmark("records").load_cells(tmp_path, "a2c", [a, b], methods, 100_000, 3)
    text = versus("a2c", [a, b], "dcrl", methods, cells, 100_000)
    row = next(line for line in text.splitlines() if line.startswith("| `recurrent` |"))
    row = row.split(" | ")
    diffs = [0.4, 0.2, 0.0, -0.005]  # DoorKey seeds 0-1, LavaGap seeds 0-1 (seed 2: unpaired)
    mean = sum(diffs) / 4
    assert row[1] == "2 x 2"  # the seeds both finished on every game, by the games
    # P(dcrl > recurrent): DoorKey 4 wins of 4 pairs; LavaGap 0.30 loses to 0.305 and ties 0.30
    assert row[2].startswith("0.625 [")
    for interval in (row[3], row[4]):  # runs within games; games and runs
        value, bounds = interval.split(" [")
        low, high = (float(x) for x in bounds.rstrip("]").split(", "))
        assert float(value) == pytest.approx(mean, abs=5e-4) and low <= mean <= high
    assert row[5] == "level"  # 2 games: the games-and-runs interval holds 0
    assert row[7].startswith(f"{mean / 2:+.3f} [")  # the learning speeds' difference (runs)
    assert row[8].startswith(f"{mean / 2:+.3f} [")  # ... games and runs resampled
    # DoorKey: 0.80 against 0.55, a win; LavaGap: 0.300 against 0.3025, a tie
    assert "highest mean training return in 1 of the 2 games" in text
    assert "ties with the best (within 0.01) in 1, and is below the best in 0" in text


def test_curves_are_trailing_means_over_a_frame_window():
    import numpy as np

    trailing_mean = benchmark("curves").trailing_mean
    rng = np.random.default_rng(0)
    steps = np.sort(rng.choice(np.arange(1, 1000), size=60, replace=False))
    values = rng.normal(size=60)
    grid, window = np.linspace(0, 1200, 31), 75.0
    expected = []
    for g in grid:  # by hand: the values logged in (g - window, g], else the last one before
        inside = [v for s, v in zip(steps, values, strict=True) if g - window < s <= g]
        before = [v for s, v in zip(steps, values, strict=True) if s <= g]
        expected.append(np.mean(inside) if inside else (before[-1] if before else values[0]))
    np.testing.assert_allclose(trailing_mean(steps, values, grid, window), expected)


def test_learning_speed_is_the_mean_height_of_the_curve():
    curve_mean = benchmark("curves").curve_mean
    steps = list(range(10, 1001, 10))  # a return of 0 up to frame 600, 1 after it
    values = [float(s > 600) for s in steps]
    # the curve at frame f averages the logs in (f - 50, f]: 0 up to 600, 1 from 650 on, and at
    # 620, 640 (of the 50 points f = 20, 40, ..., 1000) 2/5 and 4/5 of the window is past 600
    expected = (18 * 1.0 + 0.4 + 0.8) / 50
    assert abs(curve_mean(steps, values, 1000) - expected) < 1e-12
    assert curve_mean([], [], 1000) != curve_mean([], [], 1000)  # NaN without data


def test_frames_to_threshold_is_the_first_grid_point_where_the_curve_reaches_it():
    frames_to = benchmark("curves").frames_to
    steps = list(range(10, 1001, 10))  # a return of 0 up to frame 600, 1 after it
    values = [float(s > 600) for s in steps]
    # the curve at f averages the logs in (f - 50, f]; on the grid f = 2, 4, ..., 1000 it is
    # 3/5 at 638 (590..630) and first 4/5 at 640 (600..640), first 1 at 650 (610..650)
    assert frames_to(steps, values, 1000, 0.8) == 640.0
    assert frames_to(steps, values, 1000, 1.0) == 650.0
    # on the grid 10, 20, ...: 2/5 at 620 (580..620), 3/5 at 630 (590..630)
    assert frames_to(steps, values, 1000, 0.5, points=100) == 630.0
    # a lucky first episode (the first to end are the short ones) counts only after one window
    assert frames_to(steps, [1.0] + values[1:], 1000, 0.8) == 640.0
    assert frames_to(steps, [1.0] * 5 + values[5:], 1000, 0.8) == 50.0  # (0, 50]: all 1
    never = frames_to(steps, values, 1000, 1.5)
    assert never != never  # NaN: not reached within the budget
    assert frames_to([], [], 1000, 0.8) is None  # nothing logged: not "never"


def test_frames_to_needs_three_logged_returns_in_a_window():
    frames_to = benchmark("curves").frames_to
    # MiniWorld's WallGap at 120k frames, 2,048 per batch: the first batch to finish an episode
    # (at 4,096) had one lucky success, then none; the window is 6,000 frames
    steps = [4096, 6144, *range(10240, 120_001, 2048)]
    values = [0.85] + [0.0] * (len(steps) - 1)
    assert math.isnan(frames_to(steps, values, 120_000, 0.8))  # (0, 6000] held one log only
    # a run that succeeds from frame 30,720 on, on the grid 240, 480, ...: at 34,800 the window
    # (28,800, 34,800] holds two logs of 0.9, too few; at 35,040 three (30,720 to 34,816)
    values = [0.0 if s < 30_720 else 0.9 for s in steps]
    assert frames_to(steps, values, 120_000, 0.8, points=500) == 35_040.0


def test_suite_refuses_a_doc_without_its_markers_before_running(tmp_path):
    doc = tmp_path / "results.md"
    doc.write_text("<!-- suite:a2c -->\n<!-- /suite:a2c -->\n")
    result = subprocess.run(
        [sys.executable, "benchmarks/suite.py", "--suite", "ppo", "--out", str(tmp_path),
         "--frames", "256", "--doc", str(doc)],
        capture_output=True, text=True, timeout=120, cwd=ROOT,
    )  # fmt: skip
    assert result.returncode == 1
    assert "needs one '<!-- suite:ppo -->' ... '<!-- /suite:ppo -->' pair" in result.stderr
    assert not (tmp_path / "ppo").exists()  # nothing was run


def test_mmer_is_the_best_mean_over_whole_frame_windows():
    max_mean = benchmark("curves").max_mean
    steps = [10, 20, 30, 40, 50, 60, 70, 80, 90, 100]
    values = [0.0, 0.3, 0.3, 0.5, 0.7, 0.6, 0.1, 0.2, 0.0, 0.9]
    # windows of 30 frames: (0, 30] mean 0.2, (30, 60] mean 0.6, (60, 90] 0.1; (90, 120] holds
    # 10 frames of 30, less than half a window, so its 0.9 does not count
    assert max_mean(steps, values, 30) == pytest.approx(0.6)
    # with windows of 40: (0, 40] 0.275, (40, 80] 0.4, (80, 120] holds 20 frames: counts, 0.45
    assert max_mean(steps, values, 40) == pytest.approx(0.45)
    assert max_mean(steps[:2], values[:2], 1000) == pytest.approx(0.15)  # shorter than a window
    assert math.isnan(max_mean([], [], 30))


def test_report_averages_the_games_means_with_their_standard_error(tmp_path):
    report = benchmark("report").report
    games = ["MiniGrid-DoorKey-5x5-v0", "MiniGrid-LavaGapS5-v0", "MiniGrid-Unlock-v0"]
    seeds = {games[0]: [0.9, 0.7], games[1]: [0.4, 0.4], games[2]: [0.1, 0.0]}
    for game, returns in seeds.items():
        for seed, train in enumerate(returns):
            _write_summary(tmp_path / "a2c" / game / "dcrl", seed, train, train)
    _write_summary(tmp_path / "a2c" / games[0] / "recurrent", 0, 0.2, 0.2)  # one game only
    text = report("a2c", games, ["dcrl"], tmp_path, 100_000, 3)
    row = next(x for x in text.splitlines() if x.startswith("| **mean +- s.e. over the 3"))
    # the games' means 0.8, 0.4, 0.05: mean 0.4167, s.e. = stdev / sqrt(3) = 0.2167
    assert row == "| **mean +- s.e. over the 3 games all ran (train)** | 0.42 +- 0.22 |"
    both = report("a2c", games, ["dcrl", "recurrent"], tmp_path, 100_000, 3)
    assert "| **mean +- s.e. over the 1 games all ran (train)** | 0.80 | 0.20 |" in both


def test_report_gives_each_runs_frames_per_second_as_median_and_range(tmp_path):
    report = benchmark("report").report
    games = ["MiniGrid-DoorKey-5x5-v0", "MiniGrid-Unlock-v0"]
    for seed, fps in enumerate([1500.0, 980.4, 1100.0]):
        _write_summary(tmp_path / "a2c" / games[0] / "dcrl", seed, 0.5, 0.5, fps)
    _write_summary(tmp_path / "a2c" / games[1] / "dcrl", 0, 0.5, 0.5, 2000.0)
    _write_summary(tmp_path / "a2c" / games[0] / "recurrent", 0, 0.5, 0.5)  # no fps recorded
    # a run whose time was not kept: its fps is null, read as NaN, and left out
    _write_summary(tmp_path / "a2c" / games[1] / "dcrl", 1, 0.5, 0.5)
    summary = tmp_path / "a2c" / games[1] / "dcrl" / "seed1" / "summary.json"
    summary.write_text(json.dumps({**json.loads(summary.read_text()), "fps": None}))
    text = report("a2c", games, ["dcrl", "recurrent"], tmp_path, 100_000, 3)
    rows = text[text.index("frames/s of each run") :].splitlines()
    assert "| DoorKey-5x5-v0 | 1,100 (980-1,500) | - |" in rows
    assert "| Unlock-v0 | 2,000 | - |" in rows
    # the four dcrl runs: median of 980.4, 1100, 1500, 2000 is 1300
    assert "| **every run, median (min-max)** | 1,300 (980-2,000) | - |" in rows


def test_heading_pairs_pairs_only_the_seeds_both_suites_finished(tmp_path):
    script = benchmark_script("heading_pairs")
    game = "MiniGrid-DoorKey-5x5-v0"
    runs = {  # suite: {seed: training return}; each curve is flat at half the return
        "paper_a2c": {0: 0.2, 1: 0.0, 2: 0.4, 3: 0.6},  # seed 1: the heading suite lacks it
        "a2c": {0: 0.9, 2: 0.5, 3: 0.6},
    }
    for suite, seeds in runs.items():
        for seed, train in seeds.items():
            cell = tmp_path / suite / game / "dcrl"
            _write_summary(cell, seed, train, train)
            (cell / f"seed{seed}" / "metrics" / "scalars" / "train").mkdir(parents=True)
            rows = (f"{step},{train / 2}" for step in range(1000, 100_001, 1000))
            (cell / f"seed{seed}" / "metrics/scalars/train/episode_return.csv").write_text(
                "\n".join(rows) + "\n"
            )
    image, heading = tmp_path / "paper_a2c", tmp_path / "a2c"
    found = script["pairs"](image, heading, [game], ["dcrl", "aac"], 100_000)
    assert list(found) == [(game, "dcrl")]  # aac ran in neither
    assert [(a[0], b[0]) for a, b in found[game, "dcrl"]] == [(0.2, 0.9), (0.4, 0.5), (0.6, 0.6)]
    assert [b[1] - a[1] for a, b in found[game, "dcrl"]] == pytest.approx([0.35, 0.05, 0.0])
    only = script["pairs"](image, heading, [game], ["dcrl"], 100_000, seeds=[2, 3])
    assert [(a[0], b[0]) for a, b in only[game, "dcrl"]] == [(0.4, 0.5), (0.6, 0.6)]
    text = script["tables"](found, [game], ["dcrl", "aac"])
    row = next(line for line in text.splitlines() if line.startswith("| `dcrl` |"))
    assert row.startswith("| `dcrl` | 3 | 0.40 | 0.67 | +0.267 [")  # (0.7 + 0.1 + 0) / 3
    assert "| DoorKey-5x5-v0 | 0.40 -> 0.67 | - |" in text


def test_return_at_is_the_mean_return_logged_in_the_last_twentieth_before_it():
    return_at = benchmark("curves").return_at
    steps = list(range(1000, 500_001, 1000))
    values = [s / 1e5 for s in steps]
    # 96k, 97k, ..., 100k lie in (95k, 100k]
    assert return_at(steps, values, 100_000) == pytest.approx(sum(range(96, 101)) / 5 / 100)
    assert math.isnan(return_at(steps[:50], values[:50], 100_000))  # stopped at 50k
    assert math.isnan(return_at([], [], 100_000))


def test_ppo_reports_read_the_runs_at_1e5_frames_too(tmp_path):
    game = "MiniGrid-DoorKey-6x6-v0"
    for method, (early, late) in {"dcrl": (0.6, 0.9), "recurrent": (0.2, 0.9)}.items():
        for seed in (0, 1):
            cell = tmp_path / "ppo" / game / method
            _write_summary(cell, seed, late, late)
            (cell / f"seed{seed}" / "metrics" / "scalars" / "train").mkdir(parents=True)
            rows = (
                f"{step},{early if step <= 100_000 else late}"
                for step in range(2048, 500_001, 2048)
            )
            (cell / f"seed{seed}" / "metrics/scalars/train/episode_return.csv").write_text(
                "\n".join(rows) + "\n"
            )
    common = ["--suite", "ppo", "--games", game, "--methods", "recurrent,dcrl", "--report-only"]
    out = run("benchmarks/suite.py", *common, "--out", str(tmp_path))
    at = out[out.index("training return at 100,000 frames") :].splitlines()
    assert next(line for line in at if line.startswith("| DoorKey-6x6-v0 |")) == (
        "| DoorKey-6x6-v0 | 0.20 +- 0.00 | 0.60 +- 0.00 |"
    )
    row = next(line for line in out.splitlines() if line.startswith("| `recurrent` |"))
    assert row.split(" | ")[4].startswith("+0.000")  # the same final return
    assert row.split(" | ")[9].startswith("+0.400 [")  # ... but 0.4 higher at 1e5 frames


def test_inside_averages_each_metric_over_the_window_then_over_seeds(tmp_path):
    script = benchmark_script("inside")
    game = "MiniGrid-DoorKey-5x5-v0"

    def write(method: str, seed: int, scalars: dict[str, list[tuple[int, float]]]) -> None:
        _write_summary(tmp_path / game / method, seed, 0.0, 0.0)
        train = tmp_path / game / method / f"seed{seed}" / "metrics" / "scalars" / "train"
        train.mkdir(parents=True)
        for name, rows in scalars.items():
            (train / f"{name}.csv").write_text("".join(f"{s},{v}\n" for s, v in rows))

    returns = [(step, 1.0 if step > 900 else 0.0) for step in range(100, 2001, 100)]
    # window (200, 600]: entropy logged at 300, 500 (and 100, 700 outside it)
    write("dcrl", 0, {"entropy": [(100, 9.0), (300, 1.0), (500, 2.0), (700, 9.0)],
                      "mc_explained_variance_oracle": [(400, 0.5)],
                      "episode_return": returns})  # fmt: skip
    write("dcrl", 1, {"entropy": [(400, 3.0)], "episode_return": returns})
    write("recurrent", 0, {"entropy": [(800, 5.0)], "episode_return": returns})  # none inside
    values = script["cell"](sorted((tmp_path / game / "dcrl").glob("seed*/summary.json")), 200, 600)
    assert values["entropy"] == pytest.approx((1.5 + 3.0) / 2)  # per run, then over runs
    assert values["mc_ev orc"] == pytest.approx(0.5)  # seed 1 did not log it: left out
    assert math.isnan(values["mc_ev std"]) and math.isnan(values["clip"])
    # the return at 600: the mean logged in (570, 600], flat 0 before frame 900
    assert values["return"] == pytest.approx(0.0)
    text = script["table"](tmp_path, [game], ["dcrl", "recurrent", "aac"], 200, 600)
    header, _, dcrl, recurrent = text.splitlines()
    assert header == "| game | method | n | entropy | mc_ev orc | return |"  # nothing else logged
    assert dcrl == "| DoorKey-5x5-v0 | dcrl | 2 | 2.25 | 0.5 | 0 |"
    assert recurrent == "| DoorKey-5x5-v0 | recurrent | 1 | - | - | 0 |"  # aac never ran
    assert script["short"]("HalfCheetah-V-v5") == "HalfCheetah-V-v5"  # no prefix to drop
    late = script["cell"]([tmp_path / game / "recurrent" / "seed0" / "summary.json"], 0, 2000)
    assert late["return"] == pytest.approx(1.0) and late["entropy"] == pytest.approx(5.0)


def test_inside_shows_the_shared_trunks_one_norm_and_records_keep_it_for_every_method():
    from torchrl_dcrl.envs import make_env
    from torchrl_dcrl.training import TrainConfig
    from torchrl_dcrl.training.agent import build_agent
    from torchrl_dcrl.training.config import TRUNK_ALGORITHMS
    from torchrl_dcrl.training.health import parameter_groups

    records = benchmark("records")
    shared = records.INSIDE_COLUMNS["grad shared"]
    env = make_env("MiniGrid-Empty-5x5-v0", num_envs=1)
    for algo in TRUNK_ALGORITHMS["all"]:  # the name each method's one clip group logs under
        config = TrainConfig(env="MiniGrid-Empty-5x5-v0", algo=algo, trunks="all").validate()
        groups = list(parameter_groups(build_agent(config, env).loss))
        assert len(groups) == 1 and f"grad_norm_{groups[0]}" in shared, (algo, groups)
        assert f"metrics/scalars/train/grad_norm_{groups[0]}.csv" in records.KEPT
    assert "metrics/scalars/train/grad_norm_actor.csv" in records.KEPT


def test_inside_reads_the_shared_norm_where_the_actor_has_none(tmp_path):
    script = benchmark_script("inside")
    game = "MiniGrid-DoorKey-5x5-v0"
    for method, scalar, value in (("dcrl-all", "grad_norm_actor_oracle_standard", 0.25),
                                  ("uaac-all", "grad_norm_actor_oracle", 0.5),
                                  ("dcrl", "grad_norm_actor", 0.125)):  # fmt: skip
        _write_summary(tmp_path / game / method, 0, 0.0, 0.0)
        train = tmp_path / game / method / "seed0" / "metrics" / "scalars" / "train"
        train.mkdir(parents=True)
        (train / f"{scalar}.csv").write_text(f"100,{value}\n200,{3 * value}\n")
        (train / "episode_return.csv").write_text("100,0.0\n200,1.0\n")
    text = script["table"](tmp_path, [game], ["dcrl", "dcrl-all", "uaac-all"], 0, 200)
    header, _, dcrl, dcrl_all, uaac_all = text.splitlines()
    assert header == "| game | method | n | grad actor | grad shared | return |"
    assert dcrl == "| DoorKey-5x5-v0 | dcrl | 1 | 0.25 | - | 1 |"  # mean of 0.125 and 0.375
    assert dcrl_all == "| DoorKey-5x5-v0 | dcrl-all | 1 | - | 0.5 | 1 |"
    assert uaac_all == "| DoorKey-5x5-v0 | uaac-all | 1 | - | 1 | 1 |"


def test_the_verdict_reads_p_of_improvement_at_every_bootstrap_seed_with_the_difference_beside(
    tmp_path,
):
    verdict = benchmark("verdict")
    suites = benchmark("suites")
    games = suites.SUITES["paper_ppo"].games
    # DCRL 0.3 above the recurrent baseline on every game and seed, level with UAAC
    level = {"recurrent": 0.5, "uaac": 0.8, "dcrl": 0.8}
    for game in games:
        for method, value in level.items():
            for seed in (0, 1, 2):
                cell = tmp_path / "paper_ppo" / game / method
                _write_summary(cell, seed, value + 0.01 * seed, value + 0.01 * seed)
                curve = cell / f"seed{seed}" / "metrics" / "scalars" / "train"
                curve.mkdir(parents=True)
                rows = (f"{step},{value}" for step in range(2048, 500_001, 2048))
                (curve / "episode_return.csv").write_text("\n".join(rows) + "\n")
    found = verdict.rows(tmp_path, None, ["paper_ppo"])
    assert [r["baseline"] for r in found] == ["recurrent", "uaac"]
    text = verdict.table(found)
    recurrent, uaac = (line for line in text.splitlines() if "`paper_ppo`" in line)
    # every DCRL run beats every recurrent one: P = 1 at every bootstrap seed
    assert "| recurrent | 3 x 4 | **better** | 1.000 [1.000, 1.000] | 1.000-1.000 |" in recurrent
    assert "| +0.300 [+0.300, +0.300] |" in recurrent  # the difference, games and runs, beside
    assert "| uaac | 3 x 4 | **level** |" in uaac and "| +0.000 [+0.000, +0.000] |" in uaac
    assert len(found[0]["improvements"]) == len(benchmark("aggregate").BOOTSTRAP_SEEDS)
    verdict.figure(found, tmp_path / "overview.png")
    assert (tmp_path / "overview.png").read_bytes()[:4] == b"\x89PNG"


def _control_records(root: Path, seeds, offsets: dict) -> None:
    """Hand-made control runs: each method's return is its task's scale plus its offset on
    that task, plus 0.01 x seed."""
    games = benchmark("suites").SUITES["control"].games
    scale = dict(zip(games, (-200.0, 2000.0, 900.0), strict=True))  # three scales of their own
    for method, per_task in offsets.items():
        for game, offset in zip(games, per_task, strict=True):
            for seed in seeds:
                cell = root / "control" / game / method
                value = scale[game] + offset + 0.01 * seed
                _write_summary(cell, seed, value, value)
                curve = cell / f"seed{seed}" / "metrics" / "scalars" / "train"
                curve.mkdir(parents=True)
                (curve / "episode_return.csv").write_text(f"500000,{value}\n1000000,{value}\n")


def test_the_control_verdict_reads_the_probability_of_improvement_not_a_mean_over_tasks(
    tmp_path,
):
    verdict = benchmark("verdict")
    # DCRL 1 above its tasks' scales. recurrent (0, 0, 0): DCRL wins every task, P = 1 under
    # any resampling -> better. uaac (-100, +2, +2): DCRL loses 2 tasks of 3, P = 1/3, whose
    # interval over resampled tasks spans 0 to 1 -> level, while the mean difference over the
    # tasks' scales (+32.3) would call it better: the verdict reads P, not that mean.
    # memoryless: on every task the middle seed's run is 1 below DCRL's and the others 1
    # above, so P = 1/3 with an interval that straddles 0.5 -> level.
    offsets = {"dcrl": (1.0, 1.0, 1.0), "recurrent": (0.0, 0.0, 0.0), "uaac": (-100.0, 2.0, 2.0)}
    _control_records(tmp_path, (0, 1, 2), offsets)
    for seed, shift in enumerate((2.0, 0.0, 2.0)):
        _control_records(tmp_path, (seed,), {"memoryless": (shift, shift, shift)})
    found = verdict.rows(tmp_path, None, ["control"])
    assert [r["baseline"] for r in found] == ["memoryless", "recurrent", "uaac"]
    assert [verdict.verdict_of(r) for r in found] == ["level", "better", "level"]
    memoryless, recurrent, uaac = (
        line for line in verdict.table(found).splitlines() if "`control`" in line
    )
    assert "| recurrent | 3 x 3 | **better** | 1.000 [1.000, 1.000] |" in recurrent
    assert "| - (each task its own scale) | - | - |" in recurrent
    # uaac: the tasks' P values are 1, 0, 0: resampled tasks give anything from 0 to 1
    assert "| uaac | 3 x 3 | **level** | 0.333 [0.000, 1.000] |" in uaac
    p = found[0]["improvement"]
    assert p.value == pytest.approx(1 / 3) and p.low < 0.5 < p.high and "**level**" in memoryless
    verdict.figure(found, tmp_path / "overview.png")
    assert (tmp_path / "overview.png").read_bytes()[:4] == b"\x89PNG"
    costs = verdict.cost(tmp_path, ["control"])
    assert "| `control` | - | - | - | - | - | - |" in costs  # no run recorded its frames/s
    # at two seeds the same records draw no verdict
    shutil.rmtree(tmp_path / "control")
    _control_records(tmp_path, (0, 1), offsets)
    two = verdict.rows(tmp_path, None, ["control"])
    assert [(r["seeds"], verdict.verdict_of(r)) for r in two] == [(2, "-"), (2, "-")]


@pytest.mark.parametrize(
    "name", ["aggregate", "pays", "probe_networks", "tiger", "trunks", "tuning", "verdict"]
)
def test_the_benchmark_modules_examples_run(name):
    import doctest

    failed, tried = doctest.testmod(benchmark(name))
    assert tried > 0 and failed == 0


def test_the_tuning_rule_keeps_the_default_unless_another_is_clearly_higher():
    choose = benchmark("tuning").choose
    assert choose({"scale_layer": 0.50, "raw_layer": 0.519}) == "scale_layer"  # within 0.02
    assert choose({"scale_layer": 0.50, "raw_layer": 0.52}) == "raw_layer"  # 0.02 is enough
    assert choose({"scale_layer": 0.50, "raw_layer": 0.60, "scale_none": 0.61}) == "scale_none"
    assert choose({"scale_layer": 0.70, "raw_layer": 0.60}) == "scale_layer"


def test_the_tuning_report_chooses_per_method_only_with_every_run_and_compares_the_choices(
    tmp_path, monkeypatch
):
    tuning, suites, records = benchmark("tuning"), benchmark("suites"), benchmark("records")
    # every run of a cell scores the same, so each interval is a point whatever the resamples
    monkeypatch.setattr(benchmark("aggregate"), "REPS", 500)
    games, conds = suites.TUNING_GAMES, list(suites.CONDITIONINGS)
    # every method 0.5 under every conditioning but one: the recurrent baseline 0.8 at
    # scale_none, DCRL 0.9 at raw_layer; Oracle Guiding lacks its last run at raw_none
    for game in games:
        for method in suites.TUNED_METHODS:
            for c in conds:
                value = {("recurrent", "scale_none"): 0.8, ("dcrl", "raw_layer"): 0.9}.get(
                    (method, c), 0.5
                )
                cell = records.cell_dir(tmp_path, "paper_tuning", game, f"{method}-{c}", 100_000, 3)
                for seed in (0, 1, 2):
                    if (method, c, game, seed) == ("oracle_guiding", "raw_none", games[-1], 2):
                        continue
                    _write_summary(cell, seed, value, value)
    cells = records.load_cells(
        tmp_path, "paper_tuning", games, list(suites.SUITES["paper_tuning"].methods), 100_000, 3
    )
    assert tuning.choices(cells, games, [0, 1, 2]) == {
        "recurrent": "scale_none", "aac": "scale_layer", "uaac": "scale_layer",
        "oracle_guiding": None, "dcrl": "raw_layer",
    }  # fmt: skip
    text = tuning.report(cells, games, [0, 1, 2], 100_000)
    assert "| recurrent | 0.500 (n=9) | **0.800 (n=9)** | 0.500 (n=9) | 0.500 (n=9) |" in text
    assert "| oracle_guiding |" in text and "0.500 (n=8) | runs missing |" in text
    rows = [line for line in text.splitlines() if line.startswith("| every method")]
    assert "| recurrent (`scale_layer`) | 3 x 3 | +0.000 [+0.000, +0.000] |" in rows[0]
    # the choices are compared only once every method has one
    assert "each method at its choice" not in text
    # with the last run in, each method is compared at its own choice
    cell = records.cell_dir(
        tmp_path, "paper_tuning", games[-1], "oracle_guiding-raw_none", 100_000, 3
    )
    _write_summary(cell, 2, 0.5, 0.5)
    cells = records.load_cells(
        tmp_path, "paper_tuning", games, list(suites.SUITES["paper_tuning"].methods), 100_000, 3
    )
    chosen = [
        line
        for line in tuning.report(cells, games, [0, 1, 2], 100_000).splitlines()
        if line.startswith("| each method at its choice")
    ]
    assert "| recurrent (`scale_none`) | 3 x 3 | +0.100 [+0.100, +0.100] |" in chosen[0]
    assert "| aac (`scale_layer`) | 3 x 3 | +0.400 [+0.400, +0.400] |" in chosen[1]


def test_the_confirmation_compares_each_choice_with_the_default_on_held_out_games(
    tmp_path, monkeypatch
):
    tuning, suites, records = benchmark("tuning"), benchmark("suites"), benchmark("records")
    monkeypatch.setattr(benchmark("aggregate"), "REPS", 500)  # every interval is a point
    games = tuning.held_out()[:2]
    assert not set(games) & set(suites.TUNING_GAMES)
    # at the default: recurrent 0.2, aac 0.3, uaac 0.5, dcrl 0.6; at the choices recurrent
    # (scale_none) 0.5, aac (raw_layer) 0.3, uaac (raw_layer) 0.7; DCRL keeps the default
    scores = {
        "paper_27": {"recurrent": 0.2, "aac": 0.3, "uaac": 0.5, "dcrl": 0.6},
        "paper_27_tuned": {"recurrent": 0.5, "aac": 0.3, "uaac": 0.7},
    }
    assert suites.TUNED["dcrl"] == tuning.DEFAULT  # so paper_27_tuned's DCRL is paper_27's
    for suite, values in scores.items():
        for method, value in values.items():
            for game in games:
                cell = records.cell_dir(tmp_path, suite, game, method, 100_000, 3)
                for seed in (0, 1):
                    _write_summary(cell, seed, value, value)
                if suite == "paper_27":  # a seed the tuned suite has not run: never read
                    _write_summary(cell, 2, -1.0, -1.0)
    default, tuned, frames = tuning.confirm_cells(tmp_path, None)
    text = tuning.confirm(default, tuned, games, frames)
    rows = {
        line.split(" | ")[0] + " | " + line.split(" | ")[1]: line
        for line in text.splitlines()
        if line.startswith("| ")
    }
    own = "| recurrent (`scale_none`) | 2 x 2 | +0.300 [+0.300, +0.300] | +0.300 [+0.300, +0.300]"
    assert any(line.startswith(own) and "**better**" in line for line in rows.values())
    assert any(
        line.startswith("| aac (`raw_layer`) | 2 x 2 | +0.000 [+0.000, +0.000]")
        for line in rows.values()
    )
    assert "| dcrl (" not in text.split("minus each baseline")[0]  # DCRL is not changed
    assert rows["| recurrent | `scale_layer`"].startswith(
        "| recurrent | `scale_layer` | 2 x 2 | +0.400 [+0.400, +0.400]"
    )
    choice = "| recurrent | `dcrl` at `scale_layer`, recurrent at `scale_none`"
    assert rows[choice].startswith(choice + " | 2 x 2 | +0.100 [+0.100, +0.100]")
    uaac = "| uaac | `dcrl` at `scale_layer`, uaac at `raw_layer`"
    assert rows[uaac].startswith(uaac + " | 2 x 2 | -0.100 [-0.100, -0.100] |")
    assert "**worse**" in rows[uaac]


def test_the_verdict_judges_a_tuned_suite_on_the_games_it_was_not_tuned_on(tmp_path, monkeypatch):
    verdict, suites, records = benchmark("verdict"), benchmark("suites"), benchmark("records")
    monkeypatch.setattr(
        benchmark("aggregate"), "REPS", 500
    )  # the value is checked, not the interval
    _, frames, games, methods = suites.SUITES["paper_27_tuned"]
    for game in games:
        # on the tuning games DCRL would trail by 0.5; on the others it leads by 0.1
        lead = -0.5 if game in suites.TUNING_GAMES else 0.1
        for method in methods:
            cell = records.cell_dir(tmp_path, "paper_27_tuned", game, method, frames, 3)
            for seed in (0, 1):
                if not (cell / f"seed{seed}").exists():  # DCRL's cells are paper_27's
                    value = 0.5 + lead if method == "dcrl" else 0.5
                    _write_summary(cell, seed, value, value)
    found = verdict.rows(tmp_path, None, ["paper_27_tuned"])
    assert [r["baseline"] for r in found] == ["recurrent", "aac", "uaac"]
    assert all(r["games"] == len(games) - len(suites.TUNING_GAMES) == 24 for r in found)
    within = found[0]["differences"]["training return"][0]
    assert abs(within.value - 0.1) < 1e-9


def test_the_tuned_suite_runs_each_method_at_the_choice_the_records_give(tmp_path):
    tuning, suites, records = benchmark("tuning"), benchmark("suites"), benchmark("records")
    _, frames, games, methods = suites.SUITES["paper_tuning"]
    root = ROOT / "benchmarks" / "records"
    records.restore(root, tmp_path, "paper_tuning", games, list(methods), frames, 3)
    cells = records.load_cells(tmp_path, "paper_tuning", games, list(methods), frames, 3)
    assert tuning.choices(cells, games, [0, 1, 2]) == suites.TUNED
    # the held-out games come first; on a tuning game a changed method reads the tuning's cell
    assert suites.SUITES["paper_27_tuned"].games[-3:] == suites.TUNING_GAMES
    for method in suites.PAPER_27_METHODS:
        choice = suites.TUNED[method]
        (run,) = suites.runs_of("paper_27_tuned", games[:1], [method], [0], frames, 3)
        owner = "paper_a2c" if choice == "scale_layer" else "paper_tuning"  # DoorKey-5x5
        label = method if choice == "scale_layer" else f"{method}-{choice}"
        assert run.name == f"{owner}/{games[0]}/{label}/seed0"
        assert (
            dict(run.overrides).get("grid_coding", "scale")
            == suites.CONDITIONINGS[choice]["grid_coding"]
        )


def test_a_control_report_compares_task_by_task_and_never_averages_over_tasks(
    tmp_path, monkeypatch
):
    report, records = benchmark("report"), benchmark("records")
    monkeypatch.setattr(benchmark("aggregate"), "REPS", 500)  # every interval is a point
    games, frames = ["Pendulum-P-v1", "HalfCheetah-V-v5"], 1_000_000
    scores = {
        ("Pendulum-P-v1", "recurrent"): -400.0,
        ("Pendulum-P-v1", "dcrl"): -200.0,
        ("HalfCheetah-V-v5", "recurrent"): 1000.0,
        ("HalfCheetah-V-v5", "dcrl"): 900.0,
    }
    for (game, method), value in scores.items():
        for seed in (0, 1):
            _write_summary(records.cell_dir(tmp_path, "control", game, method, frames, 3),
                           seed, value, value)  # fmt: skip
    cells = records.load_cells(tmp_path, "control", games, ["recurrent", "dcrl"], frames, 3)
    text = report.tables("control", games, ["recurrent", "dcrl"], cells, frames, 3)
    assert "games all ran" not in text and "first reaches" not in text  # no mean, no threshold
    assert "IQM" not in text
    assert "| `recurrent` | Pendulum-P-v1 | 2 | +200.000 [+200.000, +200.000] | 1.000" in text
    assert "| `recurrent` | HalfCheetah-V-v5 | 2 | -100.000 [-100.000, -100.000] | 0.000" in text
    # over the tasks only the scale-free probability: one task won, one lost
    assert "| `recurrent` | **every task** | 2 x 2 | - | 0.500 [0.500, 0.500] |" in text
    # MiniGrid's returns share a scale: the means and the threshold stay
    assert report.one_scale(["MiniGrid-DoorKey-5x5-v0"]) and not report.one_scale(games)


def test_the_games_that_add_most_carry_their_share_of_the_difference(tmp_path, monkeypatch):
    report, records = benchmark("report"), benchmark("records")
    games = ["MiniGrid-DoorKey-5x5-v0", "MiniGrid-LavaGapS5-v0", "MiniGrid-Empty-5x5-v0"]
    scores = {  # (game, method): {seed: training return}
        (games[0], "dcrl"): {0: 0.9, 1: 0.7},
        (games[0], "uaac"): {0: 0.3, 1: 0.1},  # adds (0.6 + 0.6) / 2 / 3 = 0.2
        (games[1], "dcrl"): {0: 0.5, 1: 0.5, 2: 0.9},
        (games[1], "uaac"): {0: 0.2, 1: 0.4},  # adds 0.2 / 3; seed 2 is unpaired
        (games[2], "dcrl"): {0: 0.0, 1: 0.0},
        (games[2], "uaac"): {0: 0.3, 1: 0.3},  # takes 0.1, more than LavaGap adds
    }
    for (game, method), seeds in scores.items():
        for seed, value in seeds.items():  # the eval return differs: only training counts
            _write_summary(tmp_path / "a2c" / game / method, seed, value, 1 - value)
    cells = records.load_cells(tmp_path, "a2c", games, ["uaac", "dcrl"], 100_000, 3)
    total = 0.2 + 0.2 / 3 - 0.1  # the mean paired difference, 0.1667
    text = report.carried_by(cells, games, "dcrl", "uaac")
    assert text == (  # the two largest in the difference's direction, not by size
        f"`dcrl` minus `uaac` {total:+.3f} over 3 games: DoorKey-5x5-v0 +0.200 and "
        f"LavaGapS5-v0 +0.067 add {(0.2 + 0.2 / 3) / total:.2f} of it (the other 1 game -0.100)"
    )
    # a lead of the baseline: the most negative contributions, the share still positive
    assert report.carried_by(cells, games, "uaac", "dcrl", top=1) == (
        f"`uaac` minus `dcrl` {-total:+.3f} over 3 games: DoorKey-5x5-v0 -0.200 add "
        f"{0.2 / total:.2f} of it (the other 2 games +0.033)"
    )
    # only games that add in the difference's direction are named, however many are asked for
    assert "Empty-5x5" not in report.carried_by(cells, games, "dcrl", "uaac", top=3)
    monkeypatch.setattr(report, "SMALL", 0.3)  # a difference under it: no games named
    assert report.carried_by(cells, games, "dcrl", "uaac") == ""


def test_the_paper_table_gives_each_margin_as_a_share_of_the_papers(tmp_path, monkeypatch):
    report, records = benchmark("report"), benchmark("records")
    monkeypatch.setattr(benchmark("aggregate"), "REPS", 500)
    paper = {"recurrent": (0.30, 0.1), "dcrl": (0.70, 0.1)}  # the paper's margin: 0.40
    monkeypatch.setitem(report.PAPER, "a2c", ("A2C 1e5", "training return", 100_000, paper))
    games = ["MiniGrid-DoorKey-5x5-v0", "MiniGrid-LavaGapS5-v0"]
    scores = {  # (method, game): the training return of seeds 0-1, alike (eval: 1 - it)
        ("dcrl", games[0]): 0.9, ("dcrl", games[1]): 0.5,
        ("recurrent", games[0]): 0.7, ("recurrent", games[1]): 0.3,
    }  # fmt: skip
    for (method, game), value in scores.items():
        for seed in (0, 1):  # both seeds alike: every interval of runs within games is a point
            _write_summary(tmp_path / "a2c" / game / method, seed, value, 1 - value)
    methods = ["recurrent", "aac", "dcrl"]  # aac has no paper figure here: left out
    cells = records.load_cells(tmp_path, "a2c", games, methods, 100_000, 3)
    text = report.paper_table("a2c", games, methods, cells, 100_000)
    rows = [line for line in text.splitlines() if line.startswith("| ") and "---" not in line]
    assert [r.split(" | ")[0] for r in rows[1:]] == ["| recurrent", "| dcrl"]
    # ours: recurrent's mean 0.50, dcrl's 0.70; the difference 0.20 on both games, so with the
    # games resampled too its interval is a point: half the paper's margin
    assert rows[1] == (
        "| recurrent | 0.30 +- 0.10 | 0.50 [0.50, 0.50] | +0.40 | +0.200 [+0.200, +0.200] | "
        "0.50 [0.50, 0.50] |"
    )
    assert rows[2] == "| dcrl | 0.70 +- 0.10 | **0.70 [0.70, 0.70]** | | | |"
    assert report.paper_table("popgym", games, methods, cells, 100_000) == ""  # no figures
    # runs of another budget do not answer the paper's 1e5 column
    assert report.paper_table("a2c", games, methods, cells, 50_000) == ""


def test_the_paper_table_shares_interval_is_the_differences_over_the_margin(tmp_path, monkeypatch):
    report, records = benchmark("report"), benchmark("records")
    monkeypatch.setattr(benchmark("aggregate"), "REPS", 500)
    paper = {"recurrent": (0.30, 0.1), "dcrl": (0.70, 0.1)}
    monkeypatch.setitem(report.PAPER, "a2c", ("A2C 1e5", "training return", 100_000, paper))
    games = ["MiniGrid-DoorKey-5x5-v0", "MiniGrid-LavaGapS5-v0", "MiniGrid-Empty-5x5-v0"]
    # uneven returns: the mean (not the IQM) of recurrent's 6 runs is 0.4
    scores = {"recurrent": [0.0, 0.2, 1.0], "dcrl": [0.4, 0.2, 1.0]}
    for method, values in scores.items():
        for game, value in zip(games, values, strict=True):
            for seed in (0, 1):
                _write_summary(tmp_path / "a2c" / game / method, seed, value, value)
    cells = records.load_cells(tmp_path, "a2c", games, ["recurrent", "dcrl"], 100_000, 3)
    text = report.paper_table("a2c", games, ["recurrent", "dcrl"], cells, 100_000)
    row = next(line for line in text.splitlines() if line.startswith("| recurrent"))
    cells_ = row.split(" | ")
    assert cells_[2] == "0.40 [0.40, 0.40]"  # the IQM of {0, 0, .2, .2, 1, 1} would be 0.2
    value, bounds = cells_[4].split(" [")
    low, high = (float(b) for b in bounds.rstrip("]").split(", "))
    assert float(value) == pytest.approx(0.4 / 3, abs=1e-3)
    assert low < high  # games resampled: one game of three carries the difference
    share = cells_[5].rstrip(" |")
    assert share == f"{float(value) / 0.4:.2f} [{low / 0.4:.2f}, {high / 0.4:.2f}]"


def test_the_reward_scale_run_scales_the_reward_alone_and_a_resume_keeps_it(
    tmp_path, monkeypatch, capsys
):
    import dataclasses

    from torchrl.envs import RewardScaling

    from torchrl_dcrl.envs.control import initial_statistics
    from torchrl_dcrl.training import loop, parse_args

    script = benchmark("reward_scale")
    monkeypatch.setattr(loop, "initial_statistics", loop.initial_statistics)  # undone after
    seen = {}

    def set_up(defaults, argv, prog=None, env_defaults=None):  # main, without the training
        seen["run"] = loop.setup(parse_args(argv, defaults, prog=prog, env_defaults=env_defaults))
        return 0

    monkeypatch.setattr(script, "main", set_up)
    argv = ["--factor", "0.1", "--env", "Pendulum-P-v1", "--seed", "3", "--out", str(tmp_path)]
    assert script.run(argv) == 0
    run = seen["run"]
    assert run.log_dir == tmp_path / "Pendulum-P-v1" / "dcrl_reward0.1" / "seed3"
    measured = initial_statistics("Pendulum-P-v1", gamma=run.config.gamma, seed=3)
    expected = dataclasses.replace(measured, reward_scale=0.1 * measured.reward_scale).to_dict()
    assert run.env_statistics["reward"] == pytest.approx(expected["reward"])
    assert run.env_statistics["observation"] == expected["observation"]
    assert run.env_statistics["state"] == expected["state"]
    env = run.make_env(num_envs=2, seed=0)  # the training envs' rewards times the scaled scale
    (scaling,) = [t for t in env.transform if isinstance(t, RewardScaling)]
    assert scaling.scale.item() == pytest.approx(expected["reward"])
    env.close()

    # a resume reads the scale from the checkpoint: it does not measure it again
    loop.checkpoint(run)
    monkeypatch.setattr(loop, "initial_statistics", initial_statistics)
    resumed = loop.setup(parse_args(["--resume", str(run.log_dir)], script.ppo_dcrl.DEFAULTS))
    assert resumed.env_statistics["reward"] == pytest.approx(expected["reward"])

    for flag, value in (
        ("--env", "MiniGrid-Empty-5x5-v0"),
        ("--factor", "nan"),
        ("--log-dir", "x"),
    ):
        flags = {**dict(zip(argv[::2], argv[1::2], strict=True)), flag: value}
        with pytest.raises(SystemExit):
            script.run([x for kv in flags.items() for x in kv])
        assert flag in capsys.readouterr().err  # the message names the offending flag


def test_the_pays_probe_takes_the_widest_discriminating_games_and_at_most_eight():
    pays = benchmark("pays")
    rows = {f"g{i}": pays.discriminates([0.9, 0.9 - 0.05 * i, 0.1, 0.0]) for i in range(10)}
    rows["flat"] = pays.discriminates([0.95, 0.94, 0.93, 0.92])  # saturated
    rows["none"] = pays.discriminates([0.2, 0.1, 0.0, 0.0])  # not learned, a tier-2 candidate
    chosen = pays.study_games(rows)
    assert len(chosen) == pays.MOST and "flat" not in chosen and "none" not in chosen
    spreads = [rows[g]["spread"] for g in chosen]
    assert spreads == sorted(spreads, reverse=True)
    assert rows["none"]["tier2"] and not rows["flat"]["tier2"]


def test_a_verdict_at_the_edge_of_its_interval_is_unstable_over_bootstrap_seeds(monkeypatch):
    aggregate = benchmark("aggregate")
    monkeypatch.setattr(aggregate, "REPS", 1000)  # the seeds' disagreement is checked
    # seven games where X wins a little more often than not: P near the 0.5 line
    rng = np.random.default_rng(3)
    x, y = rng.normal(0.15, 1.0, (5, 7)), rng.normal(0.0, 1.0, (5, 7))
    draws = [aggregate.improvement(x, y, seed) for seed in aggregate.BOOTSTRAP_SEEDS]
    assert len({d.value for d in draws}) == 1  # the point estimate does not resample
    assert len({round(d.low, 6) for d in draws}) > 1  # each seed draws its own interval
    verdict = aggregate.stable_verdict(draws, 0.5)
    assert verdict == aggregate.stable_verdict(list(reversed(draws)), 0.5)
    seen = {d.against(0.5) for d in draws}
    assert (verdict == "level (unstable)") == (len(seen) > 1)


def test_an_unpaired_difference_resamples_each_methods_runs_on_their_own(monkeypatch):
    aggregate = benchmark("aggregate")
    monkeypatch.setattr(aggregate, "REPS", 2000)
    x = np.array([[1.0], [2.0], [3.0]])
    y = x + 0.1  # paired by row (by seed), every difference is -0.1: a point interval
    within, _ = aggregate.paired_difference(x, y)
    assert within.low == pytest.approx(-0.1) and within.high == pytest.approx(-0.1)
    unpaired = aggregate.unpaired_difference(x, y)
    assert unpaired.value == pytest.approx(-0.1)
    # each method's mean of 3 runs, resampled on its own, ranges over [1, 3] (or [1.1, 3.1]):
    # the difference's interval is as wide as two independent samples of spread 1 make it
    assert unpaired.low < -0.9 and unpaired.high > 0.7


def test_p_across_games_on_one_game_is_riables_p_within_it(monkeypatch):
    aggregate = benchmark("aggregate")
    monkeypatch.setattr(aggregate, "REPS", 4000)
    # one game: resampling games changes nothing, so the interval is rliable's stratified
    # independent bootstrap of the runs (another random stream: equal to Monte Carlo error)
    rng = np.random.default_rng(0)
    x, y = rng.normal(0.3, 1.0, (6, 1)), rng.normal(0.0, 1.0, (6, 1))
    ours, theirs = aggregate.improvement_across_games(x, y), aggregate.improvement(x, y)
    assert ours.value == pytest.approx(theirs.value)
    assert ours.low == pytest.approx(theirs.low, abs=0.03)
    assert ours.high == pytest.approx(theirs.high, abs=0.03)
    # many games that disagree: resampling the games widens the interval
    x = np.concatenate([rng.normal(1, 0.1, (6, 4)), rng.normal(-1, 0.1, (6, 4))], axis=1)
    y = np.zeros_like(x)
    across, within = aggregate.improvement_across_games(x, y), aggregate.improvement(x, y)
    assert across.high - across.low > 2 * (within.high - within.low)


def test_the_trunks_study_judges_each_layout_against_its_own_methods_separate_networks(tmp_path):
    trunks = benchmark("trunks")
    games = benchmark("suites").SUITES["trunks_a2c"].games
    # the separate cells are paper_a2c's own runs (suites.SHARED); dcrl-all beats DCRL's
    # separate networks on every game and seed, dcrl-critics ties it, uaac-all is 0.1 below
    # UAAC on 5 games of 8 and above on 3: P = 0.375, whose interval over resampled games
    # reaches above 0.5 (level) while runs within games alone would call it worse
    values = {("paper_a2c", "dcrl"): 0.5, ("paper_a2c", "uaac"): 0.6}
    for game_index, game in enumerate(games):
        below = -0.1 if game_index < 5 else 0.1
        cells = {
            **values,
            ("trunks_a2c", "dcrl-all"): 0.7,
            ("trunks_a2c", "dcrl-critics"): 0.5,
            ("trunks_a2c", "uaac-all"): 0.6 + below,
        }
        for (suite, method), value in cells.items():
            for seed in (0, 1, 2):
                _write_summary(tmp_path / suite / game / method, seed, value, value)
    found = trunks.rows(tmp_path, None, ["trunks_a2c"])
    by_layout = {r["layout"]: r for r in found}
    assert {r["layout"]: r["separate"] for r in found} == {
        "dcrl-critics": "dcrl", "dcrl-all": "dcrl", "uaac-all": "uaac"
    }  # fmt: skip
    verdicts = [trunks.verdict_of(by_layout[k]) for k in ("dcrl-all", "dcrl-critics", "uaac-all")]
    assert verdicts == ["better", "level", "level"]
    p = by_layout["uaac-all"]["p"][0]
    assert p.value == pytest.approx(0.375) and p.low < 0.5 < p.high
    x = np.array([[0.5 if i < 5 else 0.7 for i in range(8)]] * 3)
    assert benchmark("aggregate").improvement(x, np.full((3, 8), 0.6)).against(0.5) == "worse"
    text = trunks.table(found)
    row = next(line for line in text.splitlines() if "`dcrl-all`" in line)
    assert "| `dcrl` | 3 x 8 | **better** | 1.000 [1.000, 1.000] | 1.000-1.000 |" in row
    assert row.endswith("| +0.200 [+0.200, +0.200] |")
    # a layout without runs is left out, and at two seeds there is no verdict
    for path in tmp_path.glob("trunks_a2c/*/dcrl-critics"):
        shutil.rmtree(path)
    for path in tmp_path.glob("trunks_a2c/*/dcrl-all/seed2"):
        shutil.rmtree(path)
    found = trunks.rows(tmp_path, None, ["trunks_a2c"])
    assert [r["layout"] for r in found] == ["dcrl-all", "uaac-all"]
    assert trunks.verdict_of(found[0]) == "-"
    # a layout with runs on some games only is listed as incomplete, not dropped nor judged
    for path in tmp_path.glob(f"trunks_a2c/{games[0]}/uaac-all"):
        shutil.rmtree(path)
    found = trunks.rows(tmp_path, None, ["trunks_a2c"])
    assert "| 0 x 8 | incomplete: runs on 7 of 8 games |" in trunks.table(found)


def _a2c_run(suite: str, game: str, method: str, seed: int, frames: int = 100_000):
    """One run of an A2C suite at view 3, and its whole config as a dict."""
    suites = benchmark("suites")
    [run] = suites.runs_of(suite, [game], [method], [seed], frames, 3)
    base = {**suites.a2c_defaults(), "total_frames": frames, "agent_view_size": 3}
    return run, dataclasses.asdict(run.config(base, Path("/runs")))


def test_the_conditioning_study_reads_each_existing_run_from_the_suite_that_has_it():
    # the default's DCRL on a probed game is the probe's run, on DistShift1 paper_27's; UAAC at
    # its tuned conditioning on DistShift1 is paper_27_tuned's; a cell no suite holds is its own
    # and every shared cell's config is its home run's, field for field
    suites = benchmark("suites")
    probed, known = suites.PAYS_CANDIDATES[0], "MiniGrid-DistShift1-v0"
    for game, method, expected in (
        (probed, "dcrl-scale_layer", ("pays_probe", "dcrl")),
        (known, "dcrl-scale_layer", ("paper_27", "dcrl")),
        (known, "recurrent-scale_layer", ("paper_27", "recurrent")),
        (known, "uaac-raw_layer", ("paper_27_tuned", "uaac")),
        (known, "recurrent-scale_none", ("paper_27_tuned", "recurrent")),
        (probed, "uaac-raw_layer", ("pays_conditioning", "uaac-raw_layer")),
        (known, "aac-raw_none", ("pays_conditioning", "aac-raw_none")),
    ):
        assert suites.home("pays_conditioning", method, 100_000, 3, game) == expected, method
        mine, a = _a2c_run("pays_conditioning", game, method, 1)
        theirs, b = _a2c_run(expected[0], game, expected[1], 1)
        assert mine.name == theirs.name
        assert a == b, method
    # at another budget nothing is shared
    assert suites.home("pays_conditioning", "dcrl-scale_layer", 300_000, 3, probed) == (
        "pays_conditioning", "dcrl-scale_layer"
    )  # fmt: skip


def test_the_study_games_are_the_probes_choice_and_none_before_the_probe_is_done(tmp_path):
    pays, suites = benchmark("pays"), benchmark("suites")
    records = ROOT / "benchmarks" / "records"
    probe = suites.SUITES["pays_probe"]
    benchmark("records").restore(
        records, tmp_path, "pays_probe", probe.games, list(probe.methods), probe.frames, 3
    )
    rows = pays.probe_rows(tmp_path)
    done = len(rows) == len(suites.PAYS_CANDIDATES) and all(r["complete"] for r in rows.values())
    assert suites.PAYS_GAMES == (pays.study_games(rows) if done else [])
    tier2 = [g for g, r in rows.items() if done and len(pays.study_games(rows)) < 6 and r["tier2"]]
    assert suites.PAYS_TIER2 == tier2 == suites.SUITES["pays_probe_3e5"].games
    assert suites.SUITES["pays_conditioning"].games == suites.PAYS_GAMES + pays.KNOWN
    assert suites.SUITES["trunks_pays"].games == suites.PAYS_GAMES
    # tier 2's games are its probe's choice, none before it is done, and part 2 runs them at 3e5
    tier2_probe = suites.SUITES["pays_probe_3e5"]
    benchmark("records").restore(
        records, tmp_path, "pays_probe_3e5", tier2_probe.games, list(tier2_probe.methods),
        tier2_probe.frames, 3,
    )  # fmt: skip
    tier2_rows = pays.probe_rows(tmp_path, name="pays_probe_3e5")
    assert suites.PAYS_GAMES_3E5 == pays.tier2_games(rows, tier2_rows)
    assert suites.SUITES["pays_conditioning_3e5"].games == suites.PAYS_GAMES_3E5
    assert suites.SUITES["pays_conditioning_3e5"].frames == tier2_probe.frames == 300_000


def test_tier_2_adds_the_games_that_discriminate_at_3e5_once_every_candidate_is_probed(
    tmp_path,
):
    pays, suites = benchmark("pays"), benchmark("suites")
    first, second = suites.PAYS_TIER2
    # at 1e5 three games discriminate: room for five more of tier 2's
    rows = {f"g{i}": pays.discriminates([0.9, 0.9, 0.1, 0.0]) for i in range(3)}
    for game, values in ((first, (0.6, 0.1)), (second, (0.9, 0.85))):
        for m in suites.PAYS_PROBE_METHODS:
            for seed, v in enumerate(values):
                _write_summary(tmp_path / "pays_probe_3e5" / game / m, seed, v, 0)
    tier2 = pays.probe_rows(tmp_path, name="pays_probe_3e5")
    # the first learns and splits (0.6 against 0.1); the second is saturated (0.85 >= 0.8 x 0.9)
    assert tier2[first]["discriminates"] and tier2[second]["saturated"]
    assert pays.tier2_games(rows, tier2) == [first]
    # with the 1e5 games at the most, tier 2 adds none
    full = {f"g{i}": pays.discriminates([0.9, 0.9, 0.1, 0.0]) for i in range(pays.MOST)}
    assert pays.tier2_games(full, tier2) == []
    # one run missing: no tier-2 game yet, and the table says the tier is incomplete
    (tmp_path / "pays_probe_3e5" / second / "dcrl" / "seed1" / "summary.json").unlink()
    tier2 = pays.probe_rows(tmp_path, name="pays_probe_3e5")
    assert pays.tier2_games(rows, tier2) == []


def test_the_probe_table_adds_tier_2s_games_widest_first_to_the_study(tmp_path):
    pays, suites = benchmark("pays"), benchmark("suites")
    first, second = suites.PAYS_TIER2
    # every 1e5 candidate probed, two discriminate, and the two tier-2 candidates are called
    rows = {g: pays.discriminates([0.0, 0.0, 0.0, 0.0]) for g in suites.PAYS_CANDIDATES}
    rows |= {g: pays.discriminates([0.1, 0.1, 0.2, 0.0]) for g in (first, second)}
    rows |= {g: pays.discriminates([0.9, 0.9, 0.1, 0.0]) for g in suites.PAYS_CANDIDATES[:2]}
    for r in rows.values():
        r.update(complete=True, runs=4, scores={"uaac": [0.0, 0.0], "dcrl": [0.0, 0.0]})
    # at 3e5 both discriminate, the second wider (0.9 - 0.0 against 0.6 - 0.1)
    for game, (high, low) in ((first, (0.6, 0.1)), (second, (0.9, 0.0))):
        for m in suites.PAYS_PROBE_METHODS:
            for seed, v in enumerate((high, low)):
                _write_summary(tmp_path / "pays_probe_3e5" / game / m, seed, v, 0)
    tier2 = pays.probe_rows(tmp_path, name="pays_probe_3e5")
    assert pays.tier2_games(rows, tier2) == [second, first]
    text = pays.probe_table(rows, tier2)
    assert "2 of 2 tier-2 candidates join the study at 3e5 frames." in text
    games = [*suites.PAYS_CANDIDATES[:2], second, first, *pays.KNOWN]
    assert f"The study's games: {', '.join(games)} (DistShift1" in text
    # with one tier-2 run missing the other is not chosen yet, and says why
    (tmp_path / "pays_probe_3e5" / first / "uaac" / "seed1" / "summary.json").unlink()
    text = pays.probe_table(rows, pays.probe_rows(tmp_path, name="pays_probe_3e5"))
    assert "Tier 2 not complete: 7 of 8 runs." in text
    assert "| discriminates; the tier is not complete |" in text
    assert f"The study's games: {', '.join([*suites.PAYS_CANDIDATES[:2], *pays.KNOWN])} (" in text


def test_a_tier_2_games_part_2_cells_run_at_3e5_and_its_default_is_the_tier_2_probes():
    game = benchmark("suites").PAYS_TIER2[0]
    mine, a = _a2c_run("pays_conditioning_3e5", game, "dcrl-scale_layer", 1, 300_000)
    theirs, b = _a2c_run("pays_probe_3e5", game, "dcrl", 1, 300_000)
    assert mine.name == theirs.name == f"pays_probe_3e5/{game}/dcrl/seed1"
    assert a == b and a["total_frames"] == 300_000
    own, config = _a2c_run("pays_conditioning_3e5", game, "uaac-raw_none", 0, 300_000)
    assert own.name == f"pays_conditioning_3e5/{game}/uaac-raw_none/seed0"
    assert (config["grid_coding"], config["embedding_norm"], config["algo"]) == (
        "raw",
        "none",
        "uaac",
    )


def test_part_2s_interim_reading_is_dcrl_minus_uaac_under_two_conditionings_once_complete():
    pays = benchmark("pays")
    from types import SimpleNamespace as Run

    def cell(*values):
        return [Run(seed=s, summary={"train_return": v}) for s, v in enumerate(values)]

    # two games, seeds 0-2, no run on both sides of 0.5 in a cell: DCRL - UAAC is
    # (0.4 + 0.2) / 2 = 0.3 under raw_none and (0.0 + -0.1) / 2 = -0.05 under scale_layer
    cells = {}
    for game, (raw, scaled) in {"a": (0.4, 0.0), "b": (0.2, -0.1)}.items():
        cells[game, "uaac-raw_none"] = cell(0.1, 0.1, 0.1)
        cells[game, "dcrl-raw_none"] = cell(*[0.1 + raw] * 3)
        cells[game, "uaac-scale_layer"] = cell(0.3, 0.3, 0.3)
        cells[game, "dcrl-scale_layer"] = cell(*[0.3 + scaled] * 3)
    text = pays.interim_reading(cells, ["a", "b"])
    row = next(line for line in text.splitlines() if line.startswith("| DCRL minus UAAC"))
    scaled, raw = row.split(" | ")[1:3]
    assert scaled.startswith("-0.050 [-0.100, +0.000]")
    assert raw.startswith("+0.300 [+0.200, +0.400]")
    assert "split by these cells: none" in text
    # each game's row: its means and successes, UAAC then DCRL under each conditioning
    assert "| a | 3 | 0.300 (0/3) | 0.300 (0/3) | 0.100 (0/3) | 0.500 (3/3) |" in text
    # a run on each side of 0.5 makes game a split: seeds 3-4 are then needed in its cells
    cells["a", "dcrl-raw_none"] = cell(0.9, 0.1, 0.1)
    assert pays.interim_reading(cells, ["a", "b"]) == (
        "Interim reading not yet drawn: 4 of its cells lack seeds, 8 runs in all."
    )


def test_part_2s_insurance_reading_reads_dcrl_and_uaac_under_every_conditioning():
    pays = benchmark("pays")
    from types import SimpleNamespace as Run

    def cell(value, seeds=3):
        return [Run(seed=s, summary={"train_return": value}) for s in range(seeds)]

    # UAAC scores 0.4, 0.3, 0.35, 0.1 in both games (worst: raw_none); DCRL the same but
    # 0.3 (game a) and 0.2 (game b) under raw_none, its worst too, at 0.25 over the games
    conds = ["scale_layer", "scale_none", "raw_layer", "raw_none"]
    uaac = dict(zip(conds, (0.4, 0.3, 0.35, 0.1), strict=True))
    cells = {}
    for game, raw in {"a": 0.3, "b": 0.2}.items():
        for c in conds:
            cells[game, f"uaac-{c}"] = cell(uaac[c])
            cells[game, f"dcrl-{c}"] = cell(raw if c == "raw_none" else uaac[c])
    text = pays.insurance_reading(cells, ["a", "b"])
    assert "| dcrl | 0.400 | 0.300 | 0.350 | 0.250 | 0.325 | 0.250 (`raw_none`) |" in text
    assert "| uaac | 0.400 | 0.300 | 0.350 | 0.100 | 0.288 | 0.100 (`raw_none`) |" in text
    row = next(line for line in text.splitlines() if line.startswith("| DCRL minus UAAC"))
    values = row.split(" | ")[1:]
    # raw_none: games resampled, each game's difference is 0.2 or 0.1
    assert values[3].startswith("+0.150 [+0.100, +0.200]") and "**better**" in values[3]
    # worst against worst: DCRL's worst is raw_none on every resample, 0.3 or 0.2 or between
    assert values[5].startswith("+0.150 [+0.100, +0.200]") and "**better**" in values[5]
    assert values[0].startswith("+0.000 [+0.000, +0.000]") and "**level**" in values[0]
    assert "The insurance hypothesis **holds**" in text
    # DCRL level with UAAC under raw_none: the hypothesis does not hold
    for game in "ab":
        cells[game, "dcrl-raw_none"] = cell(0.1)
    assert "The insurance hypothesis **does not hold**" in pays.insurance_reading(cells, "ab")
    # a cell short of a seed: not drawn, and it says how many runs it lacks
    cells["b", "uaac-raw_layer"] = cell(0.35, seeds=1)
    assert pays.insurance_reading(cells, ["a", "b"]) == (
        "Insurance reading not yet drawn: 1 of its cells lack seeds, 2 runs in all."
    )


def test_the_todo_lists_each_lacking_run_once_in_the_pages_order(tmp_path):
    pays, suites = benchmark("pays"), benchmark("suites")
    games, dials = suites.SUITES["pays_conditioning"].games, suites.SUITES["pays_dials"].games
    runs = pays.todo(tmp_path)
    # nothing recorded: part 2's 16 cells x 6 games x 3 seeds; each dial's 3 other levels x 2
    # methods x 3 games x 3 seeds (its neutral cells are part 2's); the views' two wider views;
    # then the one changes on DistShift1, seeds 0-4: two scale-10 cells, one at beta 0.8 and
    # one without the clip
    ones = [f"--suite pays_dials --games {pays.ONE_CHANGE_GAME} --methods {m}-scale=10 --seeds {s}"
            for m in ("uaac", "dcrl") for s in range(5)]  # fmt: skip
    ones += [f"--suite {suite} --games {pays.ONE_CHANGE_GAME} --methods {key} --seeds {s}"
             for suite, key in (("pays_beta", pays.BETA_CELL), ("pays_noclip", pays.NOCLIP_CELL))
             for s in range(5)]  # fmt: skip
    assert runs[-20:] == ones
    runs = runs[:-20]
    assert len(runs) == 16 * len(games) * 3 + 4 * 3 * 2 * len(dials) * 3 + 2 * 2 * len(dials) * 3
    assert len(set(runs)) == len(runs)
    cells = [line.split(" --methods ")[1].split(" ")[0] for line in runs]
    # step (c1): DCRL and UAAC under every conditioning, then (c2), then the dials, the views
    step = [1 if c.split("-")[0] in ("dcrl", "uaac") else 2 for c in cells[: 16 * len(games) * 3]]
    assert step == sorted(step) and step.count(1) == 8 * len(games) * 3
    assert cells[16 * len(games) * 3].startswith("dcrl-noise=") and cells[-1].endswith("view7")
    assert runs[0].endswith("--seeds 0") and runs[0].startswith("--suite pays_conditioning ")
    # a run that exists is not listed; one on both sides of 0.5 splits its game: seeds 3-4
    for seed, value in enumerate((0.9, 0.1, 0.9)):
        _write_summary(tmp_path / "pays_view" / dials[0] / "dcrl-view5", seed, value, 0)
    after = pays.todo(tmp_path)[:-15]
    view_runs = [line for line in after if line.startswith("--suite pays_view")]
    assert f"--suite pays_view --games {dials[0]} --methods dcrl-view5 --seeds 0" not in after
    assert f"--suite pays_view --games {dials[0]} --methods dcrl-view5 --seeds 3" in after
    # the split game's six view cells get seeds 3-4, the two 3x3 ones (the probe's cells)
    # too: part 2 lists their seeds 0-2 only, as its cells split no game
    assert len(view_runs) == 2 * 2 * len(dials) * 3 - 3 + 6 * 2
    assert f"--suite pays_view --games {dials[0]} --methods dcrl --seeds 4" in view_runs
    assert f"--suite pays_view --games {dials[0]} --methods dcrl --seeds 0" not in view_runs


def test_part_2s_bootstrap_rechooses_each_methods_worst_conditioning_on_every_resample():
    pays = benchmark("pays")
    # one game, two seeds: a resample draws each seed index from {0, 1}, the same for every
    # cell. The baseline's conditioning a has runs (0, 1), b (0.5, 0.5): its worst is 0 on a
    # quarter of the resamples (a drew seed 0 twice) and 0.5 on the rest; DCRL is 1 throughout.
    # Worst against worst is then 1 or 0.5, so its interval is [0.5, 1]; were the worst fixed
    # at the point estimate's choice (a, tied with b at 0.5), it would reach down to 0.
    per_game = [np.array([[1.0, 1.0], [1.0, 1.0], [0.0, 1.0], [0.5, 0.5]])]
    found = pays.conditioning_bootstrap(per_game, ["dcrl", "uaac"], ["a", "b"])
    worst = found["uaac worst"]
    assert worst[0].value == pytest.approx(0.5)
    assert all((e.low, e.high) == (0.5, 1.0) for e in worst)
    assert found["uaac a"][0].low == 0.0 and found["uaac a"][0].high == 1.0


def test_part_2_draws_nothing_until_every_cell_has_its_games_seeds(tmp_path):
    # seeds 0-2 everywhere is complete for a plain game; a split game needs 0-4 in every cell
    pays, suites = benchmark("pays"), benchmark("suites")
    from types import SimpleNamespace as Run

    keys = [f"{m}-{c}" for m in suites.PAYS_METHODS for c in suites.CONDITIONINGS]
    cells = {
        ("g", k): [Run(seed=s, summary={"train_return": 0.5}) for s in (0, 1, 2)] for k in keys
    }
    assert "1 games, 3 seeds a game" in pays.conditioning_tables(cells, ["g"])
    text = pays.conditioning_tables(cells, ["g"], split=["g"])
    assert text == (
        "Incomplete: 16 cells lack seeds, 32 runs in all (first: g/recurrent-scale_layer: "
        "seeds 3, 4)."
    )
    cells["g", keys[5]] = cells["g", keys[5]][:2]  # one cell without seed 2
    text = pays.conditioning_tables(cells, ["g"])
    assert text == f"Incomplete: 1 cells lack seeds, 1 runs in all (first: g/{keys[5]}: seeds 2)."


def test_the_within_games_interval_keeps_the_games_and_resamples_their_runs():
    pays = benchmark("pays")
    # two games: DCRL +1 on one, 0 on the other, no spread within either. Games resampled,
    # the mean difference is 0, 0.5 or 1; within games it is 0.5 on every resample
    per_game = [np.array([[1.0, 1.0, 1.0], [0.0, 0.0, 0.0]]), np.zeros((2, 3))]
    found = pays.conditioning_bootstrap(per_game, ["dcrl", "uaac"], ["c"])["uaac c"]
    assert [e.unit for e in found] == ["games and runs"] * 5 + ["runs within games"]
    assert (found[0].low, found[0].high) == (0.0, 1.0)
    assert (found[-1].low, found[-1].high) == (0.5, 0.5)


def test_part_2s_bootstrap_matches_rliables_task_bootstrap_and_never_reads_padding():
    pays, aggregate = benchmark("pays"), benchmark("aggregate")
    rng = np.random.RandomState(3)
    x, y = rng.uniform(size=(3, 6)), rng.uniform(size=(3, 6))  # (seeds, games)
    per_game = [np.stack([x[:, g], y[:, g]]) for g in range(6)]
    mine = pays.conditioning_bootstrap(per_game, ["dcrl", "uaac"], ["c"])["uaac c"][0]
    theirs = aggregate.paired_difference(x, y)[1]  # rliable, games and runs
    assert mine.value == pytest.approx(theirs.value)
    assert mine.low == pytest.approx(theirs.low, abs=0.015)
    assert mine.high == pytest.approx(theirs.high, abs=0.015)
    # games with 3 and with 5 seeds: every resampled mean of an all-ones cell is exactly 1
    ragged = [np.ones((2, 3)), np.ones((2, 5)), np.ones((2, 3))]
    assert np.array_equal(pays._cell_means(ragged, seed=0, reps=500), np.ones((500, 2)))


def test_part_3_reads_each_dial_from_the_default_up_and_calls_a_growing_margin(tmp_path):
    pays, suites = benchmark("pays"), benchmark("suites")
    games = suites.PAYS_CANDIDATES[:2]  # probed games: the neutral level is the probe's run
    # DCRL holds 0.8 along the noise dial; UAAC falls 0.8, 0.6, 0.4, 0.2 (seeds +-0.01)
    for game in games:
        for seed in (0, 1, 2):
            jitter = 0.01 * (seed - 1)
            for m, value in (("dcrl", 0.8), ("uaac", 0.8)):
                _write_summary(tmp_path / "pays_probe" / game / m, seed, value + jitter, 0)
            for i, level in enumerate(suites.DIAL_LEVELS["noise"], start=1):
                for m, value in (("dcrl", 0.8), ("uaac", 0.8 - 0.2 * i)):
                    cell = tmp_path / "pays_dials" / game / f"{m}-noise={level}"
                    _write_summary(cell, seed, value + jitter, 0)
    text = pays.dial_report(tmp_path, tmp_path / "dials.png", games=games)
    assert "`distractors`: Incomplete: 12 cells lack seeds, 36 runs in all (first: " in text
    rows = [line for line in text.splitlines() if line.startswith("| ")]
    assert rows[1].startswith("| neutral | 0.800 [0.79") and "| +0.000 [+0.000, +0.000]" in rows[1]
    assert "**level**; within [+0.000, +0.000] |" in rows[1] and "**better**; within" in rows[4]
    assert rows[4].startswith("| 1.0 | 0.800 [0.79") and "| 0.200 [0.19" in rows[4]
    assert "| +0.600 [+0.600, +0.600]" in rows[4]  # paired by seed: the jitter cancels
    assert rows[5].startswith("| slope per level | | | +0.200 [+0.200, +0.200]")
    # each game's row along the dial: DCRL then UAAC at each level, means and successes
    assert f"| {games[0]} | 3 | 0.800 (3/3) | 0.800 (3/3) | 0.800 (3/3) | 0.600 (3/3) " in text
    assert text.count(f"| {games[1]} | 3 | ") == 1  # one dial complete: one row a game
    # a run below 0.5 beside runs above it splits the game: the dial then waits for seeds 3-4
    _write_summary(tmp_path / "pays_dials" / games[0] / "dcrl-noise=1.0", 2, 0.1, 0)
    text = pays.dial_report(tmp_path, games=games)
    assert (
        f"`noise`: Incomplete: 8 cells lack seeds, 16 runs in all (first: {games[0]}/dcrl:" in text
    )
    assert (tmp_path / "dials.png").read_bytes()[:4] == b"\x89PNG"


def test_the_scale_dial_runs_without_the_layernorm_from_part_2s_scale_none_cells():
    # the LayerNorm undoes a scale (tests/test_dials.py), so the scale dial's cells and its
    # neutral level are scale_none's; the other dials keep the default and the probe's runs
    game = benchmark("suites").PAYS_DIAL_GAMES[0]
    _, scaled = _a2c_run("pays_dials", game, "dcrl-scale=10", 0)
    _, noisy = _a2c_run("pays_dials", game, "dcrl-noise=0.3", 0)
    assert scaled["embedding_norm"] == "none" and scaled["state_dial"] == "scale=10"
    assert noisy["embedding_norm"] == "layer"
    neutral, a = _a2c_run("pays_dials", game, "uaac-scale_none", 2)
    theirs, b = _a2c_run("pays_conditioning", game, "uaac-scale_none", 2)
    assert neutral.name == theirs.name == f"pays_conditioning/{game}/uaac-scale_none/seed2"
    assert a == b and a["embedding_norm"] == "none" and a["state_dial"] == ""
    # a scaled cell differs from its neutral one (same method, same seed) by the dial alone
    _, c = _a2c_run("pays_dials", game, "dcrl-scale_none", 0)
    differ = {k for k in c if c[k] != scaled[k]} - {"log_dir"}
    assert differ == {"state_dial"}, differ
    pays = benchmark("pays")
    assert pays._dial_cells("scale")[0] == "dcrl-scale_none"
    assert pays._dial_cells("noise")[0] == "dcrl"


def test_part_4_reads_each_view_from_its_own_cell_and_the_default_at_view_3(tmp_path):
    pays, suites = benchmark("pays"), benchmark("suites")
    games = suites.PAYS_CANDIDATES[:2]
    # the margin shrinks as the view widens: +0.3 at 3x3, +0.1 at 5x5, 0 at 7x7
    margins = {3: 0.3, 5: 0.1, 7: 0.0}
    for game in games:
        for seed in (0, 1, 2):
            for view, margin in margins.items():
                for m, value in (("dcrl", 0.5 + margin), ("uaac", 0.5)):
                    cell = (
                        tmp_path / "pays_probe" / game / m if view == 3
                        else tmp_path / "pays_view" / game / f"{m}-view{view}"
                    )  # fmt: skip
                    _write_summary(cell, seed, value + 0.01 * seed, 0)
    text = pays.view_report(tmp_path, games=games)
    rows = {line.split(" | ")[0]: line for line in text.splitlines() if line.startswith("| ")}
    assert (
        rows["| 3x3"].startswith("| 3x3 | 0.810 ") and "| +0.300 [+0.300, +0.300]" in rows["| 3x3"]
    )
    assert "**level**; within" in rows["| 7x7"]
    assert rows["| view 3 minus view 7"].startswith("| view 3 minus view 7 | | | +0.300")
    assert "**better**" in rows["| view 3 minus view 7"]
    # each game's row: DCRL then UAAC at each view, the mean over seeds and the successes
    assert rows[f"| {games[0]}"] == (
        f"| {games[0]} | 3 | 0.810 (3/3) | 0.510 (3/3) | 0.610 (3/3) | 0.510 (3/3) "
        "| 0.510 (3/3) | 0.510 (3/3) |"
    )
    # a view cell with runs on both sides of 0.5 splits its game: every cell of that game
    # then needs seeds 3-4 (the common protocol) before the table is drawn
    _write_summary(tmp_path / "pays_view" / games[1] / "uaac-view7", 1, 0.1, 0)
    assert pays.view_report(tmp_path, games=games) == (
        f"Incomplete: 6 cells lack seeds, 12 runs in all (first: {games[1]}/dcrl: seeds 3, 4)."
    )
    [run] = suites.runs_of("pays_view", [games[0]], ["dcrl-view5"], [0], 100_000, 3)
    assert run.name == f"pays_view/{games[0]}/dcrl-view5/seed0"
    assert ("agent_view_size", 5) in run.overrides


def test_the_dial_games_are_the_probes_choice_and_none_before_the_probe_is_done(tmp_path):
    pays, suites = benchmark("pays"), benchmark("suites")
    probe = suites.SUITES["pays_probe"]
    benchmark("records").restore(
        ROOT / "benchmarks" / "records", tmp_path, "pays_probe", probe.games,
        list(probe.methods), probe.frames, 3,
    )  # fmt: skip
    rows = pays.probe_rows(tmp_path)
    done = len(rows) == len(suites.PAYS_CANDIDATES) and all(r["complete"] for r in rows.values())
    assert suites.PAYS_DIAL_GAMES == (pays.dial_games(rows) if done else [])
    assert suites.SUITES["pays_dials"].games == suites.SUITES["pays_view"].games


def test_the_tiger_report_reads_the_slope_of_dcrls_margin_over_the_exact_spread(tmp_path):
    tiger, suites = benchmark("tiger"), benchmark("suites")
    records = tmp_path / "records"
    spreads = [0.9, 0.5, 0.3, 0.1, 0.0]  # falling with the accuracy
    for game, spread in zip(suites.TIGER_GAMES, spreads, strict=True):
        for method, value in (("dcrl", 0.2 + 0.5 * spread), ("uaac", 0.2)):
            for seed in range(5):
                cell = tmp_path / "pays_tiger" / game / method
                _write_summary(cell, seed, value + 0.01 * seed, value)
                figures = {
                    "spread": spread,
                    "steps": 1.0,
                    "value": 0.25,
                    "snr_dual_minus_oracle": [0.01, 0.0, 0.02],
                }
                target = records / "pays_tiger" / game / method / f"seed{seed}" / "exact.json"
                target.parent.mkdir(parents=True)
                target.write_text(json.dumps(figures))
    text = tiger.report(tmp_path, records)
    rows = [line for line in text.splitlines() if line.startswith("| 0.5 |")]
    assert rows == [
        "| 0.5 | 0.9000 | 0.670 | 0.220 | +0.450 [+0.450, +0.450] **better** | +0.0100 |"
    ]
    assert "| 1.0 | 0.0000 | 0.220 | 0.220 | +0.000 [+0.000, +0.000] **level** |" in text
    assert "over the exact spread: +0.500 [+0.500, +0.500]" in text and "**better**." in text
    # the diagnosis: the one-change cell (DCRL without the clip) 0.1 above DCRL at every accuracy
    for game in suites.TIGER_GAMES:
        for seed in range(5):
            value = 0.3 + 0.01 * seed
            _write_summary(tmp_path / "pays_tiger" / game / "dcrl_noclip", seed, value, value)
    dcrl = {g: 0.2 + 0.5 * x for g, x in zip(suites.TIGER_GAMES, spreads, strict=True)}
    text = tiger.diagnosis(tmp_path, records)
    for game, accuracy in zip(suites.TIGER_GAMES, suites.TIGER_ACCURACIES, strict=True):
        d = 0.3 - dcrl[game]
        assert f"| {accuracy} | {d:+.3f} [{d:+.3f}, {d:+.3f}] **" in text
    assert "| 0.5 | dcrl | 5 | 0.670 | 0.250 | 1.00 | 0.900 |" in text  # summaries, exact.json
    (records / "pays_tiger" / suites.TIGER_GAMES[2] / "uaac" / "seed4" / "exact.json").unlink()
    assert tiger.report(tmp_path, records).startswith(
        "Runs done, not measured yet (`--measure`): Tiger-0.7-v0/uaac."
    )


def test_a_tiger_run_is_measured_from_its_checkpoint(tmp_path):
    tiger = benchmark("tiger")
    run = tmp_path / "run"
    result = subprocess.run(
        [sys.executable, "recipes/a2c_dcrl.py", "--env", "Tiger-0.7-v0", "--algo", "dcrl",
         "--total-frames", "1024", "--threads", "1", "--no-progress", "--log-dir", str(run)],
        capture_output=True, text=True, timeout=600, cwd=ROOT,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-2000:]
    figures = tiger.measure_run(run)
    assert 0.0 <= figures["spread"] <= 1.0 and 1.0 <= figures["steps"] <= 8.0
    assert set(figures["snr"]) == {"oracle", "dual", "standard"}


def test_the_distshift1_one_change_reading_splits_hurting_from_carrying_raw_codes_fall():
    pays = benchmark("pays")
    from types import SimpleNamespace as Run

    def cell(*values):
        return [Run(seed=s, summary={"train_return": v}) for s, v in enumerate(values)]

    game = pays.ONE_CHANGE_GAME
    # DCRL: 0.9 under scale_none, 0 under raw_none and at scale 10 (every seed): the scale
    # alone takes all of it, -0.9 on every resample. UAAC: 0.6 in all three cells.
    cells = {
        (game, "dcrl-scale_none"): cell(*[0.9] * 5),
        (game, "dcrl-raw_none"): cell(*[0.0] * 5),
        (game, "dcrl-scale=10"): cell(*[0.0] * 5),
        (game, "uaac-scale_none"): cell(*[0.6] * 5),
        (game, "uaac-raw_none"): cell(*[0.6] * 5),
        (game, "uaac-scale=10"): cell(*[0.6] * 5),
        ("another game", "dcrl-scale=10"): cell(0.5),  # not read
    }
    # the one change: each scale-10 run's config is its part-2 scale_none run's but the dial
    for m in ("dcrl", "uaac"):
        _, scaled = _a2c_run("pays_dials", game, f"{m}-scale=10", 3)
        run, neutral = _a2c_run("pays_conditioning", game, f"{m}-scale_none", 3)
        assert run.name == f"pays_conditioning/{game}/{m}-scale_none/seed3"
        differ = {k for k in scaled if scaled[k] != neutral[k]} - {"log_dir"}
        assert differ == {"state_dial"} and scaled["state_dial"] == "scale=10", differ
    text = pays.one_change_reading(cells)
    rows = {line.split(" | ")[0]: line for line in text.splitlines() if line.startswith("| ")}
    assert rows["| dcrl"] == (
        "| dcrl | 0.900 (5/5) | 0.000 (0/5) | 0.000 (0/5) | -0.900 [-0.900, -0.900] **worse** "
        "| -0.900 [-0.900, -0.900] **worse** |"
    )
    assert "| +0.000 [+0.000, +0.000] **level** |" in rows["| uaac"]
    assert "DCRL: the state's scale alone **carries raw codes' fall**" in text
    assert "UAAC: the state's scale alone **is not shown to hurt**" in text
    # two of five seeds still learn at scale 10 (0.6), none under raw_none: the scale hurts
    # (each seed's difference is -0.7 or -0.3, so every resample is below 0) but carries
    # less than raw codes' fall (2 successes > 0 + 1)
    cells[game, "dcrl-scale=10"] = cell(0.2, 0.2, 0.2, 0.6, 0.6)
    text = pays.one_change_reading(cells)
    assert "| 0.360 (2/5) | -0.540 [-0." in text
    assert "DCRL: the state's scale alone **hurts**" in text
    # a cell short of seed 4: not drawn
    cells[game, "uaac-raw_none"] = cell(*[0.6] * 4)
    assert pays.one_change_reading(cells) == (
        "One-change reading not yet drawn: 1 of its cells lack seeds, 1 runs in all."
    )


def _differences(one, other) -> dict:
    """The settings (but the log dir) where two run configs differ: ``{name: (one's, other's)}``."""
    return {
        k: (getattr(one, k), getattr(other, k))
        for k in vars(one)
        if getattr(one, k) != getattr(other, k) and k != "log_dir"
    }


@pytest.mark.parametrize(
    "change, header, verdicts, differ",
    [
        ("beta", "| `beta` 1/2 | `beta` 0.8 | 0.8 minus 1/2 |",
         ("A larger `beta` **insures here**", "A larger `beta` **is not shown to insure here**"),
         {"beta": (0.8, 0.5)}),
        ("noclip", "| the clip | no clip | no clip minus the clip |",
         ("**The clip carries the fall here**", "**The clip is not shown to carry the fall here**"),
         {"algo": ("dcrl_noclip", "dcrl")}),
    ],
)  # fmt: skip
def test_a_one_change_from_dcrl_at_scale_10_reads_its_cell_against_the_clipped_one(
    change, header, verdicts, differ
):
    pays, suites = benchmark("pays"), benchmark("suites")
    from types import SimpleNamespace as Run

    def cell(*values):
        return [Run(seed=s, summary={"train_return": v}) for s, v in enumerate(values)]

    reading, key = {"beta": (pays.beta_reading, pays.BETA_CELL),
                    "noclip": (pays.noclip_reading, pays.NOCLIP_CELL)}[change]  # fmt: skip
    suite = {"beta": "pays_beta", "noclip": "pays_noclip"}[change]
    game, clipped = pays.ONE_CHANGE_GAME, "dcrl-scale=10"
    # the clipped cell learns on seed 4 only, the changed one on every seed: the paired
    # differences are 0.9 x 4 and 0; a resample of five seeds draws k of the four 0.9s with
    # P(k <= 1) = 0.007 and P(k <= 2) = 0.058, so the 2.5 % quantile is 2 x 0.9 / 5 = 0.36;
    # the top, 0.9
    cells = {(game, clipped): cell(0, 0, 0, 0, 0.9), (game, key): cell(*[0.9] * 5)}
    text = reading(cells)
    assert header in text
    assert "| 0.180 (1/5) | 0.900 (5/5) | +0.720 [+0.360, +0.900] **better** |" in text
    assert text.endswith(f"{verdicts[0]} (the page's rule).")
    cells[game, key] = cell(0, 0, 0, 0, 0.9)  # learns on seed 4 only, as the clipped cell
    assert reading(cells).endswith(f"{verdicts[1]} (the page's rule).")
    del cells[game, clipped]
    assert reading(cells).endswith(
        "reading not yet drawn: 1 of its cells lack seeds, 5 runs in all."
    )
    # one change: the run's config differs from the clipped run's only where the change says
    [run] = suites.runs_of(suite, [game], [key], [0], 100_000, 3)
    [base] = suites.runs_of("pays_dials", [game], [clipped], [0], 100_000, 3)
    defaults = suites.SUITES[suite].defaults()
    assert defaults == suites.SUITES["pays_dials"].defaults()
    base_config = benchmark("suite").suite_base(suite, 100_000, 3)  # what the runs start from
    one, other = (r.config(base_config, Path("/tmp")) for r in (run, base))
    found = _differences(one, other)
    assert found == differ and one.state_dial == "scale=10"


def test_the_trunks_todo_lists_each_lacking_run_seeds_first_and_shared_cells_where_they_live(
    tmp_path,
):
    trunks, suites = benchmark("trunks"), benchmark("suites")
    games = suites.SUITES["trunks_a2c"].games
    methods = list(suites.SUITES["trunks_a2c"].methods)  # dcrl, uaac, then the three layouts
    assert methods[:2] == ["dcrl", "uaac"] and set(methods[2:]) == set(suites.TRUNK_LAYOUTS)
    runs = trunks.todo(tmp_path, ["trunks_a2c"])
    assert len(runs) == len(set(runs)) == 5 * len(games) * len(methods)
    assert runs[0] == f"--suite trunks_a2c --games {games[0]} --methods dcrl --seeds 0"
    seeds = [int(line.rsplit(" ", 1)[1]) for line in runs]
    assert seeds == sorted(seeds)  # seeds first: a queue cut short covers every game
    # the separate cells are paper_a2c's runs: one there is found; the layouts' own in trunks_a2c
    _write_summary(tmp_path / "paper_a2c" / games[1] / "dcrl", 0, 0.5, 0.5)
    _write_summary(tmp_path / "trunks_a2c" / games[1] / "dcrl-all", 0, 0.5, 0.5)
    _write_summary(tmp_path / "trunks_a2c" / games[1] / "uaac", 0, 0.5, 0.5)  # not where it lives
    unfinished = tmp_path / "trunks_a2c" / games[1] / "dcrl-critics" / "seed0"
    unfinished.mkdir(parents=True)  # a run with no summary yet is still to do
    after = trunks.todo(tmp_path, ["trunks_a2c"])
    gone = set(runs) - set(after)
    found = ("dcrl", "dcrl-all")
    assert gone == {f"--suite trunks_a2c --games {games[1]} --methods {m} --seeds 0" for m in found}
    # every line is a run suite.py would make, under the name todo looked for
    for line in after[:20]:
        _, suite, _, game, _, method, _, seed = line.split()
        (run,) = suites.runs_of(suite, [game], [method], [int(seed)], 100_000, suites.DEFAULT_VIEW)
        assert not (tmp_path / run.name / "summary.json").exists()


def test_the_trunks_one_change_reads_dcrl_all_at_half_the_value_weight_against_dcrl_all():
    trunks, suites = benchmark("trunks"), benchmark("suites")
    from types import SimpleNamespace as Run

    def cell(*values):
        return [Run(seed=s, summary={"train_return": v}) for s, v in enumerate(values)]

    game, against, key = trunks.ONE_CHANGE_GAME, trunks.ONE_CHANGE_AGAINST, suites.TRUNK_ONE_CHANGE
    # as the pays one changes' test: paired differences 0.9 x 4 and 0; a resample of five seeds
    # draws k of the four 0.9s with P(k <= 1) = 0.007 and P(k <= 2) = 0.058, so the 2.5 %
    # quantile is 2 x 0.9 / 5 = 0.36, the top 0.9
    cells = {(game, against): cell(0, 0, 0, 0, 0.9), (game, key): cell(*[0.9] * 5)}
    text = trunks.one_change_reading(cells)
    assert f"**The one change on {game}** (DCRL `all`" in text
    assert "| 0.180 (1/5) | 0.900 (5/5) | +0.720 [+0.360, +0.900] **better** |" in text
    assert text.endswith("**The value losses' weight carries the failure here** (the page's rule).")
    cells[game, key] = cell(0.9, 0, 0, 0, 0)  # learns on one seed too, another one
    text = trunks.one_change_reading(cells)
    assert "| 0.180 (1/5) | 0.180 (1/5) | +0.000 [" in text and "**level** |" in text
    assert text.endswith("is not shown to carry the failure here** (the page's rule).")
    # the second one change: its rule counts the seeds that learn at beta 0
    beta0 = suites.TRUNK_BETA0
    for values, sentence in (
        ((0.9, 0.9, 0.9, 0, 0), "**`V(h)`'s part of the advantage carries the failure here**"),
        ((0.9, 0, 0, 0, 0), "**The `V(h)` head's loss on the shared trunk carries the failure"),
        ((0, 0, 0, 0, 0.3), "**The `V(h)` head's loss on the shared trunk carries the failure"),
        ((0.9, 0.9, 0, 0, 0), "**Neither `V(h)`'s part of the advantage nor its head is shown"),
    ):
        cells[game, against] = cell(0, 0, 0, 0, 0.1)
        cells[game, beta0] = cell(*values)
        text = trunks.beta0_reading(cells)
        assert f"**The second one change on {game}**" in text, values
        assert text.splitlines()[-1].startswith(sentence), values
    # 3 of 5 learning but a difference that is not "better": neither
    cells[game, against] = cell(0.9, 0.9, 0.9, 0, 0)
    cells[game, beta0] = cell(0.9, 0.9, 0.9, 0, 0)
    assert "**Neither" in trunks.beta0_reading(cells).splitlines()[-1]
    del cells[game, key], cells[game, beta0]
    assert trunks.one_change_reading(cells) == (
        "The one change's reading not yet drawn: 1 of its cells lack seeds, 5 runs in all."
    )
    assert trunks.beta0_reading(cells) == (
        "The second one change's reading not yet drawn: 1 of its cells lack seeds, 5 runs in all."
    )
    # one change: the run's config differs from trunks_a2c's DCRL `all` only in critic_coeff
    [run] = suites.runs_of("trunks_one_change", [game], [key], [0], 100_000, 3)
    [base] = suites.runs_of("trunks_a2c", [game], [against], [0], 100_000, 3)
    defaults = suites.SUITES["trunks_one_change"].defaults()
    assert defaults == suites.SUITES["trunks_a2c"].defaults()
    config = {**defaults, "total_frames": 100_000}
    one, other = (r.config(config, Path("/tmp")) for r in (run, base))
    found = _differences(one, other)
    assert found == {"critic_coeff": (0.25, 0.5)} and one.trunks == "all"
    [run] = suites.runs_of("trunks_one_change", [game], [beta0], [0], 100_000, 3)
    changed = run.config(config, Path("/tmp"))
    found = _differences(changed, other)
    assert found == {"beta": (0.0, 0.5)} and changed.trunks == "all"


def test_the_hopper_one_change_reads_v_h_s_weight_against_critics_and_separate_networks():
    trunks, suites = benchmark("trunks"), benchmark("suites")
    from types import SimpleNamespace as Run

    game, change = "Hopper-P-v5", suites.TRUNK_CONTROL_ONE_CHANGE

    def cell(*returns):
        return [Run(seed=s, summary={"train_return": r}) for s, r in enumerate(returns)]

    def p_by_hand(x, y):  # P(X > Y) over every pair of runs, ties half
        return sum((a > b) + 0.5 * (a == b) for a in x for b in y) / (len(x) * len(y))

    separate, critics = (955.0, 1069.0, 1106.0), (688.0, 758.0, 899.0)
    cases = [  # the change's returns -> the rule's sentence
        ((1000.0, 1080.0, 1120.0), "carries the gap here"),  # above critics, among separate
        ((930.0, 940.0, 950.0), "carries part of the gap here"),  # above critics, below separate
        ((700.0, 800.0, 900.0), "is not shown to carry the gap here"),  # among critics
    ]
    for returns, sentence in cases:
        cells = {(game, "dcrl"): cell(*separate), (game, "dcrl-critics"): cell(*critics),
                 (game, change): cell(*returns)}  # fmt: skip
        text = trunks.control_one_change_reading(cells)
        assert text.splitlines()[-1] == (
            f"**`V(h)`'s weight on the shared trunk {sentence}** (the page's rule)."
        ), returns
        for key, other in (("dcrl-critics", critics), ("dcrl", separate)):
            [row] = [line for line in text.splitlines() if line.startswith(f"| `{key}` |")]
            assert f"| {p_by_hand(returns, other):.3f} [" in row, (returns, row)
    del cells[game, change]
    assert trunks.control_one_change_reading(cells) == (
        "The one change on Hopper-P's reading not yet drawn: 1 of its cells lack seeds, "
        "3 runs in all."
    )
    # the run differs from trunks_control's DCRL `critics` only in V(h)'s weight, and the
    # cells it is read against are those runs themselves
    [run] = suites.runs_of("trunks_control_one_change", [game], [change], [0], 1_000_000, 3)
    [base] = suites.runs_of("trunks_control", [game], ["dcrl-critics"], [0], 1_000_000, 3)
    defaults = suites.SUITES["trunks_control_one_change"].defaults()
    assert defaults == suites.SUITES["trunks_control"].defaults()
    config = {**defaults, "total_frames": 1_000_000}
    one, other = (r.config(config, Path("/tmp")) for r in (run, base))
    assert _differences(one, other) == {"standard_critic_weight": (0.5, 1.0)}
    assert one.trunks == "critics" and one.validate()
    # ... and the cells it is read against are those suites' own runs, found where they live
    records = benchmark("records")
    out = Path("/tmp")
    where = lambda suite, m: records.cell_dir(out, suite, game, m, 1_000_000, 3)  # noqa: E731
    assert where("trunks_control_one_change", "dcrl-critics") == where(
        "trunks_control", "dcrl-critics"
    )
    assert where("trunks_control_one_change", "dcrl") == where("control", "dcrl")
    assert where("trunks_control_one_change", change).parts[-3] == "trunks_control_one_change"


def test_the_trunks_seed_count_tests_each_cause_by_fisher_and_holm_on_the_fresh_seeds(tmp_path):
    trunks, suites = benchmark("trunks"), benchmark("suites")
    from math import comb
    from types import SimpleNamespace as Run

    game, beta0, fresh_seeds = trunks.ONE_CHANGE_GAME, suites.TRUNK_BETA0, suites.TRUNK_FRESH_SEEDS
    n = len(fresh_seeds)

    def cell(learn: int, seeds=fresh_seeds, top=0.9):  # the first `learn` seeds end at `top`
        return [Run(seed=s, summary={"train_return": top if i < learn else 0.05})
                for i, s in enumerate(seeds)]  # fmt: skip

    def fisher_greater(a: int, b: int) -> float:  # P(X >= a), X the first row's successes
        total = a + b  # hypergeometric: 2n runs, `total` learn, the first row draws n
        tail = sum(comb(total, x) * comb(2 * n - total, n - x) for x in range(a, min(total, n) + 1))
        return tail / comb(2 * n, n)

    def reading(dcrl_all: int, at_beta0: int, uaac_all: int, earlier=None, fresh=None) -> str:
        cells = {(game, "dcrl-all"): cell(dcrl_all), (game, beta0): cell(at_beta0),
                 (game, "uaac-all"): cell(uaac_all)}  # fmt: skip
        return trunks.doorkey_reading({**cells, **(fresh or {})}, earlier or {})

    def tests_line(text: str) -> str:
        return text.splitlines()[-3]

    text = reading(0, 4, 12)
    assert f"seeds {fresh_seeds[0]}-{fresh_seeds[-1]}, fresh" in text
    # Wilson's interval by its formula: 4 of 20 -> [0.081, 0.416]
    z, p = 1.959964, 4 / n
    centre, half = (p + z * z / (2 * n)), z * (p * (1 - p) / n + z * z / (4 * n * n)) ** 0.5
    low, high = (centre - half) / (1 + z * z / n), (centre + half) / (1 + z * z / n)
    assert f"| `{beta0}` |" in text and f"| 4/{n} | [{low:.2f}, {high:.2f}] | 0.220 | - |" in text
    a, b = fisher_greater(12, 4), fisher_greater(4, 0)
    assert 0.01 < a < 0.025 < 0.05 < b < 0.1  # so Holm rejects A (below 0.025) and stops at B
    assert f"Fisher p = {a:.3f}; Holm rejects." in tests_line(text)
    assert (
        f"Fisher p = {b:.3f}; Holm does not reject (`{beta0}` learns on 4 of 20: it could not"
        in (tests_line(text))
    )
    assert text.endswith(
        "**The `V(h)` head's loss on the shared trunk lowers the rate** (the page's rule at Holm's "
        "0.05)."
    )
    # B alone: beta 0 learns as UAAC `all` does and far more than beta 1/2
    assert "**`V(h)`'s part of the actor's advantage lowers the rate**" in reading(0, 12, 12)
    # Holm, not Bonferroni: p_A 0.013 below 0.025, then p_B 0.046 below 0.05: both
    assert fisher_greater(14, 6) < 0.025 < fisher_greater(6, 1) < 0.05
    assert "**Both the `V(h)` head's loss" in reading(1, 6, 14)
    # neither; a first cell at 4 of 20 could not have rejected, at 5 it could
    text = reading(0, 4, 4)
    assert text.endswith(
        "**Neither is shown to lower the rate at 20 seeds** (the page's rule at Holm's 0.05)."
    )
    assert tests_line(text).count("it could not have rejected") == 2
    assert tests_line(reading(2, 4, 5)).count("it could not have rejected") == 1  # B's only
    # a run at exactly 0.5 learns; a seed outside the fresh ones is not counted
    edge = cell(5, top=0.5)
    text = reading(0, 4, 0, fresh={(game, "uaac-all"): edge})
    assert "| `uaac-all` | UAAC `all`: UAAC's advantage, no `V(h)` head | 5/20 |" in text
    stray = [*cell(0), *cell(3, range(25, 28)), *cell(3, range(3))]
    text = reading(0, 0, 12, fresh={(game, beta0): stray})
    assert f"| `{beta0}` | DCRL `all`, `beta` 0: UAAC's advantage, the `V(h)` head" in text
    assert "the `V(h)` head on the trunk | 0/20 |" in text
    # a finished run with no training return counts as not learning, and is named
    failed = cell(4)
    failed[-1] = Run(seed=failed[-1].seed, summary={"train_return": float("nan")})
    text = reading(0, 4, 12, fresh={(game, beta0): failed})
    assert "| 4/20 |" in text and "1 of the runs ended with no training return" in text
    # seeds 0-4 of the earlier readings are shown, and do not enter the tests
    earlier = {(game, k): cell(5, range(5)) for k in ("dcrl-all", beta0, "uaac-all")}
    with_earlier = reading(0, 4, 12, earlier)
    assert "| 4/20 | " in with_earlier and with_earlier.count(" | 5/5 |") == 3
    assert with_earlier.splitlines()[-3:] == reading(0, 4, 12).splitlines()[-3:]
    # a cell short of a fresh seed: not drawn
    fresh = {(game, "dcrl-all"): cell(0), (game, beta0): cell(4)[:-1], (game, "uaac-all"): cell(12)}
    assert trunks.doorkey_reading(fresh, {}) == (
        "The seed count's reading not yet drawn: 1 of its cells lack seeds, 1 runs in all."
    )
    # --todo lists its 60 runs after the study's, fresh seeds first, then the later changes'
    lines = trunks.todo(tmp_path)
    later_suites = trunks.TODO[trunks.TODO.index("trunks_doorkey") + 1 :]
    assert trunks.TODO[: len(trunks.STUDY) + 1] == (*trunks.STUDY, "trunks_doorkey")
    assert "trunks_control_one_change" in later_suites and "trunks_a2c_detached" in later_suites
    later = [line for line in lines if line.split()[1] in later_suites]
    assert lines[-len(later) :] == later and lines[-len(later) - 1].startswith(
        "--suite trunks_doorkey "
    )
    ours = [line for line in lines if line.startswith("--suite trunks_doorkey ")]
    assert len(ours) == 3 * n and ours[0].endswith(f"--methods dcrl-all --seeds {fresh_seeds[0]}")
    assert [int(line.rsplit(" ", 1)[1]) for line in ours[::3]] == list(fresh_seeds)
    # the suite's cells are their homes' runs: the same config at every seed
    defaults = suites.SUITES["trunks_doorkey"].defaults()
    for key, home in trunks.DOORKEY_EARLIER.items():
        assert defaults == suites.SUITES[home].defaults()
        [run] = suites.runs_of("trunks_doorkey", [game], [key], [7], 100_000, 3)
        [there] = suites.runs_of(home, [game], [key], [7], 100_000, 3)
        config = {**defaults, "total_frames": 100_000}
        assert (
            _differences(run.config(config, Path("/tmp")), there.config(config, Path("/tmp"))) == {}
        )


def test_trunk_gradients_reads_each_critics_own_trunk_and_splits_a_shared_one_by_hand():
    trunk_gradients = benchmark("trunk_gradients")
    from tensordict.nn import TensorDictSequential

    from torchrl_dcrl.training import TrainConfig
    from torchrl_dcrl.training.agent import build_agent

    env = "MiniGrid-DoorKey-5x5-v0"
    separate = build_agent(TrainConfig(env=env, algo="dcrl", trunks="separate").validate()).loss
    for critic in (separate.oracle_critic_network, separate.standard_critic_network):
        found = {id(p) for p in trunk_gradients.trunk_parameters(critic)}
        # by hand: the encoder and the LSTM, the first two modules; not the state's or the head's
        expected = {id(p) for m in critic.module[:2] for p in m.parameters()}
        assert found == expected and len(found) < len(list(critic.parameters()))
        assert isinstance(critic, TensorDictSequential)
    # two terms on one trunk: the norms, V(h)'s share and the cosine of two known gradients
    shared = build_agent(TrainConfig(env=env, algo="dcrl", trunks="critics").validate()).loss
    params = trunk_gradients.trunk_parameters(shared.oracle_critic_network)
    first, second = params[0], params[1]
    out = {
        "loss_critic_oracle": 3.0 * first.sum(),  # gradient 3 on every entry of the first
        "loss_critic_standard": 4.0 * second.sum(),  # 4 on the second: orthogonal to it
    }
    split = trunk_gradients.gradient_split(out, shared)
    n1, n2 = first.numel() ** 0.5 * 3.0, second.numel() ** 0.5 * 4.0
    assert split["norm_oracle"] == pytest.approx(n1) and split["norm_standard"] == pytest.approx(n2)
    assert split["share_standard"] == pytest.approx(n2 / (n1 + n2))
    assert split["cosine"] == pytest.approx(0.0, abs=1e-6)
    # separate trunks: no cosine
    out = {"loss_critic_oracle": sum(p.sum() for p in trunk_gradients.trunk_parameters(
        separate.oracle_critic_network)), "loss_critic_standard": sum(p.sum() for p in
        trunk_gradients.trunk_parameters(separate.standard_critic_network))}  # fmt: skip
    assert math.isnan(trunk_gradients.gradient_split(out, separate)["cosine"])
    # the probe leaves the update's own gradients as they would be without it
    import torch

    params = list(shared.parameters())

    def grads_after_backward(probe: bool) -> list:
        for p in params:
            p.grad = None
        out = {
            "loss_critic_oracle": (params[0] ** 2).sum(),
            "loss_critic_standard": params[1].sum() ** 2,
        }
        if probe:
            trunk_gradients.gradient_split(out, shared)
        sum(out.values()).backward()
        return [None if p.grad is None else p.grad.clone() for p in params]

    for with_probe, without in zip(
        grads_after_backward(True), grads_after_backward(False), strict=True
    ):
        assert (with_probe is None) == (without is None)
        if with_probe is not None:
            assert torch.equal(with_probe, without)


def test_the_third_doorkey_change_tests_the_detached_head_by_fisher_on_seeds_of_its_own():
    trunks, suites = benchmark("trunks"), benchmark("suites")
    from math import comb
    from types import SimpleNamespace as Run

    game, detached, seeds = trunks.ONE_CHANGE_GAME, suites.TRUNK_DETACHED, suites.TRUNK_DETACH_SEEDS
    n = len(seeds)
    assert set(seeds).isdisjoint(suites.TRUNK_FRESH_SEEDS) and n == 20

    def cell(learn: int, seeds=seeds):  # the first `learn` seeds end at 0.9, the others at 0.05
        return [Run(seed=s, summary={"train_return": 0.9 if i < learn else 0.05})
                for i, s in enumerate(seeds)]  # fmt: skip

    def fisher_greater(a: int, b: int) -> float:  # by hand: the hypergeometric upper tail
        total = a + b
        return sum(comb(n, x) * comb(n, total - x) for x in range(a, min(n, total) + 1)) / comb(
            2 * n, total
        )

    earlier = {(game, "uaac-all"): cell(16, suites.TRUNK_FRESH_SEEDS)}
    text = trunks.detach_reading({(game, detached): cell(9), (game, "dcrl-all"): cell(2)}, earlier)
    p = fisher_greater(9, 2)
    assert 0.01 < p < 0.05
    assert f"one-sided Fisher p = {p:.2g}; at 0.05 it rejects." in text
    assert text.endswith(
        "**`V(h)`'s gradient on the shared trunk lowers the rate** (the page's rule)."
    )
    assert f"| `{detached}` | DCRL `all`, `V(h)`'s head detached | 9/20 |" in text
    assert "| `uaac-all` | UAAC `all`, seeds 5-24 (the seed count's; not tested) | 16/20 |" in text
    # 6 against 2 is not enough (p about 0.12); 4 of 20 could not have rejected at all
    text = trunks.detach_reading({(game, detached): cell(6), (game, "dcrl-all"): cell(2)}, {})
    assert fisher_greater(6, 2) > 0.05 and "could not have" not in text
    assert text.endswith(
        "**`V(h)`'s gradient is not shown to lower the rate at 20 seeds** (the page's rule)."
    )
    text = trunks.detach_reading({(game, detached): cell(4), (game, "dcrl-all"): cell(0)}, {})
    assert f"(`{detached}` learns on 4 of 20: it could not have rejected)" in text
    # a run with no return does not learn; a missing seed: not drawn
    runs = cell(9)
    runs[0].summary["train_return"] = float("nan")
    text = trunks.detach_reading({(game, detached): runs, (game, "dcrl-all"): cell(2)}, {})
    assert "| 8/20 |" in text
    assert trunks.detach_reading({(game, detached): cell(9)[:-1]}, {}) == (
        "The third one change's reading not yet drawn: 2 of its cells lack seeds, 21 runs in all."
    )
    # the detached run differs from the seed count's DCRL `all` only in the detach
    [run] = suites.runs_of("trunks_doorkey_detach", [game], [detached], [25], 100_000, 3)
    [base] = suites.runs_of("trunks_doorkey", [game], ["dcrl-all"], [25], 100_000, 3)
    defaults = suites.SUITES["trunks_doorkey_detach"].defaults()
    assert defaults == suites.SUITES["trunks_doorkey"].defaults()
    config = {**defaults, "total_frames": 100_000}
    one, other = (r.config(config, Path("/tmp")) for r in (run, base))
    assert _differences(one, other) == {"detach_standard_head": (True, False)}
    assert one.validate().trunks == "all"


def test_the_hopper_machine_control_reads_the_change_against_critics_rerun_on_one_machine():
    trunks, suites = benchmark("trunks"), benchmark("suites")
    from types import SimpleNamespace as Run

    game, change, rerun = "Hopper-P-v5", suites.TRUNK_CONTROL_ONE_CHANGE, suites.TRUNK_CONTROL_RERUN

    def cell(machine, *returns):
        return [Run(seed=s, summary={"train_return": r, "machine": machine})
                for s, r in enumerate(returns)]  # fmt: skip

    def p_by_hand(x, y):  # P(X > Y) over every pair of runs, ties half
        return sum((a > b) + 0.5 * (a == b) for a in x for b in y) / (len(x) * len(y))

    new, old = "AMD EPYC, AVX512", "AMD EPYC, AVX2"
    ours = (1011.0, 1018.0, 1050.0)
    cells = {
        (game, change): cell(new, *ours),
        (game, "dcrl-critics"): cell(old, 688.0, 899.0, 758.0),
    }
    for again, sentence in (
        ((700.0, 800.0, 850.0), "**The change beats `critics` on one machine**"),
        ((1000.0, 1030.0, 1100.0), "**The change is not shown to beat `critics` on one machine**"),
    ):
        text = trunks.control_rerun_reading(cells, {(game, rerun): cell(new, *again)})
        assert text.splitlines()[-1] == f"{sentence} (the page's rule).", again
        assert f"P(`{change}` > `{rerun}`) {p_by_hand(ours, again):.3f} [" in text
        assert (
            f"P(`{rerun}` > `dcrl-critics`) {p_by_hand(again, (688.0, 899.0, 758.0)):.3f} [" in text
        )
        assert f"| `{rerun}` | {', '.join(f'{v:,.0f}' for v in again)} |" in text and new in text
    assert trunks.control_rerun_reading(cells, {}) == (
        "The machine control's reading not yet drawn: 1 of its cells lack seeds, 3 runs in all."
    )
    # the rerun is trunks_control's `critics`, config for config
    [run] = suites.runs_of("trunks_control_rerun", [game], [rerun], [0], 1_000_000, 3)
    [base] = suites.runs_of("trunks_control", [game], ["dcrl-critics"], [0], 1_000_000, 3)
    config = {**suites.SUITES["trunks_control"].defaults(), "total_frames": 1_000_000}
    assert (
        suites.SUITES["trunks_control_rerun"].defaults()
        == suites.SUITES["trunks_control"].defaults()
    )
    assert _differences(run.config(config, Path("/tmp")), base.config(config, Path("/tmp"))) == {}


def test_the_detached_layout_is_read_on_the_games_it_was_not_found_on(tmp_path):
    trunks, suites = benchmark("trunks"), benchmark("suites")
    detached, found = suites.TRUNK_DETACHED, trunks.ONE_CHANGE_GAME

    def write(suite, returns):  # returns(game, method, seed) -> the run's final return
        _write_runs(tmp_path, suite, [detached, "dcrl", "dcrl-all"], returns)

    def p_by_hand(suite, returns, other):  # the mean over the read games of pairwise P(X > Y)
        games = [g for g in suites.SUITES[suite].games if g != found]
        return _p_by_hand(lambda g, s: returns(g, detached, s), lambda g, s: returns(g, other, s),
                          games, trunks.SEEDS[suite])  # fmt: skip

    assert "not yet drawn" in trunks.detached_reading(tmp_path)
    level = lambda g, m, s: 0.5 + 0.01 * s + (0.3 if (m == detached and g == found) else 0.0)  # noqa: E731
    for suite in trunks.DETACHED_SUITES:
        write(suite, level)
    text = trunks.detached_reading(tmp_path)
    assert text.endswith(
        "**The detached layout holds: level or better than separate networks on both** "
        "(the page's rule)."
    )
    for suite in trunks.DETACHED_SUITES:
        [row] = [line for line in text.splitlines() if f"(`{suite}`)" in line]
        assert f"| {p_by_hand(suite, level, 'dcrl'):.3f} [" in row and "**level**" in row
    # on the game it was found on the detached runs are far ahead; that game is not read
    assert (
        "| MiniGrid, paper's A2C protocol, the 7 games besides DoorKey-5x5 "
        "(`trunks_a2c_detached`) | 7 x 5 |" in text
    )
    assert f"On {found}, where it was found (not read): seeds learning `{detached}` 5/5" in text
    # behind separate networks on every game of one suite: it does not hold
    behind = lambda g, m, s: level(g, m, s) - (0.4 if m == detached else 0.0)  # noqa: E731
    write("trunks_pays_detached", behind)
    text = trunks.detached_reading(tmp_path)
    assert text.endswith(
        "**The detached layout does not hold against separate networks** (the page's rule)."
    )
    [row] = [line for line in text.splitlines() if "(`trunks_pays_detached`)" in line]
    assert (
        row.count("**worse**") == 2
        and f"| {p_by_hand('trunks_pays_detached', behind, 'dcrl'):.3f} [" in row
    )


def _write_runs(out, suite, methods, returns, games=None):
    """Fake finished runs of ``suite``'s ``methods`` at its :data:`trunks.SEEDS`, each where it
    lives (``records.cell_dir``); ``returns(game, method, seed)`` is the final training return."""
    trunks, suites, records = benchmark("trunks"), benchmark("suites"), benchmark("records")
    _, frames, every, _ = suites.SUITES[suite]
    for game in games or every:
        for method in methods:
            for seed in trunks.SEEDS[suite]:
                run = records.cell_dir(out, suite, game, method, frames, 3) / f"seed{seed}"
                run.mkdir(parents=True, exist_ok=True)
                summary = {"train_return": returns(game, method, seed), "config": {}}
                (run / "summary.json").write_text(json.dumps(summary))


def _p_by_hand(x, y, games, seeds) -> float:
    """The mean over games of pairwise P(X > Y), ties half: P's point estimate, by hand."""
    return float(np.mean([
        np.mean([(x(g, a) > y(g, b)) + 0.5 * (x(g, a) == y(g, b)) for a in seeds for b in seeds])
        for g in games
    ]))  # fmt: skip


def test_the_two_candidates_are_read_where_they_were_not_found_against_both_cells(tmp_path):
    trunks, suites = benchmark("trunks"), benchmark("suites")
    halved, detached = suites.TRUNK_CONTROL_ONE_CHANGE, suites.TRUNK_DETACHED
    text = trunks.candidates_reading(tmp_path)
    assert text == (
        f"`{halved}`'s reading not yet drawn on `trunks_pays_halved` (0 of 3 seeds), "
        "`trunks_a2c_halved` (0 of 5 seeds), `trunks_popgym_candidates` (0 of 3 seeds).\n\n"
        f"`{detached}`'s reading not yet drawn on `trunks_control_detached` (0 of 3 seeds), "
        "`trunks_popgym_candidates` (0 of 3 seeds)."
    )
    # the halved weight level with separate networks on the study games (every game is read: it
    # was found on none) and ahead of `critics`; on paper_a2c's behind separate networks by
    # far and level with `critics`: the rule reads the separate column only
    level = lambda g, m, s: 0.5 + 0.01 * s + 0.003 * len(g) - 0.4 * (m == "dcrl-critics")  # noqa: E731
    behind = lambda g, m, s: 0.5 + 0.01 * s - 0.4 * (m in (halved, "dcrl-critics"))  # noqa: E731
    cells = [halved, "dcrl", "dcrl-critics"]
    _write_runs(tmp_path, "trunks_pays_halved", cells, level)
    _write_runs(tmp_path, "trunks_a2c_halved", cells, behind)
    text = trunks.candidates_reading(tmp_path)
    assert (
        f"**`{halved}` holds on `trunks_pays_halved` and does not hold on `trunks_a2c_halved`** "
        "(the page's rule); not yet drawn on `trunks_popgym_candidates` (0 of 3 seeds)."
    ) in text.split("\n\n")
    for suite, returns, games, verdicts in (
        ("trunks_pays_halved", level, 5, ["level", "better"]),
        ("trunks_a2c_halved", behind, 8, ["worse", "level"]),
    ):
        [row] = [line for line in text.splitlines() if f"(`{suite}`)" in line]
        assert f"| `{halved}` | " in row and f" | {games} x {len(trunks.SEEDS[suite])} | " in row
        every = suites.SUITES[suite].games
        by_hand = []
        for other in ("dcrl", "dcrl-critics"):
            x = lambda g, s, r=returns: r(g, halved, s)  # noqa: E731
            y = lambda g, s, r=returns, o=other: r(g, o, s)  # noqa: E731
            by_hand.append(f"{_p_by_hand(x, y, every, trunks.SEEDS[suite]):.3f} [")
        assert row.index(by_hand[0]) < row.index(by_hand[1]), (suite, by_hand, row)
        assert [v.strip("*| ") for v in row.split(" | ") if v.startswith("**")] == verdicts, row
    # the detached layout on Hopper-P (one task: its runs resampled), ahead of separate
    # networks and behind `all`: it holds
    ahead = lambda g, m, s: 1000.0 + s + {detached: 500.0, "dcrl-all": 900.0}.get(m, 0.0)  # noqa: E731
    _write_runs(tmp_path, "trunks_control_detached", [detached, "dcrl", "dcrl-all"], ahead)
    text = trunks.candidates_reading(tmp_path)
    [row] = [line for line in text.splitlines() if "(`trunks_control_detached`)" in line]
    assert row.startswith(f"| `{detached}` | Hopper-P, PPO 1e6 frames") and " | 1 x 3 | " in row
    assert row.endswith(
        "| 1.000 [1.000, 1.000] | **better** | 0.000 [0.000, 0.000] | **worse** |"
    ), row
    assert f"**`{detached}` holds on `trunks_control_detached`** (the page's rule)" in text
    # ... and the learning table reads each candidate from the suite its runs live in
    found = {(r["suite"], r["layout"]): r for r in trunks.rows(tmp_path, None)}
    assert found["trunks_a2c", halved]["p"][0].value == pytest.approx(
        _p_by_hand(
            lambda g, s: behind(g, halved, s),
            lambda g, s: behind(g, "dcrl", s),
            suites.SUITES["trunks_a2c"].games,
            range(5),
        )  # fmt: skip
    )
    assert found["trunks_control", detached]["p"][0].value == 1.0
    assert ("trunks_popgym", halved) not in found  # no run: left out


def test_the_candidates_suites_differ_from_their_layouts_by_the_change_only():
    suites, records = benchmark("suites"), benchmark("records")
    for suite, change, without, home, differ in (
        ("trunks_pays_halved", suites.TRUNK_CONTROL_ONE_CHANGE, "dcrl-critics", "trunks_pays",
         {"standard_critic_weight": (0.5, 1.0)}),
        ("trunks_a2c_halved", suites.TRUNK_CONTROL_ONE_CHANGE, "dcrl-critics", "trunks_a2c",
         {"standard_critic_weight": (0.5, 1.0)}),
        ("trunks_control_detached", suites.TRUNK_DETACHED, "dcrl-all", "trunks_control",
         {"detach_standard_head": (True, False)}),
        ("trunks_popgym_candidates", suites.TRUNK_DETACHED, "dcrl-all", "trunks_popgym",
         {"detach_standard_head": (True, False)}),
        ("trunks_popgym_candidates", suites.TRUNK_CONTROL_ONE_CHANGE, "dcrl-critics",
         "trunks_popgym", {"standard_critic_weight": (0.5, 1.0)}),
    ):  # fmt: skip
        _, frames, games, _ = suites.SUITES[suite]
        assert games == suites.SUITES[home].games and frames == suites.SUITES[home].frames
        defaults = suites.SUITES[suite].defaults()
        assert defaults == suites.SUITES[home].defaults()
        config = {**defaults, "total_frames": frames}
        [run] = suites.runs_of(suite, games[:1], [change], [0], frames, 3)
        [base] = suites.runs_of(home, games[:1], [without], [0], frames, 3)
        one, other = (r.config(config, Path("/tmp")) for r in (run, base))
        assert _differences(one, other) == differ and one.validate()
        # the cells it is read against are those suites' own runs, where they live
        where = lambda s, m, g=games[0], f=frames: records.cell_dir(  # noqa: E731
            Path("/tmp"), s, g, m, f, 3
        )
        assert where(suite, without) == where(home, without)
        assert where(suite, change).parts[-3] == suite
        assert where(suite, "dcrl") == where(suites.SHARED[home]["dcrl"][0], "dcrl")


def test_the_default_reading_keeps_separate_unless_a_layout_is_level_everywhere_and_faster():
    trunks = benchmark("trunks")
    from aggregate import Estimate

    at = {"level": Estimate(0.5, 0.3, 0.7, "g"), "worse": Estimate(0.2, 0.1, 0.4, "g")}

    def found(verdicts):  # layout -> its verdict on every suite of the study, at all its seeds
        return [{"suite": s, "layout": layout, "seeds": len(trunks.SEEDS[s]), "p": [at[v]] * 5}
                for layout, v in verdicts.items() for s in trunks.STUDY]  # fmt: skip

    fast = {"PPO": 1.3, "A2C": 1.2}
    text = trunks.default_reading(found({"dcrl-critics": "worse"}), {"dcrl-critics": fast})
    assert (
        "| `dcrl-critics` | `dcrl` | worse | worse | worse | worse | 1.30; 1.20 | no: worse on"
        in text
    )
    assert "| `uaac-all` | `uaac` | - | - | - | - | -; - | not yet: no verdict on" in text
    assert text.endswith(
        "**DCRL's default stays `separate`** (the page's rule). "
        "**UAAC's default stays `separate`** (the page's rule)."
    )
    # level everywhere and faster: it qualifies; two qualify, the faster with PPO is chosen
    both = found({"dcrl-critics": "level", "dcrl-all-detached": "level"})
    ratios = {"dcrl-critics": fast, "dcrl-all-detached": {"PPO": 1.5, "A2C": 1.1}}
    text = trunks.default_reading(both, ratios)
    assert text.count("| **yes** |") == 2
    assert "**DCRL's default becomes `dcrl-all-detached`** (the page's rule)." in text
    # level everywhere but not faster with one algorithm, or not measured: not yet, or no
    slow = {**ratios, "dcrl-all-detached": {"PPO": 1.5, "A2C": 1.04}}
    text = trunks.default_reading(both, slow)
    assert "no: not faster than 1.05x" in text and "becomes `dcrl-critics`" in text
    # "level (unstable)" and "better" are not worse: both count toward the default
    at["unstable"], at["better"] = [at["worse"], at["level"]], Estimate(0.8, 0.6, 0.9, "g")
    mixed = [{**row, "p": at["unstable"] if row["suite"] == "trunks_pays" else [at["better"]]}
             for row in found({"dcrl-critics": "level"})]  # fmt: skip
    text = trunks.default_reading(mixed, {"dcrl-critics": fast})
    assert "| `dcrl-critics` | `dcrl` | better | better | better | level (unstable) |" in text
    assert "**DCRL's default becomes `dcrl-critics`**" in text
    # a suite short of its seeds (trunks_a2c's are 5) has no verdict yet
    short = [{**row, "seeds": 3 if row["suite"] == "trunks_a2c" else row["seeds"]}
             for row in found({"dcrl-critics": "worse"})]  # fmt: skip
    text = trunks.default_reading(short, {"dcrl-critics": fast})
    assert "| `dcrl-critics` | `dcrl` | - | worse | worse | worse |" in text
    text = trunks.default_reading(both, {"dcrl-critics": fast})
    assert (
        "| `dcrl-all-detached` | `dcrl` | level | level | level | level | -; - | "
        "not yet: its cost not measured |" in text
    )


def test_cost_ratios_take_each_ratio_from_the_newest_record_that_measured_both():
    trunks = benchmark("trunks")
    old = {
        "results": {
            "ours PPO dcrl": [{"fps": 100.0}],
            "ours PPO dcrl all": [{"fps": 150.0}],
            "ours A2C dcrl": [{"fps": 100.0}],
            "ours A2C dcrl all": [{"fps": 120.0}],
        }
    }
    new = {"results": {"ours PPO dcrl": [{"fps": 200.0}, {"fps": 220.0}, {"fps": 400.0}],
                       "ours PPO dcrl all": [{"fps": 264.0}],
                       "ours PPO dcrl all detached": [{"fps": 231.0}]}}  # fmt: skip
    ratios = trunks.cost_ratios([old, new])
    # PPO from the newest record (its median 220; the old one's ratio was 1.5), A2C from the old
    assert ratios["dcrl-all"] == {"PPO": pytest.approx(1.2), "A2C": 1.2}
    assert ratios["dcrl-all-detached"] == {"PPO": pytest.approx(1.05)}
    assert "dcrl-critics" not in ratios
    # every contender the default reads is one throughput.py can run
    contenders = benchmark("throughput").CONTENDERS
    for ours, separate in trunks.COST_CONTENDERS.values():
        for algo in ("PPO", "A2C") if ours != "uaac all" else ("PPO",):
            assert {f"ours {algo} {ours}", f"ours {algo} {separate}"} <= contenders.keys()


def test_trunks_todo_lists_a_run_two_suites_share_once(tmp_path):
    trunks = benchmark("trunks")
    lines = trunks.todo(tmp_path, ("trunks_control", "trunks_control_detached"))
    assert "--suite trunks_control --games Hopper-P-v5 --methods dcrl-all --seeds 0" in lines
    assert not [line for line in lines if "trunks_control_detached" in line and "dcrl-all " in line]
    assert [line for line in lines if "trunks_control_detached" in line] == [
        f"--suite trunks_control_detached --games Hopper-P-v5 --methods dcrl-all-detached "
        f"--seeds {s}"
        for s in range(3)
    ]
