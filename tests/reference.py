"""Independent reference implementations, written from docs/algorithm.md with plain Python loops.

Nothing here calls torchrl_dcrl or TorchRL's GAE: these are what the package is checked against.
"""

from __future__ import annotations

import torch


def loop_gae(gamma, lmbda, value, next_value, reward, done, terminated):
    """GAE of one trajectory batch ``[B, T, 1]`` by a backward loop over python floats."""
    B, T, _ = reward.shape
    advantage = torch.zeros(B, T, 1, dtype=torch.float64)
    for b in range(B):
        running = 0.0
        for t in reversed(range(T)):
            bootstrap = 0.0 if bool(terminated[b, t, 0]) else float(next_value[b, t, 0])
            delta = float(reward[b, t, 0]) + gamma * bootstrap - float(value[b, t, 0])
            if bool(done[b, t, 0]):
                running = 0.0  # the trace is cut where a trajectory ends
            running = delta + gamma * lmbda * running
            advantage[b, t, 0] = running
    return advantage, advantage + value.double()


def loop_dual(gamma, lmbda, beta, v_orc, nv_orc, v_std, nv_std, reward, done, terminated, clip):
    """Dual advantage, per-step beta and both targets, step by step."""
    a_orc, g_orc = loop_gae(gamma, lmbda, v_orc, nv_orc, reward, done, terminated)
    a_std, g_std = loop_gae(gamma, lmbda, v_std, nv_std, reward, done, terminated)
    beta_t = torch.zeros_like(a_orc)
    a_dual = torch.zeros_like(a_orc)
    for idx in torch.cartesian_prod(*[torch.arange(n) for n in a_orc.shape]).tolist():
        idx = tuple(idx)
        b = beta if not clip or a_std[idx] > 0 else 0.0
        beta_t[idx] = b
        a_dual[idx] = (1 - b) * a_orc[idx] + b * a_std[idx]
    return {
        "advantage": a_dual,
        "oracle_advantage": a_orc,
        "standard_advantage": a_std,
        "oracle_value_target": g_orc,
        "standard_value_target": g_std,
        "beta": beta_t,
    }


def random_episode_flags(B, T, p_end=0.2, p_truncate=0.5, generator=None):
    """``done`` and ``terminated`` ``[B, T, 1]`` with terminations and truncations mixed in."""
    end = torch.rand(B, T, 1, generator=generator) < p_end
    truncated = end & (torch.rand(B, T, 1, generator=generator) < p_truncate)
    return end, end & ~truncated
