"""Train DCRL with recurrent PPO on MiniGrid: the project's main job.

Placeholder: the training recipe lands with issue 4 (recipes), on top of the environments and
networks of issue 3. Until then this script checks the installation by running the DCRL core
(DualGAE + DualCriticLoss) on one synthetic batch, and says so.
"""

import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.modules import OneHotCategorical, ProbabilisticActor

from torchrl_dcrl import DualCriticLoss


def main() -> None:
    print("recipes/ppo_dcrl.py: the PPO training recipe is not implemented yet (issue 4).")
    print("Checking the DCRL core on one synthetic batch instead:")
    torch.manual_seed(0)
    B, T, obs, state, actions = 16, 128, 8, 12, 3
    actor = ProbabilisticActor(
        TensorDictModule(nn.Linear(obs, actions), ["observation"], ["logits"]),
        in_keys=["logits"],
        distribution_class=OneHotCategorical,
        return_log_prob=True,
    )
    oracle = TensorDictModule(nn.Linear(obs + state, 1), ["oracle_in"], ["oracle_value"])
    standard = TensorDictModule(nn.Linear(obs, 1), ["observation"], ["standard_value"])
    done = torch.rand(B, T, 1) < 0.05
    data = TensorDict(
        {
            "observation": torch.randn(B, T, obs),
            "oracle_in": torch.randn(B, T, obs + state),
            "next": {
                "observation": torch.randn(B, T, obs),
                "oracle_in": torch.randn(B, T, obs + state),
                "reward": torch.randn(B, T, 1),
                "done": done,
                "terminated": done,
            },
        },
        [B, T],
    )
    with torch.no_grad():
        data = actor(data)
    loss = DualCriticLoss(actor, oracle, standard, beta=0.5)
    out = loss(data)
    sum(v for k, v in out.items() if k.startswith("loss_")).backward()
    for key, value in sorted(out.items()):
        print(f"  {key:28s} {value.item(): .4f}")


if __name__ == "__main__":
    main()
