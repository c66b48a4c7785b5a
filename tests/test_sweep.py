"""Sweeps on Ray and the Ray collector. The Ray tests share one local cluster (2 CPUs), and
under ``pytest -n`` one worker (the ``ray`` xdist group)."""

import csv
import dataclasses
import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from torchrl.modules import set_recurrent_mode

from torchrl_dcrl.training import ConfigError, TrainConfig, a2c_defaults, train
from torchrl_dcrl.training.agent import build_agent
from torchrl_dcrl.training.checkpoint import CheckpointError
from torchrl_dcrl.training.collection import as_sequences, make_collector
from torchrl_dcrl.training.config import identity_fields
from torchrl_dcrl.training.sweep import (
    SweepRun,
    _checkpoint_returns,
    execute,
    finished_otherwise,
    make_grid,
    parse_overrides,
    run_sweep,
)

ROOT = Path(__file__).parents[1]
ENV = "MiniGrid-LavaGapS5-v0"  # random walks end in the lava: episodes finish early
BASE = {
    **a2c_defaults(),
    "num_envs": 4,
    "hidden_size": 16,
    "eval_episodes": 2,
    "agent_view_size": 3,
    "total_frames": 256,
    "trunks": "separate",  # the tests read each network's own states and records
}


def test_grid_orders_seeds_first_and_names_runs_by_cell():
    runs = make_grid(["A", "B"], ["dcrl"], [0, 1], {"beta": [0.2, 0.8]})
    assert [r.name for r in runs[:4]] == [
        "A/dcrl/beta=0.2/seed0",
        "A/dcrl/beta=0.8/seed0",
        "B/dcrl/beta=0.2/seed0",
        "B/dcrl/beta=0.8/seed0",
    ]
    assert len(runs) == 8 and {r.seed for r in runs[4:]} == {1}
    config = runs[1].config(BASE, Path("/x"))
    assert config.beta == 0.8 and config.seed == 0 and config.log_dir == "/x/A/dcrl/beta=0.8/seed0"
    assert SweepRun("E", "dcrl", 3, label="beta1-5").name == "E/beta1-5/seed3"


@pytest.mark.parametrize(
    ("items", "message"),
    [
        (["betta=0.5"], "'betta'"),
        (["beta"], "name=value"),
        (["num_envs=four"], "--num-envs expects a int, got 'four'"),
        (["normalize_advantage=maybe"], "normalize-advantage"),
        (["beta="], "no value"),
    ],
)
def test_bad_overrides_name_the_offender(items, message):
    with pytest.raises(ConfigError, match=message):
        parse_overrides(items)


def test_overrides_are_typed_by_the_config_field():
    assert parse_overrides(["normalize-advantage=true", "lr=3e-4", "env=X"]) == {
        "normalize_advantage": [True],
        "lr": [0.0003],
        "env": ["X"],
    }


def test_an_invalid_run_config_is_named_before_anything_runs(tmp_path):
    runs = make_grid([ENV], ["dcrl"], [0], {"beta": [1.5]})
    with pytest.raises(ConfigError, match=r"dcrl/beta=1.5/seed0: --beta must lie in \[0, 1\]"):
        run_sweep(runs, BASE, tmp_path)
    assert not (tmp_path / "results.csv").exists()


def test_a_cluster_too_small_for_one_run_is_refused_before_anything_runs(tmp_path):
    runs = make_grid([ENV], ["dcrl"], [0])
    with pytest.raises(ConfigError, match="num_cpus=1 has no room for one run of cpus_per_run=2"):
        run_sweep(runs, BASE, tmp_path, cpus_per_run=2, num_cpus=1)
    assert not (tmp_path / "results.csv").exists()


def _finish(run: SweepRun, out: Path, base: dict, **changes) -> None:
    """A finished run's summary.json, its config as train() writes it, with ``changes``
    (a value of ``None`` drops the setting, as a record written before it existed lacks it)."""
    config = {**run.config(base, out).to_dict(), **changes}
    config = {k: v for k, v in config.items() if v is not None}
    (out / run.name).mkdir(parents=True)
    (out / run.name / "summary.json").write_text(json.dumps({"config": config}))


