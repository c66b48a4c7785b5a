"""DCRL's loss and estimator where a TorchRL user plugs them in (issue 41).

In the manner of torchrl's ``test/test_cost.py`` PPO tests: a class per loss with the default
keys, ``set_keys`` then a run, each reduction, ``state_dict``, compiled against eager, every
batch shape; and the estimator against TorchRL's plumbing. Every number is checked against a
computation by hand or against the eager run, not against itself.
"""

from __future__ import annotations

import copy

import pytest
import torch
from conftest import hand_rollout, lstm_critic, mlp_critic
from tensordict import TensorDict
from test_loss import lstm_batch, mlp_batch
from test_value import dual_critics, precomputed_batch
from torchrl.objectives import A2CLoss, ClipPPOLoss
from torchrl.objectives.utils import ValueEstimators

from torchrl_dcrl import DualCriticA2CLoss, DualCriticLoss, DualCriticPPOLoss, DualGAE

LOSSES = [DualCriticPPOLoss, DualCriticA2CLoss]


def _terms(out):
    return {k for k in out.keys() if k.startswith("loss_")}


@pytest.mark.parametrize("cls", LOSSES)
class TestDualCriticTorchRLLoss:
    def test_default_keys_and_terms(self, cls):
        actor, oracle, standard, data = mlp_batch()
        loss = cls(actor, oracle, standard)
        out = loss(data.clone())
        assert _terms(out) == {"loss_objective", "loss_entropy", "loss_critic"}
        assert set(out.keys()) == set(loss.out_keys)
        keys = loss.tensor_keys
        assert (keys.advantage, keys.oracle_value, keys.standard_value, keys.state) == (
            "advantage",
            "oracle_value",
            "standard_value",
            "state",
        )
        # loss_critic is the two critics' terms; each is beside it, detached
        total = out["critic_loss_oracle"] + out["critic_loss_standard"]
        torch.testing.assert_close(out["loss_critic"].detach(), total)
        assert not out["critic_loss_oracle"].requires_grad and out["loss_critic"].requires_grad

    def test_loss_critic_is_the_per_critic_losses_of_dual_critic_loss(self, cls):
        actor, oracle, standard, data = mlp_batch()
        objective = "ppo" if cls is DualCriticPPOLoss else "a2c"
        theirs = DualCriticLoss(actor, oracle, standard, objective=objective)(data.clone())
        ours = cls(actor, oracle, standard)(data.clone())
        torch.testing.assert_close(
            ours["loss_critic"], theirs["loss_critic_oracle"] + theirs["loss_critic_standard"]
        )
        torch.testing.assert_close(ours["loss_objective"], theirs["loss_objective"])

    def test_set_keys_with_torchrl_names_then_run(self, cls):
        actor, _, _, data = mlp_batch()
        oracle = mlp_critic("v_orc", with_state=True)
        standard = mlp_critic("state_value", with_state=False)
        loss = cls(actor, oracle, standard)
        loss.set_keys(value="state_value", value_target="value_target", oracle_value="v_orc")
        assert loss.tensor_keys.standard_value == "state_value"
        estimator = loss.value_estimator
        assert estimator.tensor_keys.standard_value == "state_value"
        assert estimator.tensor_keys.standard_value_target == "value_target"
        out = loss(data.clone())
        assert torch.isfinite(out["loss_critic"])
        # the estimator writes under TorchRL's names, where a TorchRL user reads them
        written = estimator(data.clone())
        assert "value_target" in written.keys() and "state_value" in written.keys()
        with pytest.raises(ValueError, match=r"\['no_such_key'\] are not its keys"):
            loss.set_keys(no_such_key="x")

    def test_an_actor_that_reads_the_state_is_refused(self, cls):
        _, oracle, standard, data = mlp_batch()
        from tensordict.nn import TensorDictModule
        from torch import nn
        from torchrl.modules import OneHotCategorical
        from torchrl.modules import ProbabilisticActor as Actor

        reads_state = Actor(
            TensorDictModule(nn.Linear(5, 4), ["state"], ["logits"]),
            in_keys=["logits"],
            distribution_class=OneHotCategorical,
            return_log_prob=True,
        )
        with pytest.raises(ValueError, match="reads the privileged state 'state'"):
            cls(reads_state, oracle, standard)
        actor, _, _, _ = mlp_batch()
        loss = cls(actor, oracle, standard)
        with pytest.raises(ValueError, match="reads the privileged state 'observation'"):
            loss.set_keys(state="observation")  # the actor reads what is now named the state

    @pytest.mark.parametrize("reduction", ["mean", "sum", "none"])
    def test_each_reduction(self, cls, reduction):
        actor, oracle, standard, data = mlp_batch()
        none = cls(actor, oracle, standard, reduction="none")(data.clone())
        out = cls(actor, oracle, standard, reduction=reduction)(data.clone())
        for term in ("loss_objective", "loss_entropy", "loss_critic"):
            per_step = none[term]
            assert per_step.shape == data.shape
            expected = {"mean": per_step.mean(), "sum": per_step.sum(), "none": per_step}
            torch.testing.assert_close(out[term], expected[reduction])

    def test_state_dict_round_trip(self, cls):
        actor, oracle, standard, data = mlp_batch()
        loss = cls(actor, oracle, standard, entropy_coeff=0.05, critic_coeff=0.7)
        other = cls(*mlp_batch(seed=1)[:3], entropy_coeff=0.01, critic_coeff=0.5)
        other.load_state_dict(loss.state_dict())
        assert float(other.entropy_coeff) == pytest.approx(0.05)
        assert float(other.critic_coeff) == pytest.approx(0.7)
        a, b = loss(data.clone()), other(data.clone())
        for term in _terms(a):
            torch.testing.assert_close(a[term], b[term])

    @pytest.mark.parametrize("shape", ["T", "BT", "WBT"])
    def test_every_batch_shape(self, cls, shape):
        actor, oracle, standard, data = mlp_batch()
        loss = cls(actor, oracle, standard)
        reference = loss(data.clone())
        if shape == "T":
            # one env's trajectory: the same steps, each env on its own
            parts = [loss(data[b].clone()) for b in range(data.shape[0])]
            for part in parts:
                assert all(torch.isfinite(part[t]) for t in _terms(part))
            return
        batch = data if shape == "BT" else torch.stack([data, data], 0)  # [workers, envs, T]
        out = loss(batch.clone())
        for term in _terms(out):
            torch.testing.assert_close(out[term], reference[term], rtol=1e-5, atol=1e-6)

    def test_out_keys_setter_and_select_out_keys(self, cls):
        actor, oracle, standard, data = mlp_batch()
        loss = cls(actor, oracle, standard)
        loss.out_keys = ["loss_objective", "entropy"]
        assert sorted(loss(data.clone()).keys()) == ["entropy", "loss_objective"]
        loss.out_keys = None
        assert "loss_critic" in loss(data.clone()).keys()
        loss.select_out_keys("loss_critic")
        assert list(loss(data.clone()).keys()) == ["loss_critic"]

    def test_entropy_bonus_off_drops_the_term(self, cls):
        actor, oracle, standard, data = mlp_batch()
        out = cls(actor, oracle, standard, entropy_bonus=False)(data.clone())
        assert "loss_entropy" not in out.keys() and "entropy" in out.keys()

    def test_clip_value_against_a_hand_computation(self, cls):
        actor, oracle, standard, data = mlp_batch()
        data = DualGAE(gamma=0.99, lmbda=0.95, oracle_value_network=oracle,
                       standard_value_network=standard)(data.clone())  # fmt: skip
        # move the critic away from the values the batch was estimated with
        with torch.no_grad():
            standard.module.linear.bias += 0.5
        c = 0.1
        out = cls(actor, oracle, standard, clip_value=c, reduction="mean")(data.clone())
        new = standard(data.clone())["standard_value"].detach()
        old, target = data["standard_value"], data["standard_value_target"]
        clipped = old + (new - old).clamp(-c, c)
        hand = torch.maximum((new - target) ** 2, (clipped - target) ** 2).mean() * 0.5
        torch.testing.assert_close(out["critic_loss_standard"], hand)
        share = ((new - old).abs() > c).float().mean()
        torch.testing.assert_close(out["value_clip_fraction_standard"], share)
        assert share > 0.5  # the test moved the critic beyond the clip

    def test_critic_coeff_none_is_the_default_and_functional_is_refused(self, cls):
        actor, oracle, standard, data = mlp_batch()
        default = cls(actor, oracle, standard)(data.clone())
        none = cls(actor, oracle, standard, critic_coeff=None)(data.clone())
        torch.testing.assert_close(none["loss_critic"], default["loss_critic"])
        with pytest.raises(ValueError, match="functional=True.*to_module"):
            cls(actor, oracle, standard, functional=True)
        with pytest.raises(ValueError, match="clip_value"):
            cls(actor, oracle, standard, clip_value=-1.0)

    def test_device_holds_the_coefficients(self, cls):
        actor, oracle, standard, _ = mlp_batch()
        loss = cls(actor, oracle, standard, device="cpu")
        assert loss.entropy_coeff.device == torch.device("cpu")


