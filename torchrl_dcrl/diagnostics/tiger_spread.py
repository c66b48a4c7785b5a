"""``Var_{s|h}[V(h, s)]`` of a policy on the trainable Tiger env, computed exactly.

On :class:`~torchrl_dcrl.envs.tiger.TigerEnv` a history is the sequence of sides heard (every
step before the last is a listen), so a policy is a table ``history -> pi(. | h)`` over at most
``2^max_steps - 1`` histories. For such a table, :func:`exact_spread` computes ``V(h, s)`` (the
policy's value given the history and the tiger's side) by recursion over histories, the exact
belief ``b(h)``, and the spread DCRL's T2 is about, ``Var_{s|h}[V(h, s)] = b (1 - b) (V(h, L)
- V(h, R))^2``, averaged over the steps the policy visits. :func:`actor_table` reads the table
off a trained actor, one LSTM step per level of the history tree.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np
import torch

from torchrl_dcrl.envs.tiger import LISTEN, LISTEN_COST, NOTHING, REWARD, belief

__all__ = ["TigerSpread", "actor_table", "exact_spread"]

History = tuple[int, ...]


@dataclass
class TigerSpread:
    """What :func:`exact_spread` finds for one policy.

    Attributes:
        spread: ``E[Var_{s|h} V(h, s)]`` over the steps the policy visits (each step weighted
            by the probability that the policy reaches its history).
        value: the policy's expected discounted return from the start, ``E_s V((), s)``.
        steps: the expected number of steps of an episode.
        start: ``(V((), left), V((), right))``, the value at the start given the tiger's side.
    """

    spread: float
    value: float
    steps: float
    start: tuple[float, float]


def exact_spread(
    table: dict[History, np.ndarray], accuracy: float, max_steps: int, gamma: float
) -> TigerSpread:
    """``Var_{s|h}[V(h, s)]`` of the policy ``table``, exactly.

    ``table`` maps each history to its ``[listen, open left, open right]`` probabilities.

    Examples:
        >>> opens_left = {(): np.array([0.0, 1.0, 0.0])}  # open the left door at once
        >>> s = exact_spread(opens_left, 0.85, 8, 0.99)
        >>> s.spread, s.value, s.steps, s.start  # -1 or +1 as the tiger is left or right
        (1.0, 0.0, 1.0, (-1.0, 1.0))
    """

    def p_heard(o: int, s: int) -> float:  # s: 0 left, 1 right; o: the side heard
        return accuracy if o == s else 1 - accuracy

    @cache  # every history's value is read by its parent and by the spread loop
    def value(h: History, s: int) -> float:
        pi = table[h]
        opened = pi[1] * (-REWARD if s == 0 else REWARD) + pi[2] * (REWARD if s == 0 else -REWARD)
        listen = -LISTEN_COST
        if len(h) + 1 < max_steps and pi[LISTEN] > 0:
            listen += gamma * sum(p_heard(o, s) * value((*h, o), s) for o in (0, 1))
        return float(opened + pi[LISTEN] * listen)

    weighted, reach_sum = 0.0, 0.0
    frontier: list[tuple[History, np.ndarray]] = [((), np.array([0.5, 0.5]))]  # P(h, s)
    while frontier:
        h, joint = frontier.pop()
        reach = float(joint.sum())
        if reach == 0.0:
            continue
        b = belief(accuracy, h.count(0), h.count(1))
        spread = b * (1 - b) * (value(h, 0) - value(h, 1)) ** 2
        weighted += reach * spread
        reach_sum += reach
        pi = table[h]
        if len(h) + 1 < max_steps and pi[LISTEN] > 0:
            for o in (0, 1):
                child = joint * pi[LISTEN] * np.array([p_heard(o, 0), p_heard(o, 1)])
                frontier.append(((*h, o), child))
    start = (value((), 0), value((), 1))
    return TigerSpread(weighted / reach_sum, 0.5 * sum(start), reach_sum, start)


def actor_table(step: torch.nn.Module, max_steps: int) -> dict[History, np.ndarray]:
    """``history -> pi(. | h)`` of a trained Tiger actor, given as its ``ActorStep``.

    The start observes "nothing heard"; each listen then observes the side heard. Evaluated
    level by level: the histories of length ``k`` in one batch, each from its parent's LSTM
    state.
    """
    hidden = torch.zeros(1, *step.hidden_shape)
    obs = torch.zeros(1, 3)
    obs[0, NOTHING] = 1.0
    with torch.no_grad():
        logits, _, h, c = step(obs, hidden, hidden, torch.ones(1, dtype=torch.bool))
        table = {(): torch.softmax(logits[0], -1).double().numpy()}
        level: list[History] = [()]
        for _ in range(1, max_steps):
            children = [(*p, o) for p in level for o in (0, 1)]
            obs = torch.nn.functional.one_hot(torch.tensor([c_[-1] for c_ in children]), 3)
            h, c = h.repeat_interleave(2, 0), c.repeat_interleave(2, 0)
            logits, _, h, c = step(obs.float(), h, c, torch.zeros(len(children), dtype=torch.bool))
            probs = torch.softmax(logits, -1).double().numpy()
            table.update(zip(children, probs, strict=True))
            level = children
    return table
