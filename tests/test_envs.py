import importlib.util

import gymnasium as gym
import numpy as np
import pytest
import torch
from minigrid.core.world_object import Ball
from minigrid.wrappers import FullyObsWrapper
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.data import Unbounded
from torchrl.envs import GymWrapper, TransformedEnv
from torchrl.envs.libs.gym import default_info_dict_reader
from torchrl.envs.utils import check_env_specs

from torchrl_dcrl.envs import PrivilegedState, RemovePrivilegedState, make_env, simulator_of
from torchrl_dcrl.envs.minigrid import encode_full_grid, make_minigrid_env

HAS_MINIWORLD = importlib.util.find_spec("miniworld") is not None
HAS_POPGYM = importlib.util.find_spec("popgym") is not None
NOOP = 6  # MiniGrid's "done" action: nothing happens in the Empty envs


def one_hot(index, n, batch):
    action = torch.zeros(batch, n, dtype=torch.int64)
    action[:, index] = 1
    return action


@pytest.mark.parametrize(
    "env_id, view, grid",
    [
        ("MiniGrid-DoorKey-5x5-v0", 3, (5, 5)),
        ("MiniGrid-KeyCorridorS3R1-v0", 7, (7, 3)),  # not square
        ("MiniGrid-Empty-Random-6x6-v0", 3, (6, 6)),
        ("BabyAI-OpenRedDoor-v0", 3, (9, 5)),  # a BabyAI level, through make_env's prefix
    ],
)
def test_minigrid_specs_and_shapes(env_id, view, grid):
    env = make_env(env_id, num_envs=3, agent_view_size=view)
    check_env_specs(env)
    td = env.reset()
    assert td["observation"].shape == (3, view, view, 3)
    assert td["state"].shape == (3, *grid, 3)
    assert td["direction"].shape == (3, 4)
    assert "full_grid" not in td.keys() and "mission" not in td.keys()


def test_minigrid_state_is_what_fully_obs_wrapper_sees():
    env = make_minigrid_env("MiniGrid-DoorKey-5x5-v0", num_envs=4, agent_view_size=3, seed=3)
    td = env.reset()
    simulators = simulator_of(env.base_env).envs
    for _ in range(60):
        for i, sim in enumerate(simulators):
            expected = FullyObsWrapper(sim).observation({})["image"]
            assert (td["state"][i].numpy() == expected).all()
        td["action"] = env.action_spec.rand()
        _, td = env.step_and_maybe_reset(td)


def test_fast_grid_encoding_matches_minigrid_on_many_layouts():
    for env_id in [
        "MiniGrid-KeyCorridorS3R1-v0",
        "MiniGrid-MultiRoom-N2-S4-v0",
        "MiniGrid-Unlock-v0",
    ]:
        sim = gym.make(env_id)
        for seed in range(5):
            sim.reset(seed=seed)
            assert (
                encode_full_grid(sim.unwrapped) == FullyObsWrapper(sim).observation({})["image"]
            ).all()


def test_state_sees_an_out_of_view_change_the_observation_does_not():
    twins = [
        make_minigrid_env("MiniGrid-Empty-6x6-v0", num_envs=1, agent_view_size=3, seed=0)
        for _ in range(2)
    ]
    tds = [env.reset() for env in twins]
    sim = simulator_of(twins[1].base_env).envs[0].unwrapped
    ax, ay = sim.agent_pos
    far = next(
        (x, y)
        for x in range(1, sim.width - 1)
        for y in range(1, sim.height - 1)
        if abs(x - ax) > 3 and abs(y - ay) > 3 or abs(x - ax) + abs(y - ay) > 5
    )
    sim.grid.set(*far, Ball("blue"))
    outs = []
    for env, td in zip(twins, tds, strict=True):
        td["action"] = one_hot(NOOP, 7, 1)
        outs.append(env.step(td)["next"])
    assert torch.equal(outs[0]["observation"], outs[1]["observation"])
    assert not torch.equal(outs[0]["state"], outs[1]["state"])
    changed = (outs[0]["state"] != outs[1]["state"]).any(-1)[0].nonzero().tolist()
    assert changed == [list(far)]


