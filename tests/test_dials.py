"""The dials of the privileged state's quality, on real MiniGrid rollouts."""

import pytest
import torch
from torchrl.envs import ExplorationType, check_env_specs, set_exploration_type

from torchrl_dcrl.envs import StateDial, make_dial, make_env
from torchrl_dcrl.modules import make_actor, make_oracle_critic, observation_keys
from torchrl_dcrl.modules.encoders import GridEncoder, code_bounds

ENV = "MiniGrid-DoorKey-5x5-v0"


def rollouts(dial: StateDial | None, steps: int = 30, seed: int = 3):
    """A random-action rollout of 4 envs, with ``dial`` on the state; the same actions and
    seeds with and without it, so the two states differ by the dial alone."""
    env = make_env(ENV, num_envs=4, agent_view_size=3, seed=seed, max_episode_steps=10)
    spec = env.observation_spec["state"]
    if dial is not None:
        env.append_transform(dial)
    torch.manual_seed(seed)
    actions = torch.randint(0, 7, (steps, 4))

    def policy(td):
        t = policy.t
        policy.t += 1
        return td.set("action", torch.nn.functional.one_hot(actions[t], 7))

    policy.t = 0
    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
        return env, spec, env.rollout(steps, policy, break_when_any_done=False)


def conditioned(state: torch.Tensor, spec) -> torch.Tensor:
    """Each channel to [0, 1] from the spec's bounds, computed here from code_bounds."""
    low, high = code_bounds(spec[0])
    return (state.float() - low.float()) / (high - low).clamp_min(1).float()


@pytest.fixture(scope="module")
def clean():
    _, spec, rollout = rollouts(None)
    return spec, rollout


def test_at_its_neutral_level_each_dial_hands_on_the_conditioned_state(clean):
    spec, rollout = clean
    expected = conditioned(rollout["state"], spec)
    assert expected.max() == 1.0 and expected.min() == 0.0  # codes that span their range
    for dial, level in (("noise", 0), ("distractors", 0), ("scale", 1), ("mask", 0)):
        env, _, dialed = rollouts(StateDial(dial, level))
        assert dialed["state"].dtype == torch.float32
        torch.testing.assert_close(dialed["state"], expected)
        torch.testing.assert_close(
            dialed["next", "state"], conditioned(rollout["next", "state"], spec)
        )
        assert torch.equal(dialed["observation"], rollout["observation"])  # the state alone


def test_noise_has_the_sigma_it_is_given_in_units_of_each_channels_range(clean):
    spec, rollout = clean
    _, _, noisy = rollouts(StateDial("noise", 0.3, seed=1))
    error = noisy["state"] - conditioned(rollout["state"], spec)
    assert error.numel() > 5000
    assert abs(float(error.std()) - 0.3) < 0.01 and abs(float(error.mean())) < 0.01
    again = rollouts(StateDial("noise", 0.3, seed=2))[2]["state"]
    assert not torch.equal(again, noisy["state"])  # its own stream, seeded


def test_distractors_append_standard_normal_channels_and_keep_the_state(clean):
    spec, rollout = clean
    env, _, dialed = rollouts(StateDial("distractors", 8))
    assert dialed["state"].shape[-1] == 3 + 8
    assert env.observation_spec["state"].shape[-1] == 11
    torch.testing.assert_close(dialed["state"][..., :3], conditioned(rollout["state"], spec))
    extra = dialed["state"][..., 3:]
    assert abs(float(extra.mean())) < 0.05 and abs(float(extra.std()) - 1.0) < 0.05


def test_scale_multiplies_and_the_grid_encoder_does_not_undo_it(clean):
    spec, rollout = clean
    env, _, dialed = rollouts(StateDial("scale", 10.0))
    torch.testing.assert_close(dialed["state"], 10.0 * conditioned(rollout["state"], spec))
    critic = make_oracle_critic(env.observation_spec, observation_keys(env))
    grids = [m for m in critic.modules() if isinstance(m, GridEncoder)]
    state_grid = next(g for g in grids if g.conv[0].in_channels == 3 and g.coding == "raw")
    flat = dialed["state"].reshape(-1, *dialed["state"].shape[-3:])
    # what reaches the convolutions is the dialed state itself, permuted to channels first
    torch.testing.assert_close(state_grid.condition(flat), flat.permute(0, 3, 1, 2))
    assert float(state_grid.condition(flat).max()) == pytest.approx(10.0)


def test_mask_zeroes_the_same_fraction_of_entries_at_every_step(clean):
    spec, rollout = clean
    _, _, dialed = rollouts(StateDial("mask", 0.5, seed=4))
    expected = conditioned(rollout["state"], spec)
    d, e = dialed["state"].flatten(0, 1), expected.flatten(0, 1)  # [steps, W, H, C]
    seen = (e != 0).any(0)  # entries whose true value is not always 0: a mask shows on them
    masked = ((d == 0) | (e == 0)).all(0) & seen  # zero wherever the truth is not
    kept = (d == e).all(0) & seen
    assert torch.equal(masked ^ kept, seen)  # each entry masked at every step, or never
    share = float(masked.sum() / seen.sum())
    assert int(seen.sum()) >= 30 and 0.25 < share < 0.75, (int(seen.sum()), share)


