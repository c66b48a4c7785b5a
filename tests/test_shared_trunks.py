"""The shared layouts of ``--trunks``: the critics on one trunk, and everything on the actor's."""

import pytest
import torch
from tensordict.nn import TensorDictSequential
from torch import nn
from torchrl.envs import ExplorationType, set_exploration_type
from torchrl.modules import LSTMModule, set_recurrent_mode

from torchrl_dcrl import DualCriticLoss, DualGAE
from torchrl_dcrl.deploy import export_actor, load_actor
from torchrl_dcrl.envs import RemovePrivilegedState, make_env
from torchrl_dcrl.modules import (
    RecordRecurrentStates,
    SharedTrunk,
    collector_policy,
    make_actor,
    make_actor_critic,
    make_dual_critic,
    observation_keys,
    recurrent_primers,
)
from torchrl_dcrl.modules.shared import Detached
from torchrl_dcrl.training import ALGORITHMS, TrainConfig
from torchrl_dcrl.training.agent import build_agent
from torchrl_dcrl.training.config import ConfigError
from torchrl_dcrl.training.health import (
    HeadSaturation,
    clip_grad_norms,
    parameter_groups,
    saturation_heads,
    tanh_heads,
)

ENV = "MiniGrid-DoorKey-5x5-v0"


def make_small_env(num_envs=4, seed=0):
    return make_env(ENV, num_envs=num_envs, agent_view_size=3, seed=seed, max_episode_steps=12)


def networks(trunks, env, seed=0, detach=False):
    """``(actor, oracle, standard)`` of DCRL in the layout ``trunks`` (``V(h)``'s head
    detached from the trunk with ``detach``)."""
    torch.manual_seed(seed)
    spec, keys = env.observation_spec, observation_keys(env)
    if trunks == "all":
        actor, critic = make_actor_critic(spec, env.action_spec, keys, detach_standard=detach)
        return actor, critic, critic
    actor = make_actor(spec, env.action_spec, keys)
    critics = make_dual_critic(spec, keys, detach_standard=detach)
    return actor, critics, critics


def rollout(trunks, steps=24, seed=0, detach=False):
    """A real ``[envs, T]`` batch of DCRL's networks in ``trunks``, states recorded."""
    env = make_small_env(seed=seed)
    actor, oracle, standard = networks(trunks, env, seed, detach)
    env.append_transform(recurrent_primers(actor))
    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
        batch = env.rollout(steps, actor, break_when_any_done=False)
    batch = RecordRecurrentStates(oracle, standard, actor=actor)(batch)
    assert batch["is_init"][:, 1:].any(), "episodes must restart inside the batch"
    return actor, oracle, standard, batch


def lstm_calls(module: nn.Module) -> list[int]:
    """A counter of the calls of every torch LSTM inside ``module`` (forward hooks)."""
    calls = [0]
    for m in module.modules():
        if isinstance(m, nn.LSTM):
            m.register_forward_hook(lambda *_: calls.__setitem__(0, calls[0] + 1))
    return calls


def loss_of(actor, oracle, standard, **kwargs):
    loss = DualCriticLoss(actor, oracle, standard, objective="a2c", **kwargs)
    loss.make_value_estimator(gamma=0.99, lmbda=0.95)
    return loss


@pytest.mark.parametrize(("trunks", "expected"), [("critics", 2), ("all", 1)])
def test_the_loss_runs_each_trunk_once(trunks, expected):
    actor, oracle, standard, batch = rollout(trunks)
    loss = loss_of(actor, oracle, standard)
    with torch.no_grad():
        loss.value_estimator(batch)
    calls = lstm_calls(loss)
    loss(batch)
    # separate networks run three LSTMs (actor, V(h, s), V(h)); critics: the actor's and the
    # critics' one; all: the actor's alone
    assert calls[0] == expected