def test_deployment_transform_removes_the_state():
    env = make_minigrid_env("MiniGrid-DoorKey-5x5-v0", num_envs=2, agent_view_size=3)
    env.append_transform(RemovePrivilegedState())
    check_env_specs(env)
    assert "state" not in env.observation_spec.keys()
    rollout = env.rollout(5)
    assert "state" not in rollout.keys(True)
    peeking = TensorDictModule(
        nn.Flatten(-3), in_keys=["state"], out_keys=["peek"]
    )  # a policy that would read the state
    with pytest.raises(KeyError, match="state"):
        env.rollout(2, lambda td: peeking(td).set("action", env.action_spec.rand()))


class PositionsOnly(gym.ObservationWrapper):
    """CartPole that observes the cart and pole positions only; the full state goes to info."""

    def __init__(self, env):
        super().__init__(env)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)

    def observation(self, observation):
        return observation[[0, 2]].astype(np.float32)

    def step(self, action):
        observation, reward, terminated, truncated, info = super().step(action)
        return observation, reward, terminated, truncated, {"full": self.unwrapped.state}

    def reset(self, **kwargs):
        observation, info = super().reset(**kwargs)
        return observation, {"full": self.unwrapped.state}


def test_state_from_a_callable_on_the_simulator():
    env = TransformedEnv(
        GymWrapper(PositionsOnly(gym.make("CartPole-v1"))),
        PrivilegedState(
            lambda sim: torch.as_tensor(np.asarray(sim.unwrapped.state), dtype=torch.float32),
            spec=Unbounded(shape=(4,), dtype=torch.float32),
        ),
    )
    check_env_specs(env)
    rollout = env.rollout(10)
    torch.testing.assert_close(rollout["next", "state"][:, [0, 2]], rollout["next", "observation"])
    assert not torch.equal(rollout["state"][:, [1, 3]], torch.zeros(10, 2))


def test_state_from_the_info_dict():
    base = GymWrapper(PositionsOnly(gym.make("CartPole-v1")))
    base.set_info_dict_reader(
        default_info_dict_reader(
            ["full"], spec={"full": Unbounded(shape=(4,), dtype=torch.float64)}
        )
    )
    env = TransformedEnv(base, PrivilegedState("full"))
    check_env_specs(env)
    rollout = env.rollout(10)
    assert "full" not in rollout.keys(True)
    torch.testing.assert_close(
        rollout["next", "state"][:, [0, 2]].float(), rollout["next", "observation"]
    )


def test_bad_state_sources_are_named():
    base = GymWrapper(gym.make("CartPole-v1"))
    with pytest.raises(KeyError, match="no_such_key"):
        _ = TransformedEnv(base, PrivilegedState("no_such_key")).observation_spec
    with pytest.raises(ValueError, match="spec"):
        PrivilegedState(lambda sim: sim.state)
    collision = TransformedEnv(
        GymWrapper(gym.make("CartPole-v1")),
        PrivilegedState("observation", state_key="observation2"),
    )
    collision.append_transform(
        PrivilegedState(lambda sim: 0.0, state_key="observation2", spec=Unbounded(shape=(1,)))
    )
    with pytest.raises(ValueError, match="observation2"):
        _ = collision.observation_spec


def test_unknown_ids_are_named():
    with pytest.raises(ValueError, match="Atari-Pong"):
        make_env("Atari-Pong-v5")
    with pytest.raises(ValueError, match="MiniGrid-NoSuchEnv-v0"):
        make_env("MiniGrid-NoSuchEnv-v0")
    with pytest.raises(ValueError, match="agent_view_size"):
        make_env("MiniGrid-DoorKey-5x5-v0", agent_view_size=4)


def test_make_env_feeds_a_collector_with_the_lstm_actor():
    from torchrl.collectors import Collector

    from torchrl_dcrl.modules import make_actor, observation_keys, recurrent_primers

    env = make_env("MiniGrid-DoorKey-5x5-v0", num_envs=16)
    actor = make_actor(env.observation_spec, env.action_spec, observation_keys(env))
    env.append_transform(recurrent_primers(actor))
    collector = Collector(env, actor, frames_per_batch=16 * 8, total_frames=16 * 16)
    batches = list(collector)
    assert len(batches) == 2 and batches[0].shape == (16, 8)
    assert {"action", "action_log_prob", ("next", "actor_h"), "state"} <= set(batches[0].keys(True))


