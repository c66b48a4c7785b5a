"""Faults lose nothing: each one injected, the run's reaction and what it leaves checked."""

from __future__ import annotations

import errno
import importlib.util
import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from torchrl_dcrl.envs import batched_privileged_env
from torchrl_dcrl.training import TrainConfig, a2c_defaults, faults, loop, main, ppo_defaults, train
from torchrl_dcrl.training import checkpoint as checkpoint_module
from torchrl_dcrl.training.checkpoint import CheckpointError, load_checkpoint
from torchrl_dcrl.training.faults import CollectionError, NonFiniteError

ROOT = Path(__file__).parents[1]
FRAMES_PER_UPDATE = 16 * 8  # A2C: 16 envs x 8 steps
A2C = {**a2c_defaults(), "env": "MiniGrid-Empty-5x5-v0"}  # as recipes/a2c_dcrl.py sets them


def _tmaze():
    spec = importlib.util.spec_from_file_location("corridor", ROOT / "docs/examples/corridor.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _a2c_argv(log_dir: Path, frames: int, *extra: str) -> list[str]:
    return ["--env", "MiniGrid-Empty-5x5-v0", "--total-frames", str(frames), "--eval-episodes",
            "0", "--no-progress", "--threads", "1", "--log-dir", str(log_dir), *extra]  # fmt: skip


def _rows(log_dir: Path, name: str = "fps") -> list[int]:
    path = log_dir / "metrics" / "scalars" / "train" / f"{name}.csv"
    if not path.is_file():
        return []
    return [int(float(line.split(",")[0])) for line in path.read_text().splitlines() if line]


@pytest.mark.parametrize("case", ["unwritable", "a file", "full disk"])
def test_a_bad_log_dir_is_one_line_before_any_env_or_network(case, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(loop, "build_agent", lambda *a: pytest.fail("built before the check"))
    monkeypatch.setattr(loop, "env_factory", lambda *a: pytest.fail("env before the check"))
    log_dir, reason = {
        "unwritable": ("/proc/nope", "cannot be created"),
        "a file": (tmp_path / "file", "not a directory"),
        "full disk": (tmp_path / "run", "the disk is full"),
    }[case]
    if case == "a file":
        log_dir.write_text("")
    if case == "full disk":

        def full(*args, **kwargs):
            raise OSError(errno.ENOSPC, "No space left on device")

        monkeypatch.setattr(faults.tempfile, "NamedTemporaryFile", full)
    assert main(a2c_defaults(), _a2c_argv(log_dir, 256), prog="a2c_dcrl.py") == 2
    err = capsys.readouterr().err.strip()
    assert err == f"a2c_dcrl.py: error: --log-dir {log_dir}: {reason}" or (
        err.startswith(f"a2c_dcrl.py: error: --log-dir {log_dir}: ") and reason in err
    )
    assert "\n" not in err


def test_a_full_disk_mid_checkpoint_keeps_the_previous_one_whole_and_stops(
    tmp_path, monkeypatch, capsys
):
    real_save = torch.save
    calls = []

    def save(obj, path, *args, **kwargs):
        calls.append(path)
        if len(calls) == 1:
            return real_save(obj, path, *args, **kwargs)
        Path(path).write_bytes(b"half a checkpoint")  # the disk fills up mid-write
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(checkpoint_module.torch, "save", save)
    log_dir = tmp_path / "run"
    argv = _a2c_argv(log_dir, 10 * FRAMES_PER_UPDATE, "--checkpoint-every", "2")
    assert main(a2c_defaults(), argv, prog="a2c_dcrl.py") == 1
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith(f"a2c_dcrl.py: could not write {log_dir / 'checkpoint.pt'}")
    assert "No space left on device" in err and "the previous checkpoint is kept" in err
    monkeypatch.setattr(checkpoint_module.torch, "save", real_save)
    assert load_checkpoint(log_dir)["frames"] == 2 * FRAMES_PER_UPDATE  # whole, loadable
    assert not list(log_dir.glob("*.tmp"))
    # and the run resumes from it to its budget
    assert main(A2C, ["--resume", str(log_dir), "--no-progress"], prog="a2c") == 0
    assert load_checkpoint(log_dir)["frames"] == 10 * FRAMES_PER_UPDATE


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_checkpoints_after_the_update_and_resume_loses_no_metric_row(sig, tmp_path):
    log_dir = tmp_path / "run"
    frames = 400 * FRAMES_PER_UPDATE  # far more than runs before the signal
    cmd = [sys.executable, str(ROOT / "recipes" / "a2c_dcrl.py"), *_a2c_argv(log_dir, frames)]
    process = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while len(_rows(log_dir)) < 3 and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    process.send_signal(sig)
    _, stderr = process.communicate(timeout=120)
    assert process.returncode == 128 + sig, stderr[-2000:]
    last = stderr.strip().splitlines()[-1]
    assert last.startswith(f"a2c_dcrl.py: {signal.Signals(sig).name}: stopped after update ")
    assert f"--resume {log_dir}" in last
    stopped = load_checkpoint(log_dir)["frames"]
    assert 3 * FRAMES_PER_UPDATE <= stopped < frames
    assert _rows(log_dir)[-1] == stopped  # every logged update is in the checkpoint
    if sig == signal.SIGINT:
        return  # the resume path is the same for both
    # continue to the same budget (shortened: the resume reads its budget from --total-frames)
    budget = stopped + 3 * FRAMES_PER_UPDATE
    resumed = subprocess.run(
        [sys.executable, str(ROOT / "recipes" / "a2c_dcrl.py"), "--resume", str(log_dir),
         "--total-frames", str(budget), "--no-progress", "--threads", "1"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    steps = _rows(log_dir)
    assert steps == list(range(FRAMES_PER_UPDATE, budget + 1, FRAMES_PER_UPDATE))


def test_a_nan_loss_stops_the_run_naming_the_term_and_keeps_the_last_finite_checkpoint(
    tmp_path, monkeypatch
):
    from torchrl_dcrl import DualCriticLoss

    real_forward = DualCriticLoss.forward
    calls = []

    def forward(self, tensordict):
        out = real_forward(self, tensordict)
        calls.append(1)
        if len(calls) == 3:  # A2C: one loss call per update, so update 3
            out["loss_objective"] = out["loss_objective"] * math.nan
        return out

    monkeypatch.setattr(DualCriticLoss, "forward", forward)
    config = TrainConfig(
        **a2c_defaults(), env="MiniGrid-Empty-5x5-v0", total_frames=10 * FRAMES_PER_UPDATE,
        log_dir=str(tmp_path), progress=False, eval_episodes=0, checkpoint_every=1, threads=1,
    )  # fmt: skip
    with pytest.raises(NonFiniteError) as err:
        train(config)
    message = str(err.value)
    assert message.startswith("update 3 (frames 256-384): non-finite loss term ")
    assert "loss_objective = nan" in message and "last checkpoint is kept" in message
    stored = load_checkpoint(tmp_path)
    assert stored["frames"] == 2 * FRAMES_PER_UPDATE
    assert all(torch.isfinite(v).all() for v in stored["loss"].values() if v.is_floating_point())
    monkeypatch.setattr(DualCriticLoss, "forward", real_forward)
    config.resume = str(tmp_path)
    assert train(config)["frames"] == 10 * FRAMES_PER_UPDATE


def _a2c_config(tmp_path, updates: int) -> TrainConfig:
    return TrainConfig(
        **a2c_defaults(), env="MiniGrid-Empty-5x5-v0", total_frames=updates * FRAMES_PER_UPDATE,
        log_dir=str(tmp_path), progress=False, eval_episodes=0, checkpoint_every=1, threads=1,
    )  # fmt: skip


def test_a_policy_whose_outputs_overflow_is_a_diverged_run_judged_from_its_values(
    tmp_path, monkeypatch
):
    real_update = loop.update

    def update(agent, *args, **kwargs):
        metrics = real_update(agent, *args, **kwargs)
        head = [m for m in agent.actor.modules() if isinstance(m, torch.nn.Linear)][-1]
        with torch.no_grad():  # finite parameters whose logits overflow: inf - inf is nan
            head.weight.fill_(3e38)
            head.weight[::2].fill_(-3e38)
        return metrics

    monkeypatch.setattr(loop, "update", update)
    with pytest.raises(NonFiniteError) as err:
        train(_a2c_config(tmp_path, 5))
    message = str(err.value)
    assert message.startswith("after update 1 (128 frames) the actor's action probabilities are ")
    assert "its largest parameter is 3e+38: the run diverged" in message
    assert load_checkpoint(tmp_path)["frames"] == FRAMES_PER_UPDATE


def test_an_env_error_that_mentions_nan_is_still_an_env_error(tmp_path):
    """The run is judged diverged from the policy's values, never from an exception's words."""

    class NanWords(_Crashing):
        def __init__(self):
            super().__init__()
            step = self.env_class.step

            def step_with_words(env, action):
                if type(env).calls == 399:
                    raise RuntimeError("nan in the simulator's contact solver (inf pressure)")
                return step(env, action)

            self.env_class.step = step_with_words

    with pytest.raises(CollectionError, match=r"RuntimeError: nan in the simulator's contact"):
        train(_crash_config(tmp_path, "single"), env=NanWords())


def test_a_collapsed_policy_is_a_warning_and_a_summary_field(tmp_path, capsys):
    argv = _a2c_argv(tmp_path, 40 * FRAMES_PER_UPDATE, "--lr", "3", "--max-grad-norm", "1e9")
    assert main(a2c_defaults(), ["--env", "MiniGrid-DoorKey-5x5-v0", *argv], prog="a2c") == 0
    assert (
        "warning: the policy's entropy has been below 1% of its maximum" in capsys.readouterr().err
    )
    health = json.loads((tmp_path / "summary.json").read_text())["health"]
    assert health["degenerate"] is True
    assert any("entropy" in line for line in health["warnings"])


def test_a_healthy_run_is_not_called_degenerate(tmp_path):
    config = TrainConfig(
        **a2c_defaults(), env="MiniGrid-Empty-5x5-v0", total_frames=20 * FRAMES_PER_UPDATE,
        log_dir=str(tmp_path), progress=False, eval_episodes=0, threads=1,
    )  # fmt: skip
    health = train(config)["health"]
    assert health["degenerate"] is False and health["warnings"] == []


class _Crashing:
    """A T-maze factory whose envs raise at their 400th step, counted over all of them."""

    def __init__(self):
        tmaze = _tmaze()

        class Crashing(tmaze.TMaze):
            calls = 0

            def step(self, action):
                Crashing.calls += 1
                if Crashing.calls == 400:
                    raise RuntimeError("simulator crashed at step 400")
                return super().step(action)

        self.env_class = Crashing
        self.__name__ = "crashing_maze"

    def __call__(self, num_envs, seed):
        return batched_privileged_env(self.env_class, num_envs, "goal", seed=seed, device="cpu")


def _crash_config(tmp_path, collector: str) -> TrainConfig:
    return TrainConfig(
        **ppo_defaults(num_envs=4, steps_per_env=32, sequence_length=8, minibatch_size=32),
        total_frames=4096, log_dir=str(tmp_path), collector=collector, threads=1,
        progress=False, eval_episodes=0, checkpoint_every=1,
    )  # fmt: skip


def test_an_env_that_raises_mid_rollout_stops_the_run_naming_it_and_keeps_the_checkpoint(
    tmp_path,
):
    with pytest.raises(CollectionError) as err:
        train(_crash_config(tmp_path, "single"), env=_Crashing())
    message = str(err.value)
    # 4 envs: the 400th step is in the fourth batch of 128 frames
    assert message.startswith("collecting from custom:crashing_maze failed after 384 frames")
    assert "RuntimeError: simulator crashed at step 400" in message
    assert load_checkpoint(tmp_path)["frames"] == 384


@pytest.mark.slow
def test_a_crashed_collector_worker_is_reported_the_same_way(tmp_path):
    # the worker's failure surfaces after TorchRL's 60 s weight-sync timeout
    with pytest.raises(CollectionError, match=r"worker 0 \(exit code 1\)"):
        train(_crash_config(tmp_path, "async"), env=_Crashing())
    assert load_checkpoint(tmp_path)["frames"] == 384


def test_a_checkpoint_of_another_format_or_other_networks_is_one_line_naming_the_difference(
    tmp_path, capsys
):
    log_dir = tmp_path / "run"
    assert main(a2c_defaults(), _a2c_argv(log_dir, FRAMES_PER_UPDATE), prog="a2c") == 0
    path = log_dir / "checkpoint.pt"
    state = torch.load(path, weights_only=False)
    assert state["format"] == checkpoint_module.FORMAT and state["package_version"]
    torch.save({**state, "format": 0, "package_version": "0.0.1"}, path)
    with pytest.raises(CheckpointError, match=r"format 0 \(torchrl-dcrl 0.0.1\).*reads format 1"):
        load_checkpoint(log_dir)
    weights = dict(state["loss"])
    key = next(k for k in weights if k.endswith("weight"))
    weights[key] = torch.zeros(3, 3)
    torch.save({**state, "loss": weights, "package_version": "9.9"}, path)
    assert main(A2C, ["--resume", str(log_dir), "--no-progress"], prog="a2c") == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "networks differ" in err and key in err and "(3, 3)" in err
    assert "written by torchrl-dcrl 9.9" in err


#: updates of 64 envs x 64 steps (about a second each): the second signal lands inside the
#: update the first one lets finish, even when a loaded machine reads the run's stderr late
LONG_UPDATES = ("--num-envs", "64", "--steps-per-env", "64")


def test_a_second_signal_stops_at_once(tmp_path):
    log_dir = tmp_path / "run"
    cmd = [sys.executable, str(ROOT / "recipes" / "a2c_dcrl.py"),
           *_a2c_argv(log_dir, 400 * FRAMES_PER_UPDATE, *LONG_UPDATES)]  # fmt: skip
    process = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not _rows(log_dir) and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    process.send_signal(signal.SIGTERM)
    for line in process.stderr:  # the run says it got the first one
        if line.startswith("SIGTERM: stopping after the current update"):
            break
    process.send_signal(signal.SIGTERM)  # the first restored the default handler
    process.communicate(timeout=60)
    assert process.returncode == -signal.SIGTERM  # killed by it, no checkpoint step