@pytest.mark.parametrize("trunks", ["critics", "all"])
def test_critic_terms_equal_the_standalone_critic_on_the_targets(trunks):
    actor, oracle, standard, batch = rollout(trunks)
    loss = loss_of(actor, oracle, standard)
    with torch.no_grad():
        loss.value_estimator(batch)
    out = loss(batch)
    # independent of how the loss shares the trunk: each critic as a module of its own (the
    # trunk's modules, then that critic's head), run over the sequences on its own
    for critic in ("oracle", "standard"):
        view = TensorDictSequential(*oracle.trunk, oracle.head(f"{critic}_value"))
        with torch.no_grad(), set_recurrent_mode(True):
            value = view(batch.select(*view.in_keys).clone())[f"{critic}_value"]
        error = value - batch[f"{critic}_value_target"]
        expected = 0.5 * error.pow(2).mean()
        torch.testing.assert_close(out[f"loss_critic_{critic}"], expected, rtol=1e-5, atol=1e-7)


def _parts(trunks, actor, critic: SharedTrunk) -> dict[str, list[nn.Parameter]]:
    trunk = {id(p) for m in critic.trunk for p in m.parameters()}
    heads = {
        role: list(critic.head(f"{role}_value").parameters()) for role in ("oracle", "standard")
    }
    policy = [p for p in actor.parameters() if id(p) not in trunk]
    return {
        "trunk": [p for m in critic.trunk for p in m.parameters()],
        "policy": policy,
        **heads,
    }


def _reached(parts, term: torch.Tensor) -> set[str]:
    params = [p for ps in parts.values() for p in ps]
    grads = torch.autograd.grad(term, params, allow_unused=True, retain_graph=True)
    by_id = {id(p): g for p, g in zip(params, grads, strict=True)}
    return {
        name
        for name, ps in parts.items()
        if any(by_id[id(p)] is not None and by_id[id(p)].abs().sum() > 0 for p in ps)
    }


@pytest.mark.parametrize("trunks", ["critics", "all"])
def test_each_loss_term_reaches_the_trunk_it_should_and_no_other_head(trunks):
    actor, critic, _, batch = rollout(trunks)
    loss = loss_of(actor, critic, critic)
    out = loss(batch)
    parts = _parts(trunks, actor, critic)
    policy_reaches = _reached(parts, out["loss_objective"] + out["loss_entropy"])
    oracle_reaches = _reached(parts, out["loss_critic_oracle"])
    standard_reaches = _reached(parts, out["loss_critic_standard"])
    if trunks == "all":  # one trunk, trained by all three terms
        assert policy_reaches == {"trunk", "policy"}
        assert oracle_reaches == {"trunk", "oracle"}
        assert standard_reaches == {"trunk", "standard"}
    else:  # the actor has its own trunk ("policy" is all of it); the critics share theirs
        assert policy_reaches == {"policy"}
        assert oracle_reaches == {"trunk", "oracle"}
        assert standard_reaches == {"trunk", "standard"}


def test_on_the_shared_trunk_the_policy_term_does_not_read_the_state():
    actor, critic, _, batch = rollout("all")
    assert not any("state" in str(k) for k in actor.in_keys)
    loss = loss_of(actor, critic, critic)
    with torch.no_grad():
        loss.value_estimator(batch)  # the advantage fixed, before the state is changed
        before = loss(batch)
        changed = batch.clone()
        changed["state"] = torch.randint_like(changed["state"], 0, 6)
        after = loss(changed)
    assert torch.equal(before["loss_objective"], after["loss_objective"])
    assert torch.equal(before["loss_critic_standard"], after["loss_critic_standard"])
    assert not torch.equal(before["loss_critic_oracle"], after["loss_critic_oracle"])