@pytest.mark.skipif(not HAS_MINIWORLD, reason="MiniWorld is not installed (extra [miniworld])")
@pytest.mark.parametrize("state", ["vector", "top_view"])
def test_miniworld_specs_and_state(state):
    env = make_env("MiniWorld-WallGap-v0", num_envs=2, state=state)
    check_env_specs(env)
    td = env.reset()
    assert td["observation"].shape == (2, 60, 80, 3)
    if state == "top_view":
        assert td["state"].shape == (2, 60, 80, 3) and td["state"].dtype == torch.uint8
        return
    assert td["state"].shape == (2, 4 + 3)  # agent pose, then the goal box (decor excluded)
    world = simulator_of(env.base_env).envs[0]
    pose = torch.tensor(
        [*world._scale(world.unwrapped.agent.pos), np.cos(world.unwrapped.agent.dir)]
    )
    torch.testing.assert_close(td["state"][0, :3], pose.float())
    assert td["state"][0, -1] == 1.0  # the box is present


@pytest.mark.skipif(not HAS_MINIWORLD, reason="MiniWorld is not installed (extra [miniworld])")
def test_miniworld_state_vector_keeps_its_shape_when_objects_are_picked_up():
    env = make_env("MiniWorld-PickupObjects-v0", num_envs=1, state="vector")
    td = env.reset()
    assert td["state"].shape == (1, 4 + 3 * 5)  # the pose, then 5 objects x (x, z, present)
    assert td["state"][0, 6::3].tolist() == [1.0] * 5
    wrapper = simulator_of(env.base_env).envs[0]
    world = wrapper.unwrapped
    picked = wrapper._others()[0]
    world.entities.remove(picked)  # what picking it up does
    state = torch.as_tensor(wrapper._map_state())
    assert state.shape == (4 + 3 * 5,) and state[6::3].tolist() == [1.0] * 4 + [0.0]
    # the other objects are still where they were: their slots move up by one
    torch.testing.assert_close(state[4:16], td["state"][0, 7:19])


@pytest.mark.skipif(not HAS_MINIWORLD, reason="MiniWorld is not installed (extra [miniworld])")
def test_miniworld_resolution_and_state_come_from_the_config():
    from torchrl_dcrl.training import ConfigError, TrainConfig, env_kwargs

    config = TrainConfig(env="MiniWorld-WallGap-v0", obs_size="24x32").validate()
    td = make_env(config.env, num_envs=1, **env_kwargs(config)).reset()
    assert td["observation"].shape == td["state"].shape == (1, 24, 32, 3)  # the paper's top view
    # the top view is an image of the map, not a copy of the first-person view
    assert td["state"].float().std() > 10 and (td["state"] != td["observation"]).any()
    vector = TrainConfig(env="MiniWorld-WallGap-v0", miniworld_state="vector")
    assert make_env(vector.env, num_envs=1, **env_kwargs(vector)).reset()["state"].shape == (1, 7)
    for bad in ("60", "60x", "axb", "4x80"):
        with pytest.raises(ConfigError, match=f"--obs-size must be HEIGHTxWIDTH.*{bad!r}"):
            TrainConfig(env="MiniWorld-WallGap-v0", obs_size=bad).validate()


@pytest.mark.skipif(not HAS_POPGYM, reason="POPGym is not installed (extra [popgym])")
@pytest.mark.parametrize(
    "env_id",
    [
        "popgym-RepeatPreviousEasy-v0",
        "popgym-PositionOnlyCartPoleEasy-v0",
        "popgym-BattleshipEasy-v0",
    ],
)
def test_popgym_specs_and_markov_state(env_id):
    env = make_env(env_id, num_envs=2)
    check_env_specs(env)
    td = env.reset()
    sim = simulator_of(env.base_env).envs[0]
    base = sim.unwrapped
    expected = gym.spaces.flatten(base.state_space, base.get_state())
    torch.testing.assert_close(td["state"][0], torch.as_tensor(expected, dtype=torch.float32))