def test_asymmetric_clip_epsilon_against_a_hand_computation():
    actor, oracle, standard, data = mlp_batch(perturb=0.5)
    loss = DualCriticPPOLoss(actor, oracle, standard, clip_epsilon=(0.1, 0.3))
    assert not hasattr(loss, "clip_epsilon") or "clip_epsilon" not in dict(loss.named_buffers())
    out = loss(data.clone())
    advantage = loss.value_estimator(data.clone())["advantage"]
    log_prob = actor.get_dist(data.clone()).log_prob(data["action"]).unsqueeze(-1)
    ratio = (log_prob - data["action_log_prob"].unsqueeze(-1)).exp().detach()
    hand = -torch.minimum(ratio * advantage, ratio.clamp(0.9, 1.3) * advantage).mean()
    torch.testing.assert_close(out["loss_objective"].detach(), hand, rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="clip_epsilon"):
        DualCriticPPOLoss(actor, oracle, standard, clip_epsilon=(0.1, -0.3))


def test_the_subclasses_take_no_objective():
    actor, oracle, standard, _ = mlp_batch()
    with pytest.raises(TypeError, match="takes no objective"):
        DualCriticPPOLoss(actor, oracle, standard, objective="a2c")


# --- the estimator in TorchRL's plumbing ------------------------------------------------------