def test_dual_gae_runs_one_module_once_and_equals_two_views_of_it():
    actor, critics, _, batch = rollout("critics")
    shared = DualGAE(gamma=0.99, lmbda=0.95, oracle_value_network=critics,
                     standard_value_network=critics)  # fmt: skip
    # independent: two distinct modules over the same parameters, each run on its own
    oracle_view = TensorDictSequential(*critics.trunk, critics.head("oracle_value"))
    standard_view = TensorDictSequential(*critics.trunk, critics.head("standard_value"))
    views = DualGAE(gamma=0.99, lmbda=0.95, oracle_value_network=oracle_view,
                    standard_value_network=standard_view)  # fmt: skip
    calls = lstm_calls(critics)
    with torch.no_grad():
        a = shared(batch.clone())
        assert calls[0] == 1
        b = views(batch.clone())
        assert calls[0] == 3
    for key in ("advantage", "oracle_value_target", "standard_value_target", "oracle_advantage"):
        torch.testing.assert_close(a[key], b[key])
    with pytest.raises(ValueError, match="pass its parameters once"):
        from tensordict import TensorDict

        own = TensorDict.from_module(critics)
        shared(batch.clone(), params=TensorDict(oracle=own, standard=own))


def test_states_are_recorded_once_per_trunk_and_not_again_for_the_actors():
    env = make_small_env()
    actor, critics, _ = networks("critics", env)
    record = RecordRecurrentStates(critics, critics, actor=actor)
    assert len(record.memories) == 1 and "critics_h" in record.keys
    # while acting, the same states: the collector's policy steps the critics' trunk once
    policy = collector_policy(actor, critics, critics)
    env.append_transform(recurrent_primers(policy))
    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
        acted = env.rollout(20, policy, break_when_any_done=False)
    recorded = record(acted.exclude("critics_h", "critics_c", ("next", "critics_h"),
                                    ("next", "critics_c")))  # fmt: skip
    for key in ("critics_h", ("next", "critics_c")):
        torch.testing.assert_close(recorded[key], acted[key], atol=1e-5, rtol=1e-5)
    all_actor, all_critic, _ = networks("all", env)
    assert RecordRecurrentStates(all_critic, all_critic, actor=all_actor).keys == []
    assert (
        collector_policy(all_actor, all_critic, all_critic).out_keys
        == collector_policy(all_actor).out_keys
    )


def test_the_actor_of_the_shared_trunk_deploys_without_the_state(tmp_path):
    env = make_small_env()
    actor, _, _ = networks("all", env)
    env.append_transform(recurrent_primers(actor))
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        acted = env.rollout(20, actor, break_when_any_done=False)
    deployed = load_actor(export_actor(actor, tmp_path / "actor.pt2", env.reset()))
    logits = []
    for t in range(acted.shape[1]):
        step = acted[:, t].select("observation", "direction", "is_init").clone()
        logits.append(deployed(step)["logits"])
    torch.testing.assert_close(torch.stack(logits, 1), acted["logits"], atol=1e-5, rtol=1e-5)
    deploy_env = make_small_env(num_envs=2, seed=1)
    deploy_env.append_transform(RemovePrivilegedState())
    played = deploy_env.rollout(10, deployed, break_when_any_done=False)
    assert "state" not in played.keys(True)


def test_one_clip_group_per_set_of_networks_that_share_parameters():
    env = make_small_env()
    for trunks, names in (("critics", ["actor", "oracle_standard"]),
                          ("all", ["actor_oracle_standard"])):  # fmt: skip
        actor, oracle, standard = networks(trunks, env)
        loss = loss_of(actor, oracle, standard)
        groups = parameter_groups(loss)
        assert list(groups) == names
        every = [id(p) for ps in groups.values() for p in ps]
        assert len(every) == len(set(every)) == len({id(p) for p in loss.parameters()})
        for p in loss.parameters():
            p.grad = torch.full_like(p, 1.0)
        norms = clip_grad_norms(groups, max_norm=1.0)
        for name, params in groups.items():  # each group to the clip on its own, once
            expected = float(torch.sqrt(torch.tensor(float(sum(p.numel() for p in params)))))
            assert norms[name] == pytest.approx(expected, rel=1e-5)
            clipped = torch.sqrt(sum(p.grad.pow(2).sum() for p in params))
            assert float(clipped) == pytest.approx(1.0, rel=1e-5)


