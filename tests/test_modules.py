import importlib.util

import pytest
import torch
from torchrl.collectors import Collector
from torchrl.data import Bounded, OneHot
from torchrl.envs import ExplorationType, set_exploration_type
from torchrl.modules import set_recurrent_mode

from torchrl_dcrl import DualCriticLoss, DualGAE
from torchrl_dcrl.envs import RemovePrivilegedState, make_env
from torchrl_dcrl.modules import (
    GridEncoder,
    LinearDecay,
    ObservationEncoder,
    RecordRecurrentStates,
    collector_policy,
    make_actor,
    make_history_critic,
    make_oracle_critic,
    make_oracle_guiding_actor,
    make_state_critic,
    observation_keys,
    recurrent_primers,
    set_keep_probability,
)

HIDDEN_KEYS = ["actor_h", "actor_c", "oracle_h", "oracle_c", "standard_h", "standard_c"]


def dcrl_setup(env_id="MiniGrid-DoorKey-5x5-v0", num_envs=8, view=3, seed=0):
    torch.manual_seed(seed)
    # short episodes, so that restarts fall inside the collected sequences
    env = make_env(env_id, num_envs=num_envs, agent_view_size=view, seed=seed, max_episode_steps=20)
    keys = observation_keys(env)
    actor = make_actor(env.observation_spec, env.action_spec, keys)
    oracle = make_oracle_critic(env.observation_spec, keys)
    standard = make_history_critic(env.observation_spec, keys)
    policy = collector_policy(actor, oracle, standard)
    env.append_transform(recurrent_primers(policy))
    return env, actor, oracle, standard, policy


def collect(env, policy, steps=64):
    collector = Collector(env, policy, frames_per_batch=env.batch_size[0] * steps, total_frames=-1)
    batch = next(iter(collector))
    collector.shutdown()
    return batch


def test_observation_keys_exclude_the_state():
    env, actor, oracle, standard, _ = dcrl_setup()
    assert sorted(observation_keys(env)) == ["direction", "observation"]
    assert "state" not in actor.in_keys and "state" not in standard.in_keys
    assert "state" in oracle.in_keys


def test_recurrent_pass_reproduces_what_the_collector_computed():
    env, actor, oracle, standard, policy = dcrl_setup()
    batch = collect(env, policy)
    assert batch["is_init"][:, 1:].any(), "episodes must restart inside the sequences"
    assert "oracle_value" not in batch.keys(), "the collector runs only the critics' memory"
    with torch.no_grad(), set_recurrent_mode(True):
        replay = actor(batch.select(*actor.in_keys).clone())
        sequence = {
            k: c(batch.select(*c.in_keys).clone())[k]
            for k, c in [("oracle_value", oracle), ("standard_value", standard)]
        }
    torch.testing.assert_close(replay["logits"], batch["logits"], atol=1e-5, rtol=1e-5)
    # the values DualGAE computes from the recorded states equal one recurrent pass
    DualGAE(gamma=0.99, lmbda=0.95, oracle_value_network=oracle, standard_value_network=standard)(
        batch
    )
    for key, value in sequence.items():
        torch.testing.assert_close(batch[key], value, atol=1e-5, rtol=1e-5, msg=key)