def test_finished_runs_run_otherwise_than_asked_are_named_and_refused(tmp_path):
    # a finished run is read, not rerun: one run with another setting that defines it (beta,
    # the budget, the final evaluation) would be tabulated as the run asked for
    runs = make_grid([ENV], ["dcrl"], range(8))
    _finish(runs[0], tmp_path, BASE)  # as asked
    _finish(runs[1], tmp_path, BASE, beta=0.2)
    _finish(runs[2], tmp_path, BASE, total_frames=512)
    _finish(runs[3], tmp_path, BASE, eval_episodes=100)
    _finish(runs[4], tmp_path, BASE, trunks=None)  # a record from before --trunks: not judged
    _finish(runs[5], tmp_path, BASE, threads=2, collector="multi", progress=True)  # not defining
    _finish(runs[6], tmp_path, BASE, seed=0)  # runs[6] is seed 6; runs[7] has no summary
    assert finished_otherwise(runs, BASE, tmp_path) == [
        f"{ENV}/dcrl/seed1: --beta 0.2 (asked 0.5)",
        f"{ENV}/dcrl/seed2: --total-frames 512 (asked 256)",
        f"{ENV}/dcrl/seed3: --eval-episodes 100 (asked 2)",
        f"{ENV}/dcrl/seed6: --seed 0 (asked 6)",
    ]
    assert finished_otherwise(runs[4:5], {**BASE, "trunks": "critics"}, tmp_path) == []
    with pytest.raises(ConfigError) as refused:
        run_sweep(runs, BASE, tmp_path)  # before anything runs, or is written
    assert str(refused.value).startswith(f"4 finished runs in {tmp_path} were run otherwise than")
    assert f"(first: {ENV}/dcrl/seed1: --beta 0.2 (asked 0.5))" in str(refused.value)
    assert not (tmp_path / "results.csv").exists()
    assert not (tmp_path / runs[7].name).exists()


def test_every_setting_that_defines_a_run_is_compared(tmp_path):
    # each identity setting, the budget and the evaluation, changed alone in a finished run's
    # record, is named (the values need not be valid: a record is compared, not validated)
    run = SweepRun(ENV, "dcrl", 0)
    names = (*identity_fields(), "total_frames", "eval_episodes")
    asked = run.config(BASE, tmp_path).to_dict()
    for name in names:
        other = {str: lambda v: v + "-other", int: lambda v: v + 1, float: lambda v: v + 0.5,
                 bool: lambda v: not v}  # fmt: skip
        changed = other[type(asked[name])](asked[name])
        shutil.rmtree(tmp_path / ENV, ignore_errors=True)
        _finish(run, tmp_path, BASE, **{name: changed})
        assert finished_otherwise([run], BASE, tmp_path) == [
            f"{run.name}: --{name.replace('_', '-')} {changed!r} (asked {asked[name]!r})"
        ], name


def test_checkpoint_returns_average_each_window(tmp_path):
    scalars = tmp_path / "metrics" / "scalars" / "train"
    scalars.mkdir(parents=True)
    rows = [(32, 1.0), (64, 3.0), (96, 5.0), (128, 7.0), (160, 9.0)]
    (scalars / "episode_return.csv").write_text("".join(f"{s},{v}\n" for s, v in rows))
    # checkpoints every 64 frames: windows (0, 64], (64, 128], then the rest
    assert _checkpoint_returns(tmp_path, 64) == [[64, 2.0], [128, 6.0], [160, 9.0]]


