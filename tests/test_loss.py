import pytest
import torch
from conftest import hand_rollout, lstm_actor, lstm_critic, mlp_actor, mlp_critic
from torchrl.objectives import A2CLoss, ClipPPOLoss

from torchrl_dcrl import DualCriticLoss, DualGAE


def act(actor, data, perturb=0.0):
    """Record actions and their log-probabilities as a collector would, optionally from a
    slightly different behaviour policy so that PPO's ratio is not 1."""
    with torch.no_grad():
        data = actor(data)
        if perturb:
            data["action_log_prob"] = data["action_log_prob"] + perturb * torch.randn_like(
                data["action_log_prob"]
            )
    return data


def mlp_batch(seed=0, perturb=0.3):
    torch.manual_seed(seed)
    actor = mlp_actor()
    oracle = mlp_critic("oracle_value", with_state=True)
    standard = mlp_critic("standard_value", with_state=False)
    data, _ = hand_rollout({}, seed=seed)
    return actor, oracle, standard, act(actor, data, perturb)


def lstm_batch(seed=0, perturb=0.3):
    torch.manual_seed(seed)
    actor = lstm_actor()
    oracle = lstm_critic("oracle", "oracle_value", with_state=True)
    standard = lstm_critic("standard", "standard_value", with_state=False)
    data, _ = hand_rollout(
        {"oracle": (oracle, "oracle_value", True), "standard": (standard, "standard_value", False)},
        seed=seed,
    )
    # the actor's memory, recorded step by step as a collector would
    from torchrl.envs.utils import step_mdp  # noqa: F401  (documenting where this comes from)

    data["h_actor"] = torch.zeros(*data.shape, 1, 8)
    data["c_actor"] = torch.zeros(*data.shape, 1, 8)
    with torch.no_grad():
        for t in range(data.shape[1]):
            step = data[:, t]
            if t > 0:
                keep = ~step["is_init"].view(-1, 1, 1)
                step["h_actor"] = torch.where(keep, data[:, t - 1]["next", "h_actor"], 0.0)
                step["c_actor"] = torch.where(keep, data[:, t - 1]["next", "c_actor"], 0.0)
            step = actor(step)
            data[:, t] = step
    if perturb:
        data["action_log_prob"] += perturb * torch.randn_like(data["action_log_prob"])
    return actor, oracle, standard, data


@pytest.mark.parametrize("normalize", [False, True])
def test_standard_only_ppo_equals_torchrl_clip_ppo(normalize):
    actor, _, standard, data = mlp_batch()
    ours = DualCriticLoss(actor, None, standard, objective="ppo", normalize_advantage=normalize)
    ours.make_value_estimator(gamma=0.9, lmbda=0.95)
    theirs = ClipPPOLoss(
        actor,
        standard,
        clip_epsilon=0.2,
        entropy_coeff=0.01,
        critic_coeff=0.5,
        loss_critic_type="l2",
        normalize_advantage=normalize,
        functional=False,
    )
    theirs.set_keys(value="standard_value")
    theirs.make_value_estimator(gamma=0.9, lmbda=0.95)
    a, b = ours(data.clone()), theirs(data.clone())
    assert a["clip_fraction"] > 0
    for mine, torchrl in [
        ("loss_objective", "loss_objective"),
        ("loss_entropy", "loss_entropy"),
        ("loss_critic_standard", "loss_critic"),
        ("clip_fraction", "clip_fraction"),
        ("kl_approx", "kl_approx"),
    ]:
        # TorchRL standardizes with the unbiased std; we do the same
        torch.testing.assert_close(a[mine], b[torchrl], msg=mine, atol=1e-6, rtol=1e-5)


def test_standard_only_a2c_equals_torchrl_a2c():
    actor, _, standard, data = mlp_batch(seed=1, perturb=0.0)
    ours = DualCriticLoss(actor, None, standard, objective="a2c")
    ours.make_value_estimator(gamma=0.99, lmbda=1.0)
    theirs = A2CLoss(
        actor,
        standard,
        entropy_coeff=0.01,
        critic_coeff=0.5,
        loss_critic_type="l2",
        functional=False,
    )
    theirs.set_keys(value="standard_value")
    theirs.make_value_estimator(gamma=0.99, lmbda=1.0)
    a, b = ours(data.clone()), theirs(data.clone())
    for mine, torchrl in [
        ("loss_objective", "loss_objective"),
        ("loss_entropy", "loss_entropy"),
        ("loss_critic_standard", "loss_critic"),
    ]:
        torch.testing.assert_close(a[mine], b[torchrl], msg=mine, atol=1e-6, rtol=1e-5)


def test_a2c_policy_term_is_weighted_by_the_dual_advantage():
    actor, oracle, standard, data = mlp_batch(seed=2, perturb=0.0)
    loss = DualCriticLoss(actor, oracle, standard, objective="a2c", beta=0.5)
    out = loss(data.clone())
    estimated = loss.value_estimator(data.clone())
    with torch.no_grad():
        log_prob = actor.get_dist(data).log_prob(data["action"])
    expected = -(log_prob.unsqueeze(-1) * estimated["advantage"]).mean()
    torch.testing.assert_close(out["loss_objective"], expected)
    fraction = (estimated["standard_advantage"] > 0).float().mean()
    torch.testing.assert_close(out["beta_applied_fraction"], fraction)
    assert 0 < fraction < 1


def test_ppo_clip_fraction_counts_ratios_outside_the_band():
    actor, oracle, standard, data = mlp_batch(seed=3, perturb=0.0)
    ratio = torch.linspace(0.5, 1.5, data.numel()).view(data.shape)  # pi_new / pi_old
    data["action_log_prob"] = data["action_log_prob"] - ratio.log()
    out = DualCriticLoss(actor, oracle, standard, clip_epsilon=0.2)(data)
    expected = ((ratio < 0.8) | (ratio > 1.2)).float().mean()
    torch.testing.assert_close(out["clip_fraction"], expected, atol=1.5 / data.numel(), rtol=0)