def test_states_recorded_after_collection_equal_those_recorded_while_acting():
    # the same envs and actor, collected twice: once with the critics' memory in the policy
    # (TorchRL's LSTMModule stepping inside the collector), once with the actor alone and the
    # states recorded per batch; three consecutive batches, so the carry-over is checked
    env, actor, oracle, standard, policy = dcrl_setup(seed=3)
    inside = Collector(env, policy, frames_per_batch=8 * 24, total_frames=8 * 24 * 3)
    torch.manual_seed(11)
    inside.set_seed(5)
    expected = [b.clone() for b in inside]
    inside.shutdown()
    env2 = make_env(
        "MiniGrid-DoorKey-5x5-v0", num_envs=8, agent_view_size=3, seed=3, max_episode_steps=20
    )
    env2.append_transform(recurrent_primers(actor))
    after = Collector(env2, actor, frames_per_batch=8 * 24, total_frames=8 * 24 * 3)
    torch.manual_seed(11)
    after.set_seed(5)
    record = RecordRecurrentStates(oracle, standard, None)
    assert sorted(map(str, record.keys)) == sorted(
        [k for k in HIDDEN_KEYS if not k.startswith("actor")]
        + [str(("next", k)) for k in HIDDEN_KEYS if not k.startswith("actor")]
    )
    got = []
    for batch in after:
        assert "oracle_h" not in batch.keys()
        got.append(record(batch.clone()))
    after.shutdown()
    assert len(got) == 3
    for i, (want, have) in enumerate(zip(expected, got, strict=True)):
        torch.testing.assert_close(have["action"], want["action"])  # the same trajectories
        assert want["is_init"][:, 1:].any()
        for key in record.keys:
            torch.testing.assert_close(have[key], want[key], atol=1e-5, rtol=1e-5, msg=f"{i} {key}")
    # a carried state is used: some batch starts mid-episode with a non-zero state
    assert (got[1]["standard_h"][:, 0].abs().sum(-1) > 0).any()
    with pytest.raises(ValueError, match="envs, time"):
        record(got[0][:, 0])


def test_hidden_states_are_zero_at_episode_starts_and_carried_otherwise():
    env, _, _, _, policy = dcrl_setup()
    batch = collect(env, policy)
    starts = batch["is_init"].squeeze(-1)
    assert starts[:, 1:].any()
    for key in HIDDEN_KEYS:
        assert (batch[key][starts] == 0).all(), key
        carried = batch[key][:, 1:][~starts[:, 1:]]
        previous = batch["next", key][:, :-1][~starts[:, 1:]]
        torch.testing.assert_close(carried, previous, msg=key)
        assert carried.abs().sum() > 0


def test_dual_loss_on_collected_sequences_has_ratio_one():
    env, actor, oracle, standard, policy = dcrl_setup()
    batch = collect(env, policy, steps=32)
    loss = DualCriticLoss(actor, oracle, standard)
    out = loss(batch)
    torch.testing.assert_close(out["kl_approx"], torch.tensor(0.0), atol=1e-6, rtol=0)
    assert 0 < out["beta_applied_fraction"] < 1


@pytest.mark.parametrize("side, expected", [((3, 3), 256), ((7, 7), 64), ((7, 3), 768)])
def test_grid_encoder_fits_small_and_non_square_grids(side, expected):
    encoder = GridEncoder(*side, low=torch.zeros(3), high=torch.tensor([10, 5, 3]))
    assert encoder.out_features == expected
    out = encoder(torch.zeros(2, 5, *side, 3, dtype=torch.uint8))
    assert out.shape == (2, 5, expected)


@pytest.mark.parametrize(
    ("env_id", "kwargs"),
    [
        ("MiniGrid-DoorKey-8x8-v0", {"agent_view_size": 7}),
        ("MiniWorld-WallGap-v0", {"obs_height": 16, "obs_width": 24}),
        ("MiniWorld-WallGap-v0", {}),
    ],
)
def test_codes_and_pixels_are_told_apart_by_their_bounds_not_their_size(env_id, kwargs):
    if env_id.startswith("MiniWorld") and importlib.util.find_spec("miniworld") is None:
        pytest.skip("MiniWorld is not installed (extra [miniworld])")
    from torchrl_dcrl.modules import ImageEncoder

    env = make_env(env_id, num_envs=2, seed=0, **kwargs)  # the top view on MiniWorld
    specs = {k: env.observation_spec[k][0] for k in ("observation", "state")}  # unbatched
    encoder = ObservationEncoder(specs)
    kind = GridEncoder if env_id.startswith("MiniGrid") else ImageEncoder
    assert all(type(b) is kind for b in encoder.branches)  # a 16x24 frame is no code grid
    td = env.rollout(8, break_when_any_done=False)
    # on real frames the inputs enter scaled to [0, 1] (pixels / 255, codes by their bounds)
    for key, branch in zip(specs, encoder.branches, strict=True):
        x = td[key]
        scaled = branch.condition(x.flatten(0, 1)) if kind is GridEncoder else x.float() / 255.0
        assert 0 <= scaled.min() and scaled.max() <= 1 and scaled.max() > 0.1, key
    assert torch.isfinite(encoder(td["observation"], td["state"])).all()