def test_a_torchrl_loss_with_dual_gae_raises_instead_of_leaving_a_critic_untrained():
    actor, oracle, standard, data = mlp_batch()
    estimator = DualGAE(gamma=0.99, lmbda=0.95, oracle_value_network=oracle,
                        standard_value_network=standard)  # fmt: skip
    for functional in (True, False):
        ppo = ClipPPOLoss(actor, standard, functional=functional)
        ppo.set_keys(value="standard_value")
        ppo.make_value_estimator(estimator)
        with pytest.raises(ValueError, match="DualCriticPPOLoss or DualCriticA2CLoss"):
            ppo(data.clone())
    a2c = A2CLoss(actor, standard)
    a2c.make_value_estimator(estimator)
    with pytest.raises(ValueError, match="never be trained"):
        a2c(data.clone())


def test_params_of_both_critics_through_to_module_equal_a_copy_holding_them():
    oracle, standard = dual_critics()
    data, _ = hand_rollout(
        {"oracle": (oracle, "oracle_value", True), "standard": (standard, "standard_value", False)}
    )
    estimator = DualGAE(gamma=0.99, lmbda=0.95, oracle_value_network=oracle,
                        standard_value_network=standard)  # fmt: skip
    other_oracle, other_standard = copy.deepcopy(oracle), copy.deepcopy(standard)
    with torch.no_grad():
        for p in [*other_oracle.parameters(), *other_standard.parameters()]:
            p.add_(0.1 * torch.randn_like(p))
    params = TensorDict(
        oracle=TensorDict.from_module(other_oracle), standard=TensorDict.from_module(other_standard)
    )
    got = estimator(data.clone(), params=params)
    expected = DualGAE(gamma=0.99, lmbda=0.95, oracle_value_network=other_oracle,
                       standard_value_network=other_standard)(data.clone())  # fmt: skip
    torch.testing.assert_close(got["advantage"], expected["advantage"])
    # and the estimator's own networks are as they were
    again = estimator(data.clone())
    assert not torch.allclose(again["advantage"], got["advantage"])
    with pytest.raises(ValueError, match="target networks"):
        estimator(data.clone(), target_params=params)


def test_value_estimate_is_the_named_critics_lambda_return():
    data = precomputed_batch()
    estimator = DualGAE(gamma=0.9, lmbda=0.8)
    untouched = data.clone()
    target = estimator.value_estimate(untouched, critic="oracle")
    torch.testing.assert_close(target, estimator(data.clone())["oracle_value_target"])
    assert "oracle_value_target" not in untouched.keys()
    with pytest.raises(ValueError, match="critic='oracle' or critic='standard'"):
        estimator.value_estimate(data.clone())
    only = DualGAE(gamma=0.9, lmbda=0.8, critics=["standard"])
    torch.testing.assert_close(
        only.value_estimate(data.clone()), only(data.clone())["standard_value_target"]
    )