@pytest.mark.skipif(not HAS_POPGYM, reason="POPGym is not installed (extra [popgym])")
def test_popgym_states_of_card_games_and_cartpole_follow_from_the_observations():
    # docs/envs.md: on RepeatPrevious, CountRecall and PositionOnlyCartPole the state adds
    # nothing the history lacks (Var_{s|h} V(h, s) = 0: T2 has nothing to reduce)
    from popgym.envs.count_recall import CountRecallEasy
    from popgym.envs.repeat_previous import RepeatPreviousEasy

    rng = np.random.default_rng(0)
    env = RepeatPreviousEasy()
    obs, _ = env.reset(seed=3)
    suits, steps = [int(obs)], 0
    while True:
        obs, _, terminated, truncated, _ = env.step(int(rng.integers(4)))
        if terminated or truncated:
            break
        suits.append(int(obs))
        last, dealt = env.get_state()
        expected = ([0] * env.k + suits)[-env.k :]  # the last k suits, zeros before the first
        assert last.tolist() == expected
        np.testing.assert_allclose(dealt, 1 - np.bincount(suits, minlength=4) / 13, rtol=1e-6)
        steps += 1
    env = CountRecallEasy()
    obs, _ = env.reset(seed=3)
    seen = [np.asarray(obs)]
    while True:
        obs, _, terminated, truncated, _ = env.step(int(rng.integers(env.action_space.n)))
        if terminated or truncated:
            break
        seen.append(np.asarray(obs))
        counts, queries, last = env.get_state()
        dealt = np.array(seen)
        n, most = env.num_distinct_cards, env.max_card_count
        np.testing.assert_allclose(counts, np.bincount(dealt[:, 0], minlength=n) / most)
        np.testing.assert_allclose(queries, np.bincount(dealt[:, 1], minlength=n) / most)
        assert last.tolist() == list(obs)
        steps += 1
    assert steps == 2 * 50  # both episodes played to the end
    # PositionOnlyCartPole (gymnasium's Euler step: x' = x + tau v) reveals each velocity one
    # step later as a difference of positions; the state then follows from the known dynamics
    from popgym.envs.position_only_cartpole import PositionOnlyCartPoleEasy

    env = PositionOnlyCartPoleEasy()
    previous, _ = env.reset(seed=3)
    before = env.get_state()
    for _ in range(20):
        obs, _, terminated, _, _ = env.step(int(rng.integers(2)))
        velocities = (obs - previous) / env.tau  # cart and pole, from the observations alone
        np.testing.assert_allclose(velocities, before[[1, 3]], atol=1e-4)
        if terminated:
            break
        previous, before = obs, env.get_state()


@pytest.mark.skipif(not HAS_POPGYM, reason="POPGym is not installed (extra [popgym])")
def test_popgym_envs_that_need_the_previous_action_observe_it():
    # MultiarmedBandit observes whether the pulled arm paid, not which arm: POPGym marks it
    # obs_requires_prev_action, and without the action its optimal policy is out of reach
    env = make_env("popgym-MultiarmedBanditEasy-v0", num_envs=2, seed=0)
    check_env_specs(env)
    td = env.reset()
    assert td["observation"].shape == (2, 2 + 10)
    assert (td["observation"][:, 2:] == 0).all()  # no action before the first step
    for arm in (3, 7, 7, 0):
        td["action"] = torch.nn.functional.one_hot(torch.tensor([arm, 9]), 10).bool()
        td = env.step(td)
        reward = td["next", "reward"][0]
        td = env.step_mdp(td)
        assert td["observation"][0, 2:].argmax() == arm and td["observation"][0, 2:].sum() == 1
        assert td["observation"][1, 2:].argmax() == 9
        # the first part is still the env's own observation, one-hot: whether the arm paid
        paid = td["observation"][0, 1] == 1
        assert td["observation"][0, :2].sum() == 1 and paid == (reward > 0)
    # a reset clears it again
    assert (env.reset()["observation"][:, 2:] == 0).all()
    # an env POPGym does not mark observes the env's observation alone, unless asked
    assert make_env("popgym-RepeatPreviousEasy-v0", num_envs=1).reset()["observation"].shape == (
        1,
        4,
    )
    forced = make_env("popgym-RepeatPreviousEasy-v0", num_envs=1, previous_action=True)
    assert forced.reset()["observation"].shape == (1, 4 + 4)