def test_observation_encoder_rejects_unknown_shapes():
    with pytest.raises(ValueError, match="weird"):
        ObservationEncoder({"weird": Bounded(0, 1, (2, 3, 5, 7))})


def test_state_critic_reads_the_state_only():
    env, *_ = dcrl_setup()
    critic = make_state_critic(env.observation_spec)
    assert critic.in_keys == ["state"]
    td = env.reset()
    assert critic(td)["oracle_value"].shape == (8, 1)


def guided_setup():
    torch.manual_seed(0)
    env = make_env("MiniGrid-DoorKey-5x5-v0", num_envs=4, agent_view_size=3)
    keys = observation_keys(env)
    actor = make_oracle_guiding_actor(env.observation_spec, env.action_spec, keys)
    env.append_transform(recurrent_primers(actor))
    return env, actor, keys


def test_oracle_guiding_masks_follow_the_keep_probability():
    env, actor, _ = guided_setup()
    set_keep_probability(actor, 1.0)
    assert (actor(env.reset())["oracle_mask"] == 1).all()
    set_keep_probability(actor, 0.5)
    mask = actor(env.reset())["oracle_mask"]
    assert 0.3 < mask.mean() < 0.7
    set_keep_probability(actor, 0.0)
    assert (actor(env.reset())["oracle_mask"] == 0).all()


def test_oracle_guiding_at_zero_never_reads_the_state():
    env, actor, _ = guided_setup()
    set_keep_probability(actor, 0.0)
    env.append_transform(RemovePrivilegedState())
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        rollout = env.rollout(10, actor)
    assert "state" not in rollout.keys(True) and rollout["action"].shape == (4, 10, 7)
    set_keep_probability(actor, 0.3)
    with pytest.raises(KeyError, match="state"):
        env.rollout(10, actor)


def test_oracle_guiding_training_reuses_the_recorded_mask():
    env, actor, keys = guided_setup()
    set_keep_probability(actor, 0.5)
    critic = make_history_critic(env.observation_spec, keys)
    policy = collector_policy(actor, critic)
    env.append_transform(recurrent_primers(policy))
    batch = collect(env, policy, steps=32)
    out = DualCriticLoss(actor, None, critic)(batch)
    # the same parameters and the recorded masks: the ratio is exactly 1
    torch.testing.assert_close(out["kl_approx"], torch.tensor(0.0), atol=1e-6, rtol=0)


def test_keep_probability_schedule_and_bounds():
    schedule = LinearDecay(1000)
    assert [schedule(f) for f in (0, 250, 1000, 5000)] == [1.0, 0.75, 0.0, 0.0]
    _, actor, _ = guided_setup()
    with pytest.raises(ValueError, match="keep-probability"):
        set_keep_probability(actor, 1.5)
    plain = make_actor(
        env_spec := make_env("MiniGrid-Empty-5x5-v0", num_envs=1).observation_spec,
        OneHot(7),
        ["observation"],
    )
    del env_spec
    with pytest.raises(ValueError, match="OracleGuidance"):
        set_keep_probability(plain, 0.5)


def test_a_categorical_action_spec_gets_a_categorical_actor_that_samples_indices():
    from tensordict import TensorDict
    from torchrl.data import Bounded, Categorical, Composite
    from torchrl.envs import ExplorationType, set_exploration_type

    spec = Composite(observation=Bounded(0, 10, (3, 3, 3), dtype=torch.uint8))
    actor = make_actor(spec, Categorical(5))
    td = TensorDict(observation=torch.zeros(64, 3, 3, 3, dtype=torch.uint8),
                    is_init=torch.ones(64, 1, dtype=torch.bool), batch_size=[64])  # fmt: skip
    with set_exploration_type(ExplorationType.RANDOM):
        action = actor(td)["action"]
    assert action.shape == (64,) and action.dtype == torch.int64
    assert 1 < len(action.unique()) and action.max() < 5  # near-uniform: several actions drawn


