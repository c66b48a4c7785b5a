"""DCRL in your own TorchRL agent: the library's networks, loss and estimator, your loop.

README's "Use in your own TorchRL agent" shows this file; a test runs it as written.

    python docs/examples/own_agent.py
"""

import torch
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, SamplerWithoutReplacement, TensorDictReplayBuffer

from torchrl_dcrl import DualCriticLoss
from torchrl_dcrl.envs import make_env
from torchrl_dcrl.modules import (
    RecordRecurrentStates,
    make_actor,
    make_history_critic,
    make_oracle_critic,
    observation_keys,
    recurrent_primers,
)

torch.manual_seed(0)
envs, steps, slice_len = 16, 128, 4  # a batch is [16 envs, 128 steps], cut into 4-step slices
env = make_env("MiniGrid-Empty-Random-5x5-v0", num_envs=envs, agent_view_size=3, seed=0)
keys = observation_keys(env)  # what the policy may read: the view and the heading, not "state"
actor = make_actor(env.observation_spec, env.action_spec, keys)  # pi(a | h), an LSTM
oracle_critic = make_oracle_critic(env.observation_spec, keys)  # V(h, s)
standard_critic = make_history_critic(env.observation_spec, keys)  # V(h)
env.append_transform(recurrent_primers(actor))  # the actor's LSTM state, zeroed at resets

loss = DualCriticLoss(actor, oracle_critic, standard_critic, beta=0.5, objective="ppo")
loss.make_value_estimator(gamma=0.99, lmbda=0.95)
record = RecordRecurrentStates(oracle_critic, standard_critic)  # the critics' LSTM states
optimizer = torch.optim.Adam(loss.parameters(), lr=1e-3)
collector = Collector(env, actor, frames_per_batch=envs * steps, total_frames=10 * envs * steps)
buffer = TensorDictReplayBuffer(  # minibatches of 64 whole slices, each once per epoch
    storage=LazyTensorStorage(envs * steps // slice_len),
    sampler=SamplerWithoutReplacement(),
    batch_size=64,
)

returns = []  # the mean return of the episodes that ended in each batch
for batch in collector:
    with torch.no_grad():
        loss.value_estimator(record(batch))  # advantage, both critics' targets, dual_beta
    buffer.empty()
    buffer.extend(batch.reshape(envs, -1, slice_len).reshape(-1, slice_len))
    for _epoch in range(4):
        for slices in buffer:  # [64 slices, 4 steps]: the LSTMs replay whole sequences
            out = loss(slices)
            optimizer.zero_grad()
            sum(v for k, v in out.items() if k.startswith("loss_")).backward()
            for network in (actor, oracle_critic, standard_critic):  # each clipped on its own
                torch.nn.utils.clip_grad_norm_(network.parameters(), max_norm=0.5)
            optimizer.step()
    collector.update_policy_weights_()
    done = batch["next", "done"]
    if done.any():
        returns.append(batch["next", "episode_reward"][done].mean().item())
        print(f"batch {len(returns)}: mean return {returns[-1]:.2f}")
collector.shutdown()
