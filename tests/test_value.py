import pytest
import torch
from conftest import hand_rollout, lstm_critic, mlp_critic
from reference import loop_dual, loop_gae
from torchrl.modules import set_recurrent_mode
from torchrl.objectives.value import GAE

from torchrl_dcrl import DualGAE


def dual_critics():
    torch.manual_seed(0)
    oracle = lstm_critic("oracle", "oracle_value", with_state=True)
    standard = lstm_critic("standard", "standard_value", with_state=False)
    return oracle, standard


def precomputed_batch(seed=0):
    oracle, standard = dual_critics()
    data, expected = hand_rollout(
        {"oracle": (oracle, "oracle_value", True), "standard": (standard, "standard_value", False)},
        seed=seed,
    )
    for key, (value, next_value) in expected.items():
        data[key], data["next", key] = value, next_value
    return data


def reference_for(data, gamma, lmbda, beta, clip):
    nxt = data["next"]
    return loop_dual(
        gamma,
        lmbda,
        beta,
        data["oracle_value"],
        nxt["oracle_value"],
        data["standard_value"],
        nxt["standard_value"],
        nxt["reward"],
        nxt["done"],
        nxt["terminated"],
        clip,
    )


@pytest.mark.parametrize("clip_beta", [True, False])
def test_precomputed_values_give_the_reference_dual_advantage(clip_beta):
    data = precomputed_batch()
    DualGAE(gamma=0.9, lmbda=0.8, beta=0.5, clip_beta=clip_beta)(data)
    ref = reference_for(data, 0.9, 0.8, 0.5, clip_beta)
    for key, ref_key in [
        ("advantage", "advantage"),
        ("oracle_advantage", "oracle_advantage"),
        ("standard_advantage", "standard_advantage"),
        ("oracle_value_target", "oracle_value_target"),
        ("standard_value_target", "standard_value_target"),
        ("dual_beta", "beta"),
    ]:
        torch.testing.assert_close(data[key].double(), ref[ref_key], atol=1e-5, rtol=1e-5)


def test_lstm_critics_with_episode_starts_inside_the_sequence():
    oracle, standard = dual_critics()
    data, expected = hand_rollout(
        {"oracle": (oracle, "oracle_value", True), "standard": (standard, "standard_value", False)}
    )
    estimator = DualGAE(
        gamma=0.99,
        lmbda=0.95,
        beta=0.5,
        oracle_value_network=oracle,
        standard_value_network=standard,
    )
    estimator(data)
    for key, (value, next_value) in expected.items():
        # values from the stored memory equal the hand loop's, truncated steps included
        torch.testing.assert_close(data[key], value, atol=1e-6, rtol=1e-5)
        torch.testing.assert_close(data["next", key], next_value, atol=1e-6, rtol=1e-5)
    ref = reference_for(data, 0.99, 0.95, 0.5, True)
    torch.testing.assert_close(data["advantage"].double(), ref["advantage"], atol=1e-5, rtol=1e-5)


def test_estimator_values_equal_recurrent_mode_values():
    # what the loss trains on (one recurrent pass) is what the estimator bootstraps from
    oracle, standard = dual_critics()
    data, _ = hand_rollout({"standard": (standard, "standard_value", False)}, seed=4)
    DualGAE(gamma=0.99, lmbda=0.95, standard_value_network=standard)(data)
    with torch.no_grad(), set_recurrent_mode(True):
        sequence = standard(data.select(*standard.in_keys))["standard_value"]
    torch.testing.assert_close(sequence, data["standard_value"], atol=1e-6, rtol=1e-5)