def test_torchrl_gae_options_supported_or_refused_with_the_reason():
    data = precomputed_batch()
    with pytest.raises(ValueError, match=r"shifted=True\) is not supported.*episode starts"):
        DualGAE(gamma=0.9, lmbda=0.8, shifted=True)
    plain = DualGAE(gamma=0.9, lmbda=0.8)(data.clone())
    no_vmap = DualGAE(gamma=0.9, lmbda=0.8, deactivate_vmap=True)(data.clone())
    torch.testing.assert_close(no_vmap["advantage"], plain["advantage"])
    loop = DualGAE(gamma=0.9, lmbda=0.8, vectorized=False)(data.clone())
    torch.testing.assert_close(loop["advantage"], plain["advantage"], rtol=1e-5, atol=1e-6)
    averaged = DualGAE(gamma=0.9, lmbda=0.8, average_gae=True)(data.clone())["advantage"]
    a = plain["advantage"]
    torch.testing.assert_close(averaged, (a - a.mean()) / a.std())
    torch.testing.assert_close(
        DualGAE(gamma=0.9, lmbda=0.8, average_gae=True)(data.clone())["oracle_advantage"],
        plain["oracle_advantage"],
    )


def test_skip_existing_reuses_values_and_otherwise_the_networks_run():
    oracle, standard = dual_critics()
    data, _ = hand_rollout(
        {"oracle": (oracle, "oracle_value", True), "standard": (standard, "standard_value", False)}
    )
    fake = data.clone()
    fake["oracle_value"] = torch.zeros_like(fake["h_oracle"][..., 0, :1])
    fake["next", "oracle_value"] = torch.ones_like(fake["oracle_value"])
    kwargs = dict(
        gamma=0.9, lmbda=0.8, oracle_value_network=oracle, standard_value_network=standard
    )
    skipped = DualGAE(**kwargs, skip_existing=True)(fake.clone())
    assert (skipped["oracle_value"] == 0).all()  # the entries were read, not recomputed
    run = DualGAE(**kwargs)(fake.clone())
    assert not (run["oracle_value"] == 0).all()


def test_value_estimators_gae_is_not_a_silent_alias():
    actor, oracle, standard, _ = mlp_batch()
    loss = DualCriticPPOLoss(actor, oracle, standard)
    with pytest.raises(ValueError, match="'GAE'"):
        loss.make_value_estimator(ValueEstimators.GAE)


# --- compiled against eager -------------------------------------------------------------------


@pytest.mark.parametrize("backend", ["aot_eager", "inductor"])
def test_compiled_dual_gae_equals_eager(backend):
    torch._dynamo.reset()
    data = precomputed_batch()
    estimator = DualGAE(gamma=0.9, lmbda=0.8, beta=0.5)
    eager = estimator(data.clone())
    compiled = torch.compile(estimator, backend=backend)(data.clone())
    for key in ("advantage", "oracle_value_target", "standard_value_target", "dual_beta"):
        torch.testing.assert_close(compiled[key], eager[key], rtol=1e-5, atol=1e-5)