@pytest.mark.parametrize("trunks", ["critics", "all"])
def test_saturation_reads_each_critics_own_head_on_a_shared_trunk(trunks):
    actor, critic, _, batch = rollout(trunks)
    loss = loss_of(actor, critic, critic)
    with torch.no_grad():
        loss.value_estimator(batch)
        (layer,) = tanh_heads(critic.head("oracle_value"))  # its Linear -> Tanh
        layer.weight.mul_(1e3)  # the oracle head's units all saturate, no other head's
    meter = HeadSaturation(saturation_heads(loss))
    with meter, torch.no_grad():
        loss(batch)  # on the loss's own path: the heads alone where the trunk is the actor's
    fractions = meter.fractions()
    assert set(fractions) == {"actor", "oracle", "standard"}
    assert fractions["oracle"] > 0.9
    assert fractions["standard"] < 0.5 and fractions["actor"] < 0.5


@pytest.mark.parametrize(
    ("algo", "trunks"),
    [("uaac", "critics"), ("recurrent", "critics"), ("aac", "all"), ("oracle_guiding", "all"),
     ("dcrl_state", "all")],
)  # fmt: skip
def test_layouts_a_method_cannot_use_are_refused_by_name(algo, trunks):
    with pytest.raises(ConfigError, match=f"--trunks {trunks} is for .* not --algo {algo}"):
        TrainConfig(env=ENV, algo=algo, trunks=trunks).validate()


@pytest.mark.parametrize(
    ("algo", "trunks", "critics"),
    [("dcrl", "critics", ("oracle", "standard")), ("dcrl", "all", ("oracle", "standard")),
     ("uaac", "all", ("oracle",)), ("recurrent", "all", ("standard",))],
)  # fmt: skip
def test_build_agent_shares_the_trunks_it_is_told_to(algo, trunks, critics):
    env = make_small_env(num_envs=1)
    shared = build_agent(TrainConfig(env=ENV, algo=algo, trunks=trunks).validate(), env)
    separate = build_agent(TrainConfig(env=ENV, algo=algo, trunks="separate").validate(), env)
    assert shared.loss.critics == critics
    count = lambda agent: sum(p.numel() for p in agent.loss.parameters())  # noqa: E731
    assert count(shared) < count(separate)
    actor_size = sum(p.numel() for p in shared.actor.parameters())
    assert actor_size == sum(p.numel() for p in separate.actor.parameters())
    lstms = {id(m) for m in shared.loss.modules() if isinstance(m, LSTMModule)}
    assert len(lstms) == (1 if trunks == "all" else 2)


@pytest.mark.parametrize("algo", ALGORITHMS)
def test_the_default_layout_is_dcrls_critics_on_one_trunk_at_half_weight_and_separate_else(algo):
    config = TrainConfig(env=ENV, algo=algo).validate()
    if algo == "dcrl":  # docs/results/trunks.md: the rule's one layout level everywhere, faster
        assert (config.trunks, config.standard_critic_weight) == ("critics", 0.5)
    else:
        assert (config.trunks, config.standard_critic_weight) == ("separate", 1.0)


def test_a_layout_or_weight_named_is_kept_as_named():
    # the half weight belongs to auto's layout only
    named = TrainConfig(env=ENV, algo="dcrl", trunks="critics").validate()
    assert (named.trunks, named.standard_critic_weight) == ("critics", 1.0)
    weighted = TrainConfig(env=ENV, algo="dcrl", standard_critic_weight=2.0).validate()
    assert (weighted.trunks, weighted.standard_critic_weight) == ("critics", 2.0)
    assert TrainConfig(env=ENV, algo="dcrl", trunks="separate").validate().trunks == "separate"


def test_the_default_dcrl_agent_has_two_trunks_and_v_h_at_half_the_critic_coeff():
    env = make_small_env(num_envs=1)
    agent = build_agent(TrainConfig(env=ENV, algo="dcrl").validate(), env)
    lstms = {id(m) for m in agent.loss.modules() if isinstance(m, LSTMModule)}
    assert len(lstms) == 2  # the actor's and the critics' (separate networks: 3)
    assert agent.oracle_critic is agent.standard_critic
    assert agent.loss.critic_weights == {"oracle": 0.5, "standard": 0.25}