def _grad_owners(loss, term, out):
    loss.zero_grad(set_to_none=True)
    out[term].backward(retain_graph=True)
    owners = set()
    for name in ("actor_network", "oracle_critic_network", "standard_critic_network"):
        grads = [p.grad for p in getattr(loss, name).parameters()]
        if any(g is not None and g.abs().sum() > 0 for g in grads):
            owners.add(name)
    return owners


@pytest.mark.parametrize("objective", ["ppo", "a2c"])
@pytest.mark.parametrize("differentiable_estimator", [False, True])
def test_gradients_reach_only_their_own_network(objective, differentiable_estimator):
    actor, oracle, standard, data = lstm_batch(seed=5)
    loss = DualCriticLoss(actor, oracle, standard, objective=objective)
    # even an estimator that lets gradients through must not leak into the actor's terms
    loss.make_value_estimator(gamma=0.99, lmbda=0.95, differentiable=differentiable_estimator)
    out = loss(data)
    assert _grad_owners(loss, "loss_objective", out) == {"actor_network"}
    assert _grad_owners(loss, "loss_entropy", out) == {"actor_network"}
    assert _grad_owners(loss, "loss_critic_oracle", out) == {"oracle_critic_network"}
    assert _grad_owners(loss, "loss_critic_standard", out) == {"standard_critic_network"}


def test_lstm_networks_with_episode_starts_inside_sequences():
    actor, oracle, standard, data = lstm_batch(seed=6, perturb=0.0)
    loss = DualCriticLoss(actor, oracle, standard, objective="ppo")
    out = loss(data)
    # no perturbation and the same parameters: the recurrent pass of the loss reproduces the
    # log-probabilities recorded step by step, so the ratio is exactly 1
    torch.testing.assert_close(out["kl_approx"], torch.tensor(0.0), atol=1e-6, rtol=0)
    assert out["clip_fraction"] == 0
    total = sum(v for k, v in out.items() if k.startswith("loss_"))
    total.backward()
    assert all(p.grad is not None for p in loss.parameters())


def test_set_keys_renames_end_to_end():
    actor, oracle, standard, data = mlp_batch(seed=7)
    reference = DualCriticLoss(actor, oracle, standard)(data.clone())

    from tensordict.nn import TensorDictModule

    renamed_oracle = TensorDictModule(oracle.module, oracle.in_keys, ["v_hs"])
    renamed_standard = TensorDictModule(standard.module, standard.in_keys, ["v_h"])
    loss = DualCriticLoss(actor, renamed_oracle, renamed_standard)
    loss.set_keys(
        oracle_value="v_hs",
        standard_value="v_h",
        advantage="a_dual",
        reward="r",
        sample_log_prob="old_lp",
        action="act",
        oracle_value_target=("targets", "orc"),
    )
    renamed = data.clone()
    renamed.rename_key_(("next", "reward"), ("next", "r"))
    renamed.rename_key_("action_log_prob", "old_lp")
    renamed.rename_key_("action", "act")
    out = loss(renamed)
    for key in reference.keys():
        torch.testing.assert_close(out[key], reference[key], msg=key)
    estimated = loss.value_estimator(renamed.clone())
    assert "a_dual" in estimated.keys() and ("targets", "orc") in estimated.keys(True)


def test_single_critic_baselines_train_one_critic():
    actor, oracle, standard, data = mlp_batch(seed=8)
    uaac = DualCriticLoss(actor, oracle, None)
    out = uaac(data.clone())
    assert "loss_critic_standard" not in out.keys() and out["beta_applied_fraction"] == 0
    recurrent = DualCriticLoss(actor, None, standard)
    out = recurrent(data.clone())
    assert "loss_critic_oracle" not in out.keys() and out["beta_applied_fraction"] == 1


def test_bad_construction_is_named():
    actor, oracle, standard, _ = mlp_batch()
    with pytest.raises(ValueError, match="at least one critic"):
        DualCriticLoss(actor, None, None)
    with pytest.raises(ValueError, match="objective"):
        DualCriticLoss(actor, oracle, standard, objective="sac")
    with pytest.raises(ValueError, match="beta"):
        DualCriticLoss(actor, oracle, standard, beta=1.2)
    with pytest.raises(ValueError, match="loss_critic_type"):
        DualCriticLoss(actor, oracle, standard, loss_critic_type="huber")
    with pytest.raises(TypeError, match="actor_network"):
        DualCriticLoss(standard, oracle, standard)


def test_missing_inputs_are_named():
    actor, oracle, standard, data = mlp_batch()
    loss = DualCriticLoss(actor, oracle, standard)
    with pytest.raises(KeyError, match="action_log_prob"):
        loss(data.exclude("action_log_prob"))
    with pytest.raises(KeyError, match="state"):
        loss(data.exclude("state"))


def test_precomputed_advantage_is_used_as_is():
    actor, oracle, standard, data = mlp_batch(seed=9, perturb=0.0)
    loss = DualCriticLoss(actor, oracle, standard, objective="a2c")
    data = DualGAE(
        gamma=0.9, lmbda=0.9, oracle_value_network=oracle, standard_value_network=standard
    )(data)
    data["advantage"] = torch.ones_like(data["advantage"])
    out = loss(data)
    with torch.no_grad():
        log_prob = actor.get_dist(data).log_prob(data["action"])
    torch.testing.assert_close(out["loss_objective"], -log_prob.mean())