def renamed_cartpole(num_envs=2):
    """A CartPole whose privileged state is written under "priv", not "state"."""
    import gymnasium as gym
    import numpy as np
    from torchrl.data import Unbounded
    from torchrl.envs import (
        Compose,
        GymWrapper,
        InitTracker,
        RewardSum,
        StepCounter,
        TransformedEnv,
    )

    from torchrl_dcrl.envs import PrivilegedState

    vector = gym.vector.SyncVectorEnv(
        [lambda: gym.make("CartPole-v1")] * num_envs,
        autoreset_mode=gym.vector.AutoresetMode.DISABLED,
    )
    privileged = PrivilegedState(
        lambda sim: np.stack([e.unwrapped.state for e in sim.envs]),
        spec=Unbounded(shape=(4,), dtype=torch.float32),
        state_key="priv",
    )
    env = TransformedEnv(
        GymWrapper(vector), Compose(privileged, InitTracker(), StepCounter(), RewardSum())
    )
    # a further TransformedEnv around it: the key is found down the chain
    return TransformedEnv(env, Compose(), auto_unwrap=False)


def test_observation_keys_leave_out_a_renamed_privileged_state():
    env = renamed_cartpole()
    assert observation_keys(env) == ["observation"]
    from torchrl_dcrl.keys import privileged_state_keys

    assert privileged_state_keys(env) == ["priv"]
    # "state" is not privileged in this env: an observation of that name stays one
    from torchrl.envs import RenameTransform

    env.append_transform(RenameTransform(["observation"], ["state"], create_copy=True))
    assert privileged_state_keys(env) == ["priv"]
    assert observation_keys(env) == ["observation", "state"]
    env.append_transform(RemovePrivilegedState("priv"))
    assert privileged_state_keys(env) == [] and "priv" not in env.observation_spec.keys()


def test_actors_and_the_history_critic_refuse_a_privileged_key():
    # the default privileged key is refused without being named
    minigrid = make_env("MiniGrid-Empty-5x5-v0", num_envs=1)
    with pytest.raises(ValueError, match="the actor must not read the privileged state 'state'"):
        make_actor(minigrid.observation_spec, minigrid.action_spec, ["observation", "state"])
    from torchrl_dcrl.keys import privileged_state_keys

    env = renamed_cartpole()
    spec, privileged = env.observation_spec, privileged_state_keys(env)
    keys = ["observation", "priv"]
    with pytest.raises(ValueError, match="the actor must not read the privileged state 'priv'"):
        make_actor(spec, env.action_spec, keys, privileged_keys=privileged)
    with pytest.raises(ValueError, match="standard critic .* 'priv'.*observation_keys\\(env\\)"):
        make_history_critic(spec, keys, privileged_keys=privileged)
    with pytest.raises(ValueError, match="Oracle Guiding .* 'priv'"):
        make_oracle_guiding_actor(spec, env.action_spec, keys, state_key="priv")


def test_critic_factories_read_a_renamed_state():
    env = renamed_cartpole()
    spec, keys = env.observation_spec, observation_keys(env)
    actor = make_actor(spec, env.action_spec, keys, privileged_keys=["priv"])
    oracle = make_oracle_critic(spec, keys, state_key="priv")
    state_critic = make_state_critic(spec, state_key="priv", value_key="standard_value")
    guided = make_oracle_guiding_actor(spec, env.action_spec, keys, state_key="priv", name="g")
    assert "priv" in oracle.in_keys and "state" not in oracle.in_keys
    assert state_critic.in_keys == ["priv"] and "priv" in guided.in_keys
    env.append_transform(recurrent_primers(collector_policy(actor, oracle, guided)))
    td = guided(actor(env.reset()))
    assert oracle(td)["oracle_value"].shape == (2, 1)
    assert state_critic(td)["standard_value"].shape == (2, 1)
    set_keep_probability(guided, 1.0)
    with pytest.raises(KeyError, match="'priv'"):  # reading the state, it wants "priv" itself
        guided(td.exclude("priv"))