@pytest.mark.skipif(not HAS_POPGYM, reason="POPGym is not installed (extra [popgym])")
def test_popgym_previous_action_comes_from_the_command_line():
    from torchrl_dcrl.training import ConfigError, TrainConfig, env_kwargs, parse_args

    def width(flags: list[str], env_id: str) -> int:
        config = parse_args(["--env", env_id, *flags])
        return make_env(env_id, num_envs=1, **env_kwargs(config)).reset()["observation"].shape[-1]

    # RepeatPrevious (4 cards) is unmarked, MultiarmedBandit (2 outcomes, 10 arms) is marked
    assert width([], "popgym-RepeatPreviousEasy-v0") == 4
    assert width(["--previous-action", "on"], "popgym-RepeatPreviousEasy-v0") == 4 + 4
    assert width([], "popgym-MultiarmedBanditEasy-v0") == 2 + 10
    assert width(["--previous-action", "off"], "popgym-MultiarmedBanditEasy-v0") == 2
    with pytest.raises(ConfigError, match="--previous-action must be auto, on or off.*'yes'"):
        TrainConfig(env="popgym-RepeatPreviousEasy-v0", previous_action="yes").validate()


@pytest.mark.skipif(not HAS_POPGYM, reason="POPGym is not installed (extra [popgym])")
def test_popgym_continuous_actions_are_rejected_by_name():
    with pytest.raises(ValueError, match="PositionOnlyPendulumEasy"):
        make_env("popgym-PositionOnlyPendulumEasy-v0")


def test_docs_cartpole_example_trains_a_dcrl_step():
    import runpy
    from pathlib import Path

    from torchrl.collectors import Collector

    from torchrl_dcrl import DualCriticLoss
    from torchrl_dcrl.modules import (
        collector_policy,
        make_actor,
        make_history_critic,
        make_oracle_critic,
        recurrent_primers,
    )

    docs = Path(__file__).parents[1] / "docs"
    example = docs / "examples" / "cartpole_positions.py"
    code = example.read_text().split('"""\n\n', 1)[1]
    assert code in (docs / "envs.md").read_text(), "docs/envs.md shows another version"
    env = runpy.run_path(str(example))["make_cartpole"](4)
    check_env_specs(env)
    spec = env.observation_spec
    actor = make_actor(spec, env.action_spec, ["observation"])
    oracle, standard = make_oracle_critic(spec), make_history_critic(spec)
    policy = collector_policy(actor, oracle, standard)
    env.append_transform(recurrent_primers(policy))
    batch = next(iter(Collector(env, policy, frames_per_batch=64, total_frames=64)))
    sim_positions = batch["next", "state"][..., [0, 2]]
    torch.testing.assert_close(sim_positions, batch["next", "observation"])
    out = DualCriticLoss(actor, oracle, standard)(batch)
    sum(v for k, v in out.items() if k.startswith("loss_")).backward()


def _wallgap():
    return make_env("MiniWorld-WallGap-v0", num_envs=1, state="vector")


@pytest.mark.slow
@pytest.mark.skipif(not HAS_MINIWORLD, reason="MiniWorld is not installed (extra [miniworld])")
def test_miniworld_renders_in_worker_processes():
    from torchrl.collectors import MultiCollector
    from torchrl.envs.utils import RandomPolicy

    env = _wallgap()
    collector = MultiCollector(
        [_wallgap, _wallgap],
        RandomPolicy(env.action_spec),
        frames_per_batch=40,
        total_frames=40,
        sync=True,
    )
    batch = next(iter(collector))
    collector.shutdown()
    assert batch["observation"].float().mean() > 10, "frames rendered black: no headless GL"
    assert batch["state"].shape[-1] == 7


def test_the_bookkeeping_the_env_check_names_is_the_bookkeeping_every_layer_skips():
    from torchrl_dcrl.envs.checks import BOOKKEEPING
    from torchrl_dcrl.keys import BOOKKEEPING_KEYS, NOT_OBSERVATIONS, STATE_KEY

    assert set(BOOKKEEPING) == set(BOOKKEEPING_KEYS)
    assert set(NOT_OBSERVATIONS) == {*BOOKKEEPING_KEYS, STATE_KEY}