def test_standard_critic_only_equals_torchrl_gae():
    _, standard = dual_critics()
    data, _ = hand_rollout({"standard": (standard, "standard_value", False)}, seed=2)
    ours = DualGAE(gamma=0.99, lmbda=0.95, standard_value_network=standard)(data.clone())
    torchrl_gae = GAE.for_recurrent(
        gamma=0.99, lmbda=0.95, value_network=standard, average_gae=False
    )
    torchrl_gae.set_keys(value="standard_value")
    with set_recurrent_mode(True):  # TorchRL's two-call path, in one recurrent pass each
        theirs = torchrl_gae(data.clone())
    torch.testing.assert_close(ours["advantage"], theirs["advantage"], atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(
        ours["standard_value_target"], theirs["value_target"], atol=1e-5, rtol=1e-5
    )
    assert (ours["dual_beta"] == 1).all()
    assert "oracle_advantage" not in ours.keys()


def test_oracle_critic_only_is_its_plain_gae():
    data = precomputed_batch(seed=3)
    del data["standard_value"], data["next", "standard_value"]
    DualGAE(gamma=0.9, lmbda=1.0, critics=["oracle"])(data)
    nxt = data["next"]
    expected, _ = loop_gae(
        0.9,
        1.0,
        data["oracle_value"],
        nxt["oracle_value"],
        nxt["reward"],
        nxt["done"],
        nxt["terminated"],
    )
    torch.testing.assert_close(data["advantage"].double(), expected, atol=1e-5, rtol=1e-5)
    assert (data["dual_beta"] == 0).all()


def test_set_keys_renames_inputs_and_outputs():
    data = precomputed_batch()
    renamed = data.clone()
    renamed.rename_key_("oracle_value", "v_hs")
    renamed.rename_key_(("next", "oracle_value"), ("next", "v_hs"))
    renamed.rename_key_(("next", "reward"), ("next", "r"))
    estimator = DualGAE(gamma=0.9, lmbda=0.9, beta=0.5)
    estimator.set_keys(
        oracle_value="v_hs",
        reward="r",
        advantage="a_dual",
        dual_beta="b",
        standard_value_target=("targets", "std"),
    )
    estimator(renamed)
    DualGAE(gamma=0.9, lmbda=0.9, beta=0.5)(data)
    torch.testing.assert_close(renamed["a_dual"], data["advantage"])
    torch.testing.assert_close(renamed["b"], data["dual_beta"])
    torch.testing.assert_close(renamed["targets", "std"], data["standard_value_target"])
    assert "advantage" not in renamed.keys()


def test_missing_state_is_named():
    oracle, standard = dual_critics()
    data, _ = hand_rollout({"oracle": (oracle, "oracle_value", True)})
    del data["next", "state"]
    estimator = DualGAE(gamma=0.9, lmbda=0.9, oracle_value_network=oracle)
    with pytest.raises(KeyError, match="state"):
        estimator(data)


def test_missing_recurrent_state_is_named():
    _, standard = dual_critics()
    data, _ = hand_rollout({"standard": (standard, "standard_value", False)})
    del data["h_standard"]
    with pytest.raises(KeyError, match="h_standard"):
        DualGAE(gamma=0.9, lmbda=0.9, standard_value_network=standard)(data)


def test_missing_precomputed_next_value_is_named():
    data = precomputed_batch()
    del data["next", "standard_value"]
    with pytest.raises(KeyError, match="standard_value"):
        DualGAE(gamma=0.9, lmbda=0.9)(data)


def test_nan_reward_and_bad_shapes_are_named():
    data = precomputed_batch()
    data["next", "reward"][0, 2] = float("nan")
    with pytest.raises(ValueError, match="reward"):
        DualGAE(gamma=0.9, lmbda=0.9)(data)
    data = precomputed_batch()
    data["next", "standard_value"] = data["next", "standard_value"].expand(3, 12, 2).clone()
    with pytest.raises(ValueError, match="next_standard_value"):
        DualGAE(gamma=0.9, lmbda=0.9)(data)


@pytest.mark.parametrize("name", ["gamma", "lmbda", "beta"])
def test_out_of_range_hyperparameters_are_named(name):
    kwargs = {"gamma": 0.9, "lmbda": 0.9, "beta": 0.5, name: 1.01}
    with pytest.raises(ValueError, match=name):
        DualGAE(**kwargs)
    if name == "beta":
        estimator = DualGAE(gamma=0.9, lmbda=0.9)
        with pytest.raises(ValueError, match="beta"):
            estimator.set_beta(-0.5)


def test_bad_critics_argument():
    with pytest.raises(ValueError, match="critics"):
        DualGAE(gamma=0.9, lmbda=0.9, critics=["value"])
    with pytest.raises(ValueError, match="oracle_value_network"):
        DualGAE(
            gamma=0.9,
            lmbda=0.9,
            oracle_value_network=mlp_critic("oracle_value", True),
            critics=["standard"],
        )


@pytest.mark.parametrize("clip_beta", [True, False])
def test_the_estimator_and_the_functional_estimate_are_the_same_numbers(clip_beta):
    from torchrl_dcrl.objectives.functional import dual_generalized_advantage_estimate

    data = precomputed_batch(seed=3)
    nxt = data["next"]
    out = dual_generalized_advantage_estimate(
        0.9, 0.8, 0.3, data["oracle_value"], nxt["oracle_value"], data["standard_value"],
        nxt["standard_value"], nxt["reward"], nxt["done"], nxt["terminated"], clip_beta=clip_beta,
    )  # fmt: skip
    DualGAE(gamma=0.9, lmbda=0.8, beta=0.3, clip_beta=clip_beta)(data)
    assert torch.equal(data["advantage"], out.advantage)  # one mix, computed one way
    assert torch.equal(data["dual_beta"], out.beta)