def test_a_shared_trunk_run_resumes_with_its_weights_and_refuses_another_layout(tmp_path, capsys):
    from torchrl_dcrl.training import a2c_defaults, main
    from torchrl_dcrl.training.checkpoint import load_checkpoint

    log_dir = tmp_path / "run"
    argv = ["--env", "MiniGrid-Empty-5x5-v0", "--eval-episodes", "0", "--no-progress",
            "--threads", "1", "--log-dir", str(log_dir), "--trunks", "all"]  # fmt: skip
    assert main(a2c_defaults(), [*argv, "--total-frames", "128"], prog="a2c") == 0
    first = load_checkpoint(log_dir)
    assert first["config"]["trunks"] == "all"
    shared = [k for k in first["loss"] if k.startswith("oracle_critic_network.module.0.")]
    assert shared, "the critic's trunk is the actor's, saved under both names"
    defaults = {**a2c_defaults(), "env": "MiniGrid-Empty-5x5-v0"}  # as the recipe sets them
    assert main(defaults, ["--resume", str(log_dir), "--no-progress", "--total-frames", "256"],
                prog="a2c") == 0  # fmt: skip
    resumed = load_checkpoint(log_dir)
    assert resumed["frames"] > first["frames"]
    assert any(not torch.equal(first["loss"][k], resumed["loss"][k]) for k in shared)
    capsys.readouterr()
    assert main(defaults, ["--resume", str(log_dir), "--trunks", "separate"], prog="a2c") == 2
    assert "--trunks" in capsys.readouterr().err


def test_a_default_dcrl_run_records_its_resolved_layout_and_resumes_under_auto(tmp_path, capsys):
    from torchrl_dcrl.training import a2c_defaults, main
    from torchrl_dcrl.training.checkpoint import load_checkpoint

    log_dir = tmp_path / "run"
    argv = ["--env", "MiniGrid-Empty-5x5-v0", "--eval-episodes", "0", "--no-progress",
            "--threads", "1", "--log-dir", str(log_dir)]  # fmt: skip
    assert main(a2c_defaults(), [*argv, "--total-frames", "128"], prog="a2c") == 0
    stored = load_checkpoint(log_dir)["config"]
    assert (stored["trunks"], stored["standard_critic_weight"]) == ("critics", 0.5)
    defaults = {**a2c_defaults(), "env": "MiniGrid-Empty-5x5-v0"}
    resume = ["--resume", str(log_dir), "--no-progress", "--total-frames", "256"]
    # auto typed again resolves to the run's layout: no clash
    assert main(defaults, [*resume, "--trunks", "auto"], prog="a2c") == 0
    assert load_checkpoint(log_dir)["frames"] == 256
    capsys.readouterr()
    assert main(defaults, [*resume, "--standard-critic-weight", "1"], prog="a2c") == 2
    assert "--standard-critic-weight 0.5 (got 1.0)" in capsys.readouterr().err


def test_auto_typed_on_resume_is_the_stored_methods_and_an_old_record_ran_separate(tmp_path):
    import torch as th

    from torchrl_dcrl.training import a2c_defaults, main
    from torchrl_dcrl.training.checkpoint import CHECKPOINT, load_checkpoint

    argv = ["--env", "MiniGrid-Empty-5x5-v0", "--eval-episodes", "0", "--no-progress",
            "--threads", "1", "--total-frames", "128"]  # fmt: skip
    uaac, old = tmp_path / "uaac", tmp_path / "old"
    assert main(a2c_defaults(), [*argv, "--algo", "uaac", "--log-dir", str(uaac)]) == 0
    # the command line's --algo is the recipe's (dcrl), for which auto is critics; the stored
    # run is UAAC's, for which auto is separate: no clash
    defaults = {**a2c_defaults(), "env": "MiniGrid-Empty-5x5-v0"}
    resume = ["--no-progress", "--total-frames", "256", "--trunks", "auto"]
    assert main(defaults, ["--resume", str(uaac), *resume]) == 0
    # a DCRL checkpoint written before --trunks existed holds no layout: it ran separate
    assert main(a2c_defaults(), [*argv, "--trunks", "separate", "--log-dir", str(old)]) == 0
    state = load_checkpoint(old)
    for key in ("trunks", "standard_critic_weight"):
        del state["config"][key]
    th.save(state, old / CHECKPOINT)
    assert main(defaults, ["--resume", str(old), "--no-progress", "--total-frames", "256"]) == 0
    assert load_checkpoint(old)["config"]["trunks"] == "separate"