def test_the_dialed_env_passes_torchrls_spec_check_and_the_networks_read_it():
    env, _, dialed = rollouts(StateDial("distractors", 4))
    check_env_specs(env)
    keys = observation_keys(env)
    assert "state" not in keys  # still the privileged state: the actor never reads it
    actor = make_actor(env.observation_spec, env.action_spec, keys)
    critic = make_oracle_critic(env.observation_spec, keys)
    assert "state" not in actor.in_keys
    with torch.no_grad():
        out = critic(
            dialed[:, :1]
            .squeeze(1)
            .select(*critic.in_keys, strict=False)
            .clone()
            .update({"oracle_h": torch.zeros(4, 1, 64), "oracle_c": torch.zeros(4, 1, 64)})
        )
    assert out["oracle_value"].shape == (4, 1) and torch.isfinite(out["oracle_value"]).all()


def test_at_a_neutral_level_the_oracle_critic_computes_what_it_computes_without_a_dial(clean):
    # so a dial's level 0 is the default's run, and the study reads the default's cells there:
    # same initialization, same values on the same real rollout, with and without the dial
    _, rollout = clean

    def values(env, batch):
        torch.manual_seed(0)
        critic = make_oracle_critic(env.observation_spec, observation_keys(env))
        hidden = {"oracle_h": torch.zeros(4, 1, 64), "oracle_c": torch.zeros(4, 1, 64)}
        with torch.no_grad():
            td = batch[:, 5].select(*critic.in_keys, strict=False).clone().update(hidden)
            return critic(td)["oracle_value"]

    plain = make_env(ENV, num_envs=4, agent_view_size=3, seed=3, max_episode_steps=10)
    expected = values(plain, rollout)
    assert expected.std() > 0  # states that differ between the envs
    for dial, level in (("noise", 0), ("distractors", 0), ("scale", 1), ("mask", 0)):
        env, _, dialed = rollouts(StateDial(dial, level))
        torch.testing.assert_close(values(env, dialed), expected, rtol=1e-5, atol=1e-6)


def test_the_layernorm_undoes_the_scale_dial_and_without_it_the_dial_changes_the_values():
    # why part 3's scale dial runs without the LayerNorm: the encoders' biases start at zero,
    # so conv, ReLU and Linear scale with the input and the LayerNorm divides the scale out
    # (at initialization, on a real rollout); without the LayerNorm the values move
    def values(norm: str, scale: float) -> torch.Tensor:
        env, _, batch = rollouts(StateDial("scale", scale))
        torch.manual_seed(0)
        encoder = {"grid_coding": "scale", "embedding_norm": norm}
        critic = make_oracle_critic(env.observation_spec, observation_keys(env), encoder=encoder)
        hidden = {"oracle_h": torch.zeros(4, 1, 64), "oracle_c": torch.zeros(4, 1, 64)}
        with torch.no_grad():
            steps = [batch[:, t].select(*critic.in_keys, strict=False) for t in range(0, 30, 3)]
            return torch.cat([critic(td.clone().update(hidden))["oracle_value"] for td in steps])

    for scale in (3.0, 10.0, 30.0):
        torch.testing.assert_close(values("layer", scale), values("layer", 1.0))
    plain, scaled = values("none", 1.0), values("none", 10.0)
    assert plain.std() > 0.01  # the states differ, and so do their values
    assert (scaled - plain).abs().mean() > plain.std()


@pytest.mark.parametrize(
    ("text", "message"),
    [("noise=-0.1", "sigma >= 0"), ("distractors=2.5", "whole number"), ("scale=0", "> 0"),
     ("mask=1", r"\[0, 1\)"), ("blur=1", "dial must be one of"), ("noise", "<dial>=<level>"),
     ("noise=x", "<dial>=<level>")],
)  # fmt: skip
def test_bad_dials_are_refused_naming_the_dial_and_its_range(text, message):
    with pytest.raises(ValueError, match=message):
        make_dial(text)


def test_a_dial_on_a_state_without_bounds_or_before_the_state_is_refused():
    from torchrl.data import Composite, Unbounded

    with pytest.raises(ValueError, match="'state'.*not finite"):
        StateDial("noise", 0.1).transform_observation_spec(
            Composite(state=Unbounded(shape=(3, 3, 3)))
        )
    with pytest.raises(KeyError, match="put the dial after PrivilegedState"):
        StateDial("noise", 0.1).transform_observation_spec(
            Composite(observation=Unbounded(shape=(3,)))
        )


def test_a_run_with_a_state_dial_trains_and_its_actor_loads_back(tmp_path):
    from torchrl_dcrl.training import TrainConfig, a2c_defaults, train
    from torchrl_dcrl.training.config import ConfigError
    from torchrl_dcrl.training.evaluation import load_trained_actor

    config = TrainConfig(
        **{
            **a2c_defaults(),
            "env": "MiniGrid-Empty-5x5-v0",
            "algo": "uaac",
            "state_dial": "distractors=4",
            "total_frames": 256,
            "eval_episodes": 2,
            "log_dir": str(tmp_path / "run"),
            "progress": False,
            "threads": 1,
        }  # fmt: skip
    ).validate()
    summary = train(config)
    assert summary["frames"] >= 256
    actor, loaded, _ = load_trained_actor(str(tmp_path / "run"))  # the critics rebuilt dialed
    assert loaded.state_dial == "distractors=4" and "state" not in actor.in_keys
    with pytest.raises(ConfigError, match="--state-dial: the noise dial takes sigma >= 0"):
        TrainConfig(env=ENV, state_dial="noise=-1").validate()