def test_without_ray_the_flags_say_what_to_install(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    with pytest.raises(ConfigError, match=r"pip install -c constraints.txt -e '.\[distributed\]'"):
        TrainConfig(env=ENV, collector="ray").validate()
    from torchrl_dcrl.training.distributed import init_ray

    with pytest.raises(ConfigError, match="needs Ray"):
        init_ray()
    result = subprocess.run(
        [sys.executable, "-c", "import sys; sys.modules['ray'] = None; "
         "sys.argv = ['ppo_dcrl.py', '--collector', 'ray']; "
         f"exec(open({str(ROOT / 'recipes' / 'ppo_dcrl.py')!r}).read())"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0 and "needs Ray" in result.stderr


def test_an_interrupted_run_resumes_with_the_sweeps_budget_and_refuses_a_changed_identity(
    tmp_path,
):
    config = SweepRun(ENV, "dcrl", 0).config(BASE, tmp_path)
    train(config)  # as if a first attempt had stopped at 256 frames
    longer = dataclasses.asdict(config) | {"total_frames": 512}
    summary = execute(longer, threads=1)
    assert summary["frames"] == 512
    stored = json.loads((Path(config.log_dir) / "summary.json").read_text())["config"]
    assert stored["resume"] == config.log_dir and stored["total_frames"] == 512
    with pytest.raises(CheckpointError, match="--seed 0"):
        execute(dataclasses.asdict(config) | {"seed": 1}, threads=1)


@pytest.fixture(scope="module")
def ray_cluster():
    ray = pytest.importorskip("ray", reason="the [distributed] extra is not installed")
    from torchrl_dcrl.training.distributed import init_ray

    init_ray(num_cpus=2)
    yield ray
    ray.shutdown()


@pytest.mark.xdist_group("ray")  # one local Ray cluster at a time (pytest -n)
def test_two_run_sweep_writes_its_table_and_a_rerun_redoes_nothing(ray_cluster, tmp_path):
    runs = make_grid([ENV], ["dcrl", "uaac"], [0])
    # the summaries on disk each time on_finished is called, once per run as it ends (two runs
    # at once may both be on disk at the first call)
    finished = []
    rows = run_sweep(
        runs, BASE, tmp_path, progress=False,
        on_finished=lambda: finished.append(len(list(tmp_path.rglob("summary.json")))),
    )  # fmt: skip
    assert len(finished) == 2 and 1 <= finished[0] <= finished[1] == 2
    assert [(r["algo"], r["status"], r["attempts"]) for r in rows] == [
        ("dcrl", "finished", 1),
        ("uaac", "finished", 1),
    ]
    table = list(csv.DictReader((tmp_path / "results.csv").open()))
    assert [t["algo"] for t in table] == ["dcrl", "uaac"]
    for row, line in zip(rows, table, strict=True):
        summary = json.loads((Path(row["log_dir"]) / "summary.json").read_text())
        assert float(line["frames"]) == summary["frames"] == 256
        assert float(line["train_return"]) == pytest.approx(summary["train_return"])
        assert float(line["wall_s"]) > 0 and float(line["fps"]) > 0
    stored = json.loads((tmp_path / "results.json").read_text())
    assert stored[0]["checkpoint_returns"] and stored[0]["checkpoint_returns"][-1][0] <= 256
    mtimes = [(Path(r["log_dir"]) / "summary.json").stat().st_mtime_ns for r in rows]
    again = run_sweep(runs, BASE, tmp_path, progress=False)
    assert [r["attempts"] for r in again] == [0, 0]  # read back, not rerun
    assert mtimes == [(Path(r["log_dir"]) / "summary.json").stat().st_mtime_ns for r in rows]


@pytest.mark.xdist_group("ray")  # one local Ray cluster at a time (pytest -n)
def test_a_failing_run_is_reported_and_retried_once(ray_cluster, tmp_path):
    runs = [SweepRun("MiniGrid-NoSuchGame-v0", "dcrl", 0), SweepRun(ENV, "recurrent", 0)]
    rows = run_sweep(runs, BASE, tmp_path, progress=False, retries=1)
    bad, good = rows
    assert bad["status"] == "failed" and bad["attempts"] == 2
    assert "NoSuchGame" in bad["error"] and "Traceback" in bad["traceback"]
    assert good["status"] == "finished"
    table = list(csv.DictReader((tmp_path / "results.csv").open()))
    assert table[0]["status"] == "failed" and "NoSuchGame" in table[0]["error"]


@pytest.mark.slow
@pytest.mark.xdist_group("ray")  # one local Ray cluster at a time (pytest -n)
def test_a_killed_sweep_resumes_without_redoing_finished_runs(tmp_path):
    # the command line in its own process (its own local cluster), interrupted once the first
    # run has finished while the second, longer one is in flight
    cmd = [sys.executable, str(ROOT / "recipes" / "sweep.py"), "--envs", ENV,
           "--algos", "recurrent,dcrl", "--seeds", "0", "--recipe", "a2c",
           "--total-frames", "6144", "--set", "num_envs=4", "--set", "eval_episodes=2",
           "--set", "checkpoint_every=4", "--cpus-per-run", "2", "--out", str(tmp_path),
           "--no-progress"]  # fmt: skip
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    first = tmp_path / ENV / "recurrent" / "seed0" / "summary.json"
    second = tmp_path / ENV / "dcrl" / "seed0"
    deadline = time.time() + 400
    while not (first.is_file() and (second / "checkpoint.pt").is_file()):
        assert proc.poll() is None and time.time() < deadline, proc.stdout.read().decode()
        time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    proc.wait(timeout=120)
    assert not (second / "summary.json").exists(), "the second run must have been cut short"
    finished_at = first.stat().st_mtime_ns
    rerun = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert rerun.returncode == 0, rerun.stdout + rerun.stderr
    assert first.stat().st_mtime_ns == finished_at  # not redone
    rows = json.loads((tmp_path / "results.json").read_text())
    assert [(r["algo"], r["status"], r["attempts"]) for r in rows] == [
        ("recurrent", "finished", 0),
        ("dcrl", "finished", 1),
    ]
    summary = json.loads((second / "summary.json").read_text())
    assert summary["frames"] == 6144
    assert summary["config"]["resume"] == str(second)  # continued from its checkpoint


@pytest.mark.xdist_group("ray")  # one local Ray cluster at a time (pytest -n)
def test_ray_collector_batches_match_the_local_layout(ray_cluster, tmp_path):
    # LavaGap: a random walk steps into the lava soon, so episodes restart inside the batches
    config = TrainConfig(
        **{
            **BASE,
            "env": "MiniGrid-LavaGapS5-v0",
            "algo": "dcrl",
            "log_dir": str(tmp_path),
            "steps_per_env": 16,
            "collector": "ray",
        }
    ).validate()
    torch.manual_seed(0)
    agent = build_agent(config)
    batches = {}
    for name, kind in (("ray", "ray"), ("ray again", "ray"), ("single", "single")):
        config.collector = kind
        collector = make_collector(config, agent, 2 * config.frames_per_batch, seed=1)
        batches[name] = [agent.memory(as_sequences(b.clone())) for b in collector]
        collector.shutdown()
        agent.memory.reset()
    ray_batches, local = batches["ray"], batches["single"]
    assert len(ray_batches) == 2 and ray_batches[0].shape == local[0].shape == (4, 16)
    for first, again in zip(ray_batches, batches["ray again"], strict=True):
        # the workers' RNGs are seeded: one seed, the same actions and episodes
        assert torch.equal(first["action"], again["action"])
        assert torch.equal(first["is_init"], again["is_init"])
    keys = lambda td: set(td.exclude("collector").keys(True, True))  # noqa: E731
    assert keys(ray_batches[0]) == keys(local[0])
    batch = torch.cat(ray_batches, 1)  # two consecutive batches of the same envs
    starts = batch["is_init"].squeeze(-1)
    assert starts[:, 0].all() and starts[:, 1:].any(), "episodes restart inside the batch"
    for key in ("actor_h", "oracle_h", "standard_h"):
        assert batch[key][starts].abs().max() == 0, key
        assert batch[key][~starts].abs().sum(-1).gt(0).all(), key
    with torch.no_grad(), set_recurrent_mode(True):
        replay = agent.actor(batch.select(*agent.actor.in_keys).clone())
    torch.testing.assert_close(replay["logits"], batch["logits"], atol=1e-5, rtol=1e-5)


@pytest.mark.xdist_group("ray")  # one local Ray cluster at a time (pytest -n)
def test_training_with_the_ray_collector(ray_cluster, tmp_path):
    config = TrainConfig(
        env=ENV, **{**BASE, "algo": "dcrl", "log_dir": str(tmp_path)}, collector="ray"
    )
    summary = train(config.validate())
    assert summary["frames"] == 256 and summary["updates"] == 8
    assert (tmp_path / "summary.json").is_file()


def test_a_summary_appears_whole_or_not_at_all(tmp_path, monkeypatch):
    # a sweep copies a run's record once its summary.json exists, while other runs finish: a
    # crash between writing and renaming leaves no summary.json to copy half of
    from torchrl_dcrl.training import summary as summaries

    write_summary = summaries.write_summary
    path = write_summary(tmp_path, {"train_return": 0.5})
    assert json.loads(path.read_text()) == {"train_return": 0.5}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]

    def crash(*_):
        raise OSError("disk gone")

    monkeypatch.setattr(summaries.os, "replace", crash)
    other = tmp_path / "other"
    other.mkdir()
    with pytest.raises(OSError, match="disk gone"):
        write_summary(other, {"train_return": 0.7})
    assert not (other / "summary.json").exists()