def test_a_critic_on_the_actors_trunk_needs_the_actor_to_record_and_a_synchronous_collector():
    env = make_small_env()
    actor, critic, _ = networks("all", env)
    with pytest.raises(ValueError, match=r"pass that actor, RecordRecurrentStates\(\.\.\., actor"):
        RecordRecurrentStates(critic, critic)  # it would record the actor's states again
    other = make_actor(env.observation_spec, env.action_spec, observation_keys(env))
    with pytest.raises(ValueError, match="pass that actor"):
        RecordRecurrentStates(critic, critic, actor=other)
    with pytest.raises(ConfigError, match="--trunks all .* --collector async"):
        TrainConfig(env=ENV, algo="dcrl", trunks="all", collector="async").validate()
    TrainConfig(env=ENV, algo="dcrl", trunks="critics", collector="async").validate()


def test_each_critics_weight_scales_its_own_term_and_its_share_of_the_trunks_gradient():
    actor, critics, _, batch = rollout("critics")
    plain = loss_of(actor, critics, critics)  # each critic at critic_coeff 0.5
    weighted = loss_of(actor, critics, critics, critic_coeff={"oracle": 0.5, "standard": 0.125})
    with torch.no_grad():
        plain.value_estimator(batch)
    a, b = plain(batch.clone()), weighted(batch.clone())
    # each term is its critic's weight times the squared error: 0.5 and 0.125 of the same error
    torch.testing.assert_close(b["loss_critic_oracle"], a["loss_critic_oracle"])
    torch.testing.assert_close(b["loss_critic_standard"], a["loss_critic_standard"] / 4)
    # on the shared trunk the two gradients add at those weights: computed term by term at
    # the default weights, then mixed by hand
    trunk = [p for m in critics.trunk for p in m.parameters()]
    grad = lambda term: torch.autograd.grad(term, trunk, retain_graph=True)  # noqa: E731
    orc, std = grad(a["loss_critic_oracle"]), grad(a["loss_critic_standard"])
    mixed = grad(b["loss_critic_oracle"] + b["loss_critic_standard"])
    for got, o, s in zip(mixed, orc, std, strict=True):
        torch.testing.assert_close(got, o + s / 4, rtol=1e-5, atol=1e-8)
    assert float(weighted.critic_coeff) == 1.0 and weighted.critic_weights == {
        "oracle": 0.5,
        "standard": 0.125,
    }


@pytest.mark.parametrize(
    ("weights", "message"),
    [
        ({"oracle": 0.5, "standrd": 0.25}, "names the critic 'standrd'"),
        ({"oracle": 0.5}, "'standard' has none"),
        ({"oracle": 0.5, "standard": -1.0}, r"critic_coeff\['standard'\] must be a finite"),
        ({"oracle": float("inf"), "standard": 0.5}, r"critic_coeff\['oracle'\] must be a finite"),
        ({"oracle": "half", "standard": 0.5}, r"got 'half'"),
    ],
)
def test_a_bad_mapping_of_critic_weights_is_named(weights, message):
    actor, critics, _ = networks("critics", make_small_env(num_envs=1))
    with pytest.raises(ValueError, match=message):
        DualCriticLoss(actor, critics, critics, critic_coeff=weights)