def _renamed_cartpole(num_envs, seed):
    """CartPole observing positions only, its full state privileged under "priv"."""
    from torchrl.envs import Compose, InitTracker, RewardSum, StepCounter

    vector = gym.vector.SyncVectorEnv(
        [lambda: PositionsOnly(gym.make("CartPole-v1"))] * num_envs,
        autoreset_mode=gym.vector.AutoresetMode.DISABLED,
    )
    env = TransformedEnv(
        GymWrapper(vector),
        Compose(
            PrivilegedState(
                lambda sim: np.stack([e.unwrapped.state for e in sim.envs]),
                spec=Unbounded(shape=(4,), dtype=torch.float32),
                state_key="priv",
            ),
            InitTracker(),
            StepCounter(),
            RewardSum(),
        ),
    )
    env.set_seed(seed)
    return env


def test_a_renamed_state_is_checked_and_removed_by_its_name():
    from torchrl_dcrl.envs import check_env
    from torchrl_dcrl.modules import make_actor, observation_keys
    from torchrl_dcrl.training.evaluation import deployment_env

    env = check_env(_renamed_cartpole(2, 0), num_envs=2)  # the critics' state is there
    actor = make_actor(env.observation_spec, env.action_spec, observation_keys(env))
    deploy = deployment_env(actor, env=_renamed_cartpole, num_envs=2, seed=1)
    assert "priv" not in deploy.observation_spec.keys() and "priv" not in deploy.reset().keys()
    env.append_transform(RemovePrivilegedState(state_key="priv"))
    check_env_specs(env)
    assert "priv" not in env.observation_spec.keys() and "priv" not in env.rollout(5).keys(True)


def test_a_renamed_state_trains_dcrl_exports_and_deploys_without_it(tmp_path):
    from torchrl.envs import ExplorationType, set_exploration_type

    from torchrl_dcrl.deploy import export_actor, load_actor
    from torchrl_dcrl.training import TrainConfig, build_agent, ppo_defaults, train
    from torchrl_dcrl.training.evaluation import deployment_env, load_trained_actor
    from torchrl_dcrl.training.plotting import read_scalar

    config = TrainConfig(
        **ppo_defaults(num_envs=4, steps_per_env=16, sequence_length=8, minibatch_size=32,
                       epochs=1),
        algo="dcrl", trunks="separate", total_frames=128, hidden_size=16, eval_episodes=0,
        progress=False, threads=1, log_dir=str(tmp_path / "run"),
    )  # fmt: skip
    agent = build_agent(config, _renamed_cartpole)
    assert "priv" in agent.oracle_critic.in_keys and "priv" not in agent.actor.in_keys
    assert "priv" not in agent.standard_critic.in_keys
    assert train(config, env=_renamed_cartpole)["frames"] == 128
    scalars = tmp_path / "run" / "metrics" / "scalars"
    for loss in ("loss_critic_oracle", "loss_critic_standard", "loss_objective"):
        steps, values = read_scalar(scalars, f"train/{loss}")
        assert len(steps) == 2 and np.isfinite(values).all()
    actor, _, _ = load_trained_actor(str(tmp_path / "run"), env=_renamed_cartpole)
    env = deployment_env(actor, env=_renamed_cartpole, num_envs=3, seed=1)
    assert "priv" not in env.observation_spec.keys() and "priv" not in env.reset().keys(True)
    deployed = load_actor(export_actor(actor, tmp_path / "actor.pt2", env.reset()))
    assert deployed.observation_keys == ["observation"]
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        rollout = env.rollout(20, actor, break_when_any_done=False)
    assert "priv" not in rollout.keys(True)
    deployed.reset()
    for t in range(rollout.shape[1]):
        step = rollout[:, t].select("observation", "is_init").clone()
        assert torch.equal(deployed(step)["action"], rollout[:, t]["action"].long())
    deployed.reset()
    assert "priv" not in env.rollout(20, deployed, break_when_any_done=False).keys(True)
