import importlib.util
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from torchrl_dcrl.training import (
    ALGORITHMS,
    TrainConfig,
    a2c_defaults,
    evaluate,
    ppo_defaults,
    train,
)
from torchrl_dcrl.training.evaluation import load_trained_actor
from torchrl_dcrl.training.plotting import read_scalar

ROOT = Path(__file__).parents[1]
ENV = "MiniGrid-Empty-Random-6x6-v0"
SMALL = {
    "env": ENV,
    "num_envs": 4,
    "hidden_size": 16,
    "eval_episodes": 4,
    "progress": False,
    "agent_view_size": 3,
    "trunks": "separate",  # these tests read each network's own keys and metrics
}
PPO_SMALL = {
    **ppo_defaults(),
    **SMALL,
    "steps_per_env": 32,
    "sequence_length": 16,
    "minibatch_size": 64,
    "epochs": 2,
    "total_frames": 256,
}
A2C_SMALL = {**a2c_defaults(), **SMALL, "total_frames": 256}


def run_recipe(script, *args, timeout=300):
    return subprocess.run(
        [sys.executable, str(ROOT / "recipes" / script), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
    )


def scalar_steps(log_dir, name="train/loss_objective"):
    steps, _ = read_scalar(Path(log_dir) / "metrics" / "scalars", name)
    return steps


@pytest.mark.parametrize("objective", ["ppo", "a2c"])
@pytest.mark.parametrize("algo", ALGORITHMS)
def test_every_algorithm_trains_checkpoints_and_evaluates(algo, objective, tmp_path):
    base = PPO_SMALL if objective == "ppo" else A2C_SMALL
    config = TrainConfig(
        **{**base, "algo": algo, "log_dir": str(tmp_path), "guide_decay_fraction": 1.0}
    ).validate()
    summary = train(config)
    assert summary["frames"] == 256
    assert 0.0 <= summary["eval_success_rate"] <= 1.0 and summary["episodes"] == 4
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    for key in (
        "frames",
        "wall_s",
        "fps",
        "train_return",
        "eval_return",
        "eval_success_rate",
        "config",
    ):
        assert key in on_disk
    assert on_disk["config"]["algo"] == algo
    assert (tmp_path / "checkpoint.pt").is_file() and (tmp_path / "config.json").is_file()
    assert len(scalar_steps(tmp_path)) == 256 // config.frames_per_batch
    critics = {"loss_critic_oracle", "loss_critic_standard"}
    logged = {p.stem for p in (tmp_path / "metrics" / "scalars" / "train").glob("*.csv")}
    expected = {
        "recurrent": {"loss_critic_standard"},
        "aac": {"loss_critic_oracle"},
        "uaac": {"loss_critic_oracle"},
        "oracle_guiding": {"loss_critic_oracle"},
    }
    assert logged & critics == expected.get(algo, critics)
    if algo == "oracle_guiding":
        _, keep = read_scalar(tmp_path / "metrics" / "scalars", "train/keep_probability")
        assert keep[0] > keep[-1]


def test_same_seed_same_metrics_other_seed_other_metrics(tmp_path):
    def losses(seed, name):
        config = TrainConfig(
            **{**PPO_SMALL, "seed": seed, "eval_episodes": 0, "log_dir": str(tmp_path / name)}
        )
        train(config.validate())
        return read_scalar(tmp_path / name / "metrics" / "scalars", "train/loss_critic_oracle")

    first, again, other = losses(3, "a"), losses(3, "b"), losses(4, "c")
    assert first == again
    assert first[1] != other[1]


def test_learning_curve_png_is_written(tmp_path):
    config = TrainConfig(
        **{**A2C_SMALL, "total_frames": 2048, "eval_episodes": 0, "log_dir": str(tmp_path)}
    )
    summary = train(config.validate())
    png = tmp_path / "learning_curve.png"
    assert summary["learning_curve"] == str(png) and png.read_bytes()[:4] == b"\x89PNG"


def _cli(config: dict) -> list[str]:
    args = []
    for key, value in config.items():
        flag = "--" + key.replace("_", "-")
        if isinstance(value, bool):
            args.append(flag if value else "--no-" + flag[2:])
        else:
            args += [flag, str(value)]
    return args


def test_resume_after_kill_loses_and_repeats_no_metric_rows(tmp_path):
    log_dir = tmp_path / "run"
    # a budget far beyond the kill (a loaded machine may poll late), resumed past the kill
    config = {**A2C_SMALL, "total_frames": 32 * 400, "checkpoint_every": 5, "eval_episodes": 2}
    args = [*_cli(config), "--log-dir", str(log_dir)]
    process = subprocess.Popen(
        [sys.executable, str(ROOT / "recipes" / "a2c_dcrl.py"), *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        cwd=ROOT,
    )
    deadline = time.time() + 120
    while time.time() < deadline:  # kill after the second checkpoint, mid-interval
        steps = scalar_steps(log_dir)
        if len(steps) >= 12:
            break
        time.sleep(0.05)
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    killed = len(scalar_steps(log_dir))
    assert 10 <= killed < 400, "the run finished before it was killed"
    n = max(40, killed + 10)  # past the kill: the resume repeats the rows after the checkpoint
    resumed = run_recipe(
        "a2c_dcrl.py", "--resume", str(log_dir), "--total-frames", str(32 * n), "--no-progress"
    )
    assert resumed.returncode == 0, resumed.stderr
    steps = scalar_steps(log_dir)
    assert steps == [32 * (i + 1) for i in range(n)], "duplicate or missing rows"
    summary = json.loads((log_dir / "summary.json").read_text())
    assert summary["frames"] == 32 * n and summary["updates"] == n


def test_a_flag_given_on_resume_sets_the_loss_and_optimizer_and_the_checkpoint_the_weights(
    tmp_path,
):
    from torchrl_dcrl.training.checkpoint import CheckpointError, load_checkpoint
    from torchrl_dcrl.training.loop import setup

    train(TrainConfig(**{**A2C_SMALL, "eval_episodes": 0, "log_dir": str(tmp_path)}).validate())
    stored = load_checkpoint(tmp_path)

    def resumed(**flags):
        config = TrainConfig(resume=str(tmp_path), **flags)
        config.given = frozenset({"resume", *flags})  # as the typed flags would
        return setup(config)

    given = {"entropy_coeff": 0.125, "critic_coeff": 0.75, "clip_epsilon": 0.3, "lr": 2.5e-4}
    given |= {"optimizer_eps": 1e-6, "rmsprop_alpha": 0.9}
    run = resumed(**given)
    loss, (group,) = run.agent.loss, run.optimizer.param_groups
    # the checkpoint holds other values than the typed ones, so the test tells them apart
    assert all(stored["config"][name] != value for name, value in given.items())
    for name in ("entropy_coeff", "critic_coeff", "clip_epsilon"):
        assert getattr(loss, name).item() == pytest.approx(given[name]), name
    assert (group["lr"], group["eps"], group["alpha"]) == (2.5e-4, 1e-6, 0.9)
    # the checkpoint still brings what was learned: weights and the optimizer's moments
    params = dict(loss.named_parameters())
    assert params and all(torch.equal(p, stored["loss"][n]) for n, p in params.items())
    moments = [s["square_avg"] for s in stored["optimizer"]["state"].values()]
    assert moments and any(m.abs().sum() > 0 for m in moments)
    here = [s["square_avg"] for s in run.optimizer.state_dict()["state"].values()]
    assert all(torch.equal(a, b) for a, b in zip(here, moments, strict=True))
    # nothing given: the checkpoint's run as it was
    plain = resumed()
    assert plain.agent.loss.entropy_coeff.item() == pytest.approx(stored["config"]["entropy_coeff"])
    assert plain.optimizer.param_groups[0]["lr"] == stored["config"]["lr"]
    # the optimizer's moments belong to its kind: another is a clash, named
    with pytest.raises(CheckpointError, match=r"--optimizer 'rmsprop' \(got 'adam'\)"):
        resumed(optimizer="adam")


def test_a_resume_that_moves_a_schedules_horizon_says_so_and_the_run_follows_the_new_one(
    tmp_path, capsys
):
    import dataclasses

    from torchrl_dcrl.training.agent import horizon_moves
    from torchrl_dcrl.training.loop import setup

    def resumed(log_dir, **flags):
        config = TrainConfig(resume=str(log_dir), **flags)
        config.given = frozenset({"resume", *flags})  # as the typed flags would
        return config

    # a linear beta from 0.5 to 0 over 256 frames ends at 0; over 512 frames, the first update
    # after the resume (its batch of 32 ends at frame 288) reads 0.5 * (1 - 288 / 512)
    quiet = {**A2C_SMALL, "eval_episodes": 0}
    linear = {**quiet, "beta_schedule": "linear", "beta": 0.5, "beta_end": 0.0}
    train(TrainConfig(**linear, log_dir=str(tmp_path / "beta")).validate())
    capsys.readouterr()
    train(resumed(tmp_path / "beta", total_frames=512))
    err = capsys.readouterr().err
    assert "linear beta schedule runs over 512 frames, not 256" in err
    assert "the next update's beta (frame 288) is 0.2188, not 0" in err
    steps, betas = read_scalar(tmp_path / "beta" / "metrics" / "scalars", "train/beta")
    assert betas[steps.index(256)] == pytest.approx(0.0)  # the run before the resume
    assert betas[steps.index(288)] == pytest.approx(0.21875)
    # Oracle Guiding keeps the state with probability 1 - frames / (fraction * budget): the
    # first batch after the resume is collected at keep-probability 1 - 256 / 512
    guiding = {**linear, "algo": "oracle_guiding", "guide_decay_fraction": 1.0}
    train(TrainConfig(**guiding, log_dir=str(tmp_path / "og")).validate())
    capsys.readouterr()
    run = setup(resumed(tmp_path / "og", total_frames=512))
    err = capsys.readouterr().err
    assert run.agent.guide_schedule(run.state.frames) == pytest.approx(0.5)
    assert "Oracle Guiding's decay runs over 512 frames, not 256" in err
    assert "keep-probability of the next batch (frame 256) is 0.5, not 0" in err
    assert "beta" not in err  # one critic: no beta to mix, whatever the schedule
    # a budget cut below the frames trained runs no update: nothing to say, though the beta
    # of frame 288 differs between the horizons (0.5 * (1 - 288 / 1024) against 0)
    interrupted = TrainConfig(**{**linear, "total_frames": 1024})
    cut = dataclasses.replace(interrupted, total_frames=128)
    assert horizon_moves(interrupted, cut, frames=256) == []
    assert horizon_moves(interrupted, dataclasses.replace(cut, total_frames=257), frames=256)
    # the same budget, or a constant beta: nothing said
    for log_dir, flags in (("og", {}), ("beta", {"total_frames": 512}), ("constant", {})):
        if log_dir == "constant":
            train(TrainConfig(**quiet, log_dir=str(tmp_path / log_dir)).validate())
            flags = {"total_frames": 512}
        capsys.readouterr()
        setup(resumed(tmp_path / log_dir, **flags))
        assert "warning" not in capsys.readouterr().err, (log_dir, flags)


def test_corrupted_or_mismatched_checkpoint_is_an_error(tmp_path):
    config = TrainConfig(**{**A2C_SMALL, "eval_episodes": 0, "log_dir": str(tmp_path)})
    train(config.validate())
    mismatch = run_recipe(
        "a2c_dcrl.py", "--resume", str(tmp_path), "--env", "MiniGrid-DoorKey-5x5-v0"
    )
    assert mismatch.returncode == 2 and "was trained with --env" in mismatch.stderr
    (tmp_path / "checkpoint.pt").write_bytes(b"not a checkpoint")
    corrupted = run_recipe("a2c_dcrl.py", "--resume", str(tmp_path))
    assert corrupted.returncode == 2 and "corrupted" in corrupted.stderr
    missing = run_recipe("ppo_dcrl.py", "--resume", str(tmp_path / "nowhere"))
    assert missing.returncode == 2 and "no checkpoint" in missing.stderr
    for result in (mismatch, corrupted, missing):
        assert "Traceback" not in result.stderr and len(result.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize(
    "args, message",
    [
        (["--algo", "sac"], "--algo"),
        (["--env", "MiniGrid-NoSuchEnv-v0"], "MiniGrid-NoSuchEnv-v0"),
        (["--beta", "1.5"], "--beta"),
        (["--sequence-length", "5"], "--sequence-length"),
    ],
)
def test_bad_flags_exit_with_one_line(args, message, tmp_path):
    result = run_recipe(
        "ppo_dcrl.py", *args, "--total-frames", "256", "--log-dir", str(tmp_path / "run")
    )
    assert result.returncode == 2
    assert message in result.stderr and "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_every_fixed_choice_option_is_checked_when_set_from_python():
    from torchrl_dcrl.modules.encoders import EMBEDDING_NORMS, GRID_CODINGS
    from torchrl_dcrl.modules.shared import TRUNKS
    from torchrl_dcrl.training.config import ConfigError, choices

    found = choices()
    assert set(found) == {
        "algo", "objective", "beta_schedule", "miniworld_state", "previous_action", "optimizer",
        "grad_clip", "grid_coding", "embedding_norm", "logger", "collector", "memory", "trunks",
    }  # fmt: skip
    assert found["objective"] == ("ppo", "a2c") and found["algo"] == ALGORITHMS
    # the encoder's own lists are the config's
    assert found["grid_coding"] == GRID_CODINGS and found["embedding_norm"] == EMBEDDING_NORMS
    assert found["trunks"] == ("auto", *TRUNKS)
    for name, allowed in found.items():
        flag = name.replace("_", "-")
        listed = ", ".join(allowed[:-1]) + f" or {allowed[-1]}"
        with pytest.raises(ConfigError, match=rf"^--{flag} must be {listed}, got 'bogus'$"):
            TrainConfig(env=ENV, **{name: "bogus"}).validate()


def test_help_documents_every_flag():
    out = run_recipe("a2c_dcrl.py", "--help").stdout
    for flag in (
        "--env",
        "--algo",
        "--beta",
        "--total-frames",
        "--num-envs",
        "--agent-view-size",
        "--seed",
        "--log-dir",
        "--resume",
        "--device",
        "--collector",
    ):
        assert flag in out


def test_recipe_cli_and_evaluate_script(tmp_path):
    train_run = run_recipe(
        "ppo_dcrl.py", *_cli({**PPO_SMALL, "total_frames": 512}), "--log-dir", str(tmp_path)
    )
    assert train_run.returncode == 0, train_run.stderr
    assert "eval without state" in train_run.stdout
    gif = tmp_path / "episode.gif"
    result = run_recipe("evaluate.py", str(tmp_path), "--episodes", "5", "--gif", str(gif))
    assert result.returncode == 0, result.stderr
    assert "5 episodes without the state" in result.stdout and "success" in result.stdout
    assert gif.read_bytes()[:3] == b"GIF"
    bad = run_recipe("evaluate.py", str(tmp_path / "nowhere"))
    assert bad.returncode == 2 and "no checkpoint" in bad.stderr


def test_multi_collector_gives_the_same_batch_layout(tmp_path):
    config = TrainConfig(
        **{
            **PPO_SMALL,
            "collector": "multi",
            "num_workers": 2,
            "log_dir": str(tmp_path),
            "eval_episodes": 0,
        }
    )
    summary = train(config.validate())
    assert summary["frames"] == 256 and summary["updates"] == 2
    assert torch.isfinite(
        torch.tensor(read_scalar(tmp_path / "metrics" / "scalars", "train/loss_objective")[1])
    ).all()


def test_observation_keys_choose_what_the_networks_read(tmp_path):
    from torchrl_dcrl.training import ConfigError, build_agent

    config = TrainConfig(**{**A2C_SMALL, "algo": "dcrl", "observation_keys": "observation"})
    agent = build_agent(config.validate())
    for network in (agent.actor, agent.standard_critic, agent.oracle_critic):
        assert "direction" not in network.in_keys and "observation" in network.in_keys
    assert "state" in agent.oracle_critic.in_keys
    config.observation_keys = "observation,heading"
    with pytest.raises(ConfigError, match="'heading' is not an observation .* direction"):
        build_agent(config)
    summary = train(
        TrainConfig(
            **{**A2C_SMALL, "observation_keys": "observation", "log_dir": str(tmp_path)}
        ).validate()
    )
    assert summary["frames"] == 256 and summary["episodes"] == 4


def test_async_collector_batches_continue_each_other_and_the_policy_lags_one_update(tmp_path):
    from torchrl_dcrl.training.loop import collect, setup

    config = TrainConfig(
        **{**PPO_SMALL, "algo": "dcrl", "collector": "async", "log_dir": str(tmp_path)}
    ).validate()
    run = setup(config)
    run.config.total_frames = 3 * config.frames_per_batch
    batches = []
    for batch in collect(run):
        batches.append(batch.clone())
        if len(batches) == 1:  # an update between the batches: new actor weights
            with torch.no_grad():
                for p in run.agent.actor.parameters():
                    p.add_(0.05 * torch.randn_like(p))
    assert [b.shape for b in batches] == [(4, 32)] * 3
    for before, after in zip(batches, batches[1:], strict=False):
        # each env's next batch starts where its last one ended (or at a reset)
        running = ~before["next", "done"][:, -1, 0]
        assert running.any()
        torch.testing.assert_close(
            before["next", "observation"][running, -1], after["observation"][running, 0]
        )
        for key in ("actor_h", "oracle_h", "standard_h"):  # recurrent states carried over
            torch.testing.assert_close(
                before["next", key][running, -1], after[key][running, 0], atol=1e-6, rtol=0
            )
    # batch 2 was being collected during the update after batch 1; batch 3 acts with the new
    # weights: its recorded log-probabilities are those of the updated actor
    from torchrl.envs import ExplorationType, set_exploration_type
    from torchrl.modules import set_recurrent_mode

    last = batches[2]
    with torch.no_grad(), set_recurrent_mode(True), set_exploration_type(ExplorationType.RANDOM):
        dist = run.agent.actor.get_dist(last.select(*run.agent.actor.in_keys, strict=False))
    torch.testing.assert_close(
        dist.log_prob(last["action"]), last["action_log_prob"], atol=1e-4, rtol=0
    )


def test_ppo_minibatches_draw_every_slice_once_per_epoch_from_a_reused_buffer():
    from tensordict import TensorDict

    from torchrl_dcrl.training.learner import minibatches, slice_buffer

    config = TrainConfig(**{**PPO_SMALL, "epochs": 3}).validate()  # 4 envs x 32, slices of 16
    buffer = slice_buffer(config)
    for offset in (0, 1000):  # two updates through the same buffer
        steps = torch.arange(offset, offset + 128).reshape(4, 32, 1)
        batch = TensorDict(step=steps, batch_size=[4, 32])
        drawn = list(minibatches(batch, config, buffer))
        assert len(drawn) == 3 * 2 and all(mb.batch_size == (4, 16) for mb in drawn)
        for epoch in range(3):
            firsts = torch.cat([mb["step"][:, 0, 0] for mb in drawn[2 * epoch : 2 * epoch + 2]])
            # every slice once: the 8 slice starts of this batch, each a whole run of 16 steps
            assert sorted(firsts.tolist()) == [offset + 16 * i for i in range(8)]
            for mb in drawn[2 * epoch : 2 * epoch + 2]:
                assert (mb["step"].diff(dim=1) == 1).all()


def test_popgym_runs_have_no_success_rate_and_say_so(tmp_path):
    if importlib.util.find_spec("popgym") is None:
        pytest.skip("POPGym is not installed (extra [popgym])")
    env = "popgym-RepeatPreviousEasy-v0"
    result = run_recipe("ppo_dcrl.py", *_cli({**PPO_SMALL, "env": env}), "--log-dir", str(tmp_path))
    assert result.returncode == 0, result.stderr
    assert "no success defined" in result.stdout and "nan%" not in result.stdout
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["eval_success_rate"] is None and -1 <= summary["eval_return"] <= 1
    assert not (tmp_path / "metrics" / "scalars" / "eval" / "success_rate.csv").exists()
    # the threshold is the suite's unless given: POPGym's returns lie in [-1, 1]
    actor, _, _ = load_trained_actor(tmp_path)
    assert math.isnan(evaluate(actor, env, episodes=4)["eval_success_rate"])
    assert evaluate(actor, env, episodes=4, success_above=-2.0)["eval_success_rate"] == 1.0
    assert evaluate(actor, env, episodes=4, success_above=2.0)["eval_success_rate"] == 0.0


def test_miniworld_trains_with_the_top_view_at_the_configured_resolution(tmp_path):
    if importlib.util.find_spec("miniworld") is None:  # importing it opens a display: don't
        pytest.skip("MiniWorld is not installed (extra [miniworld])")
    config = TrainConfig(
        **{
            **PPO_SMALL,
            "env": "MiniWorld-WallGap-v0",
            "obs_size": "16x24",
            "num_envs": 2,
            "total_frames": 128,
            "steps_per_env": 32,
            "eval_episodes": 1,
            "log_dir": str(tmp_path),
        }  # fmt: skip
    ).validate()
    summary = train(config)
    assert summary["frames"] == 128 and summary["config"]["miniworld_state"] == "top_view"
    _, stored, _ = load_trained_actor(tmp_path)
    assert stored.obs_size == "16x24" and stored.miniworld_state == "top_view"


def test_evaluation_counts_the_actions_the_policy_takes():
    from tensordict.nn import TensorDictModule
    from torchrl.envs.utils import step_mdp

    from torchrl_dcrl.envs import make_env

    class Always(torch.nn.Module):
        """Turns right (MiniGrid action 1) on even steps, steps forward (2) on odd ones."""

        def forward(self, steps):
            action = torch.where(steps % 2 == 0, 1, 2).squeeze(-1)
            return torch.nn.functional.one_hot(action, 3)

    actor = TensorDictModule(Always(), in_keys=["step_count"], out_keys=["action"])
    env = "MiniGrid-Dynamic-Obstacles-5x5-v0"  # 3 actions: left, right, forward
    result = evaluate(actor, env, episodes=3, num_envs=1, seed=0)
    # the same episodes stepped by hand: every step's action, counted independently
    replay = make_env(env, num_envs=1, seed=0)
    td, taken, ended = replay.reset(), [], 0
    while ended < 3:
        td = actor(td)
        taken.append(int(td["action"].argmax(-1)))
        td = replay.step(td)
        ended += int(td["next", "done"].item())
        td = replay.reset() if td["next", "done"].item() else step_mdp(td)
    expected = [taken.count(a) / len(taken) for a in range(3)]
    assert result["eval_action_freq"] == pytest.approx(expected)
    assert expected[0] == 0 and expected[1] > 0 and expected[2] > 0


def test_dcrl_at_beta_0_is_uaac_on_dcrls_random_stream(tmp_path, monkeypatch):
    """With beta 0 the history critic reaches nothing the actor or the oracle critic learn from:
    DCRL's run is UAAC's, bit for bit, once UAAC draws the history critic's initial weights too.
    (docs/results/popgym.md: the beta-0 runs are UAAC on other random streams.)"""
    import torchrl_dcrl.training.agent as agent_module

    def run(name: str, algo: str) -> dict[str, list[float]]:
        config = TrainConfig(
            **{**PPO_SMALL, "algo": algo, "beta": 0.0, "eval_episodes": 0, "threads": 1,
               "total_frames": 384, "log_dir": str(tmp_path / name)}
        )  # fmt: skip
        train(config.validate())
        scalars = tmp_path / name / "metrics" / "scalars"
        names = ("loss_objective", "loss_critic_oracle", "entropy", "grad_norm_actor")
        return {n: read_scalar(scalars, f"train/{n}")[1] for n in names}

    dcrl = run("dcrl", "dcrl")
    uaac = run("uaac", "uaac")
    build = agent_module._critic

    def draw_dcrls_history_critic(kind, slot, *args):
        if kind is None and slot == "standard":
            build("h", slot, *args)  # DCRL's draws, at the same point, then thrown away
            return None
        return build(kind, slot, *args)

    monkeypatch.setattr(agent_module, "_critic", draw_dcrls_history_critic)
    shifted = run("uaac_shifted", "uaac")
    assert len(dcrl["loss_objective"]) == 3
    assert shifted == dcrl  # the same numbers, not merely close
    assert uaac["loss_objective"] != dcrl["loss_objective"]  # the stream alone tells them apart


def test_the_agent_advances_its_own_schedules_and_readies_the_actor_for_deployment():
    from torchrl_dcrl.modules import OracleGuidance
    from torchrl_dcrl.objectives import DualGAE
    from torchrl_dcrl.training import build_agent

    config = TrainConfig(**{**A2C_SMALL, "algo": "oracle_guiding", "total_frames": 1000,
                            "guide_decay_fraction": 0.5}).validate()  # fmt: skip
    agent = build_agent(config)
    guide = next(m for m in agent.actor.modules() if isinstance(m, OracleGuidance))
    assert agent.advance(250) == {"keep_probability": 0.5}  # 1 -> 0 over 500 frames
    assert float(guide.keep_probability) == 0.5
    agent.deploy()
    assert float(guide.keep_probability) == 0.0
    scheduled = build_agent(
        TrainConfig(
            **{
                **A2C_SMALL,
                "algo": "dcrl",
                "beta_schedule": "linear",
                "beta": 0.0,
                "beta_end": 1.0,
                "total_frames": 1000,
            }
        ).validate()  # fmt: skip
    )
    estimator = scheduled.loss.value_estimator
    assert isinstance(estimator, DualGAE) and scheduled.advance(400) == {}
    assert int(estimator.frames) == 400  # what the linear schedule reads: beta 0.4 here
    assert estimator.schedule(int(estimator.frames)) == pytest.approx(0.4)


def test_identity_settings_are_those_that_shape_the_run():
    from torchrl_dcrl.training.config import identity_fields

    # what a resumed run may not change: the method, the env and its view, the networks, the
    # seed, the advantage's definition and the optimizer's kind (its moments are its own); the
    # budget, logging, collection and the optimizer's hyperparameters may change
    assert set(identity_fields()) == {
        "env", "algo", "objective", "beta", "beta_schedule", "beta_end", "beta_min", "beta_max",
        "agent_view_size", "miniworld_state", "obs_size", "num_envs", "steps_per_env",
        "hidden_size", "grid_coding", "embedding_norm", "memory", "trunks", "observation_keys",
        "seed", "gamma", "lmbda", "sequence_length", "state_dial", "detach_standard_head",
        "standard_critic_weight", "optimizer",
    }  # fmt: skip


def test_run_to_end_shows_each_batch_to_a_probe_before_its_update(tmp_path):
    from torchrl_dcrl.training.loop import run_to_end, setup

    config = TrainConfig(**{**A2C_SMALL, "algo": "dcrl", "log_dir": str(tmp_path)}).validate()
    run = setup(config)
    seen = []

    def on_batch(run, batch) -> None:  # the parameters that collected the batch, not yet stepped
        first = next(run.agent.actor.parameters())
        seen.append((run.state.updates, run.state.frames, batch.numel(), first.detach().clone()))

    summary = run_to_end(run, on_batch)
    per_batch = config.frames_per_batch
    assert [(u, f, n) for u, f, n, _ in seen] == [
        (i, i * per_batch, per_batch) for i in range(config.total_frames // per_batch)
    ]
    assert not torch.equal(seen[0][3], seen[-1][3])  # the updates ran between the calls
    assert summary["frames"] == config.total_frames
    assert (tmp_path / "checkpoint.pt").is_file()  # the loop's own checkpoint, probe or not