def test_the_standard_critic_weight_reaches_the_loss_and_is_refused_without_a_v_h_critic():
    env = make_small_env(num_envs=1)
    config = TrainConfig(env=ENV, algo="dcrl", trunks="critics", standard_critic_weight=0.5)
    loss = build_agent(config.validate(), env).loss
    assert loss.critic_weights == {"oracle": 0.5, "standard": 0.25}
    assert float(loss.critic_coeff) == 1.0
    recurrent = TrainConfig(env=ENV, algo="recurrent", standard_critic_weight=0.5).validate()
    assert build_agent(recurrent, env).loss.critic_weights == {"standard": 0.25}
    plain = TrainConfig(env=ENV, algo="dcrl", trunks="separate").validate()
    assert build_agent(plain, env).loss.critic_weights is None
    with pytest.raises(ConfigError, match="--algo uaac has no V\\(h\\) critic"):
        TrainConfig(env=ENV, algo="uaac", standard_critic_weight=0.5).validate()
    for bad in (-1.0, 0.0):
        with pytest.raises(ConfigError, match=f"--standard-critic-weight must be > 0 .* got {bad}"):
            TrainConfig(env=ENV, algo="dcrl", standard_critic_weight=bad).validate()
    # a tensor weight is a weight; TorchRL's critic-term layout sums the weighted terms
    from torchrl_dcrl import DualCriticPPOLoss

    actor, critics, _, batch = rollout("critics")
    weights = {"oracle": torch.tensor(0.5), "standard": 0.125}
    plain = DualCriticLoss(actor, critics, critics, critic_coeff=weights)
    torchrl = DualCriticPPOLoss(actor, critics, critics, critic_coeff=weights)
    for loss in (plain, torchrl):
        loss.make_value_estimator(gamma=0.99, lmbda=0.95)
    with torch.no_grad():
        plain.value_estimator(batch)
    a, b = plain(batch.clone()), torchrl(batch.clone())
    torch.testing.assert_close(
        b["loss_critic"], a["loss_critic_oracle"] + a["loss_critic_standard"]
    )


@pytest.mark.parametrize("trunks", ["critics", "all"])
def test_a_detached_v_h_head_keeps_its_loss_off_the_trunk_and_changes_no_value(trunks):
    actor, critic, _, batch = rollout(trunks, detach=True)
    plain_actor, plain, _ = networks(trunks, make_small_env(), detach=False)
    # the same weights at one seed: the detach draws no random number and holds no parameter
    for (name, p), (other, q) in zip(
        critic.named_parameters(), plain.named_parameters(), strict=True
    ):
        assert torch.equal(p, q), (name, other)
    loss, plain_loss = loss_of(actor, critic, critic), loss_of(plain_actor, plain, plain)
    with torch.no_grad():
        loss.value_estimator(batch)
    out, plain_out = loss(batch.clone()), plain_loss(batch.clone())
    for term in ("loss_critic_oracle", "loss_critic_standard", "loss_objective"):
        torch.testing.assert_close(out[term], plain_out[term])
    parts = _parts(trunks, actor, critic)
    assert _reached(parts, out["loss_critic_standard"]) == {"standard"}  # the head alone
    assert _reached(parts, out["loss_critic_oracle"]) == {"trunk", "oracle"}
    if trunks == "all":
        assert _reached(parts, out["loss_objective"] + out["loss_entropy"]) == {"trunk", "policy"}


def test_detaching_v_h_is_refused_where_there_is_no_shared_trunk_or_no_v_h():
    env = make_small_env(num_envs=1)
    config = TrainConfig(env=ENV, algo="dcrl", trunks="all", detach_standard_head=True)
    loss = build_agent(config.validate(), env).loss
    head = loss.standard_critic_network.head("standard_value")
    assert isinstance(head.module[0], Detached)
    for algo, trunks in (("dcrl", "separate"), ("uaac", "all")):
        with pytest.raises(ConfigError, match=f"got --trunks {trunks}, --algo {algo}"):
            TrainConfig(env=ENV, algo=algo, trunks=trunks, detach_standard_head=True).validate()