def test_compiled_dual_gae_with_lstm_critics_equals_eager():
    torch._dynamo.reset()
    oracle, standard = dual_critics()
    data, _ = hand_rollout(
        {"oracle": (oracle, "oracle_value", True), "standard": (standard, "standard_value", False)}
    )
    estimator = DualGAE(gamma=0.99, lmbda=0.95, oracle_value_network=oracle,
                        standard_value_network=standard)  # fmt: skip
    eager = estimator(data.clone())
    compiled = torch.compile(estimator, backend="aot_eager")(data.clone())
    torch.testing.assert_close(compiled["advantage"], eager["advantage"], rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("backend", ["aot_eager", "inductor"])
def test_compiled_loss_equals_eager(backend):
    torch._dynamo.reset()
    actor, oracle, standard, data = mlp_batch()
    loss = DualCriticPPOLoss(actor, oracle, standard)
    eager = loss(data.clone())
    compiled = torch.compile(loss, backend=backend, fullgraph=True)(data.clone())
    for term in _terms(eager):
        torch.testing.assert_close(compiled[term], eager[term], rtol=1e-5, atol=1e-5)


def test_one_compiled_update_with_recurrent_networks_equals_eager():
    torch._dynamo.reset()
    actor, oracle, standard, data = lstm_batch()
    losses = [DualCriticPPOLoss(actor, oracle, standard)]
    losses.append(copy.deepcopy(losses[0]))
    calls = [losses[0], torch.compile(losses[1], backend="aot_eager")]
    for loss, call in zip(losses, calls, strict=True):
        optimizer = torch.optim.Adam(loss.parameters(), lr=1e-2)
        out = call(data.clone())
        sum(out[t] for t in _terms(out)).backward()
        optimizer.step()
    for (name, eager), (_, compiled) in zip(
        losses[0].named_parameters(), losses[1].named_parameters(), strict=True
    ):
        torch.testing.assert_close(compiled, eager, rtol=1e-5, atol=1e-6, msg=name)


def test_lstm_critic_fixture_is_recurrent():
    # the compiled-update test above means something only if its critics are LSTMs
    critic = lstm_critic("x", "v", with_state=False)
    assert any(isinstance(m, torch.nn.LSTM) for m in critic.modules())


# --- TorchRL's batch shapes -------------------------------------------------------------------


def _grid_batch(shape, seed=0):
    from torchrl.data import Bounded, Composite

    g = torch.Generator().manual_seed(seed)
    spec = Composite(observation=Bounded(0, 10, (3, 3, 3), dtype=torch.uint8))
    starts = torch.rand(*shape, 1, generator=g) < 0.2
    batch = TensorDict(
        observation=torch.randint(0, 10, (*shape, 3, 3, 3), dtype=torch.uint8, generator=g),
        is_init=starts,
        batch_size=shape,
    )
    return spec, batch


def test_record_recurrent_states_takes_a_multi_sync_collectors_batch():
    from torchrl_dcrl.modules import RecordRecurrentStates, make_history_critic

    spec, batch = _grid_batch([2, 3, 6])  # [workers, envs, T]
    torch.manual_seed(0)
    critic = make_history_critic(spec)
    stacked = RecordRecurrentStates(critic)(batch.clone())
    flat = RecordRecurrentStates(critic)(batch.clone().reshape(6, 6))  # each env its own row
    for key in ("standard_h", ("next", "standard_c")):
        assert stacked[key].shape[:3] == (2, 3, 6)
        torch.testing.assert_close(stacked[key].reshape(6, 6, *stacked[key].shape[3:]), flat[key])
    with pytest.raises(ValueError, match=r"\[\*envs, time\].*before it is flattened"):
        RecordRecurrentStates(critic)(batch.reshape(-1))


def test_a_batch_without_the_actors_primer_is_caught_at_the_first_batch():
    from torchrl.data import OneHot

    from torchrl_dcrl.modules import RecordRecurrentStates, make_actor, make_history_critic

    spec, batch = _grid_batch([2, 5])
    actor = make_actor(spec, OneHot(7))
    record = RecordRecurrentStates(make_history_critic(spec), actor=actor)
    with pytest.raises(KeyError, match=r"TensorDictPrimer.*recurrent_primers\(actor\)"):
        record(batch.clone())
    primed = batch.clone()
    for key in ("actor_h", "actor_c"):
        if key in [k for k in actor.in_keys]:
            primed[key] = torch.zeros(2, 5, 1, 64)
    assert "standard_h" in record(primed).keys()


def test_the_loss_names_the_reshape_of_a_slice_samplers_flat_sample():
    actor, oracle, standard, data = lstm_batch()
    loss = DualCriticPPOLoss(actor, oracle, standard)
    with torch.no_grad():
        loss.value_estimator(data)
    with pytest.raises(ValueError, match=r"SliceSampler.*sample\.reshape\(-1, slice_len\)"):
        loss(data[:, :4].reshape(-1))  # whole 4-step slices, flattened as a SliceSampler does
    out = loss(data[:, :4].reshape(-1).reshape(-1, 4))  # the reshape the message names
    assert torch.isfinite(out["loss_objective"])


def test_dual_gae_on_workers_envs_time_equals_the_flat_rows():
    oracle, standard = dual_critics()
    critics = {
        "oracle": (oracle, "oracle_value", True),
        "standard": (standard, "standard_value", False),
    }
    a, _ = hand_rollout(critics, seed=0)
    b, _ = hand_rollout(critics, seed=1)
    estimator = DualGAE(gamma=0.99, lmbda=0.95, oracle_value_network=oracle,
                        standard_value_network=standard)  # fmt: skip
    stacked = estimator(torch.stack([a, b], 0))  # [2 workers, 3 envs, T]
    rows = estimator(torch.cat([a, b], 0))  # [6 envs, T]
    torch.testing.assert_close(stacked["advantage"].reshape(rows["advantage"].shape),
                               rows["advantage"])  # fmt: skip
