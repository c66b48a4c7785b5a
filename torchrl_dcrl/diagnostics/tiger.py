"""The Tiger POMDP with exact beliefs and values, for checks of T1 and T2 (DCRL.md).

Two doors, a tiger behind one; listening costs 1 and hears the tiger's side with probability
0.85; opening the tiger's door costs 100, the other pays 10, and opening resets the tiger
uniformly. A fixed history-dependent stochastic policy (:func:`policy`) is evaluated exactly:

* ``oracle_value(h, s, steps)``: ``V(h, s)``, by a recursion over (history, state) that never
  looks at the belief;
* ``history_value(h, steps)``: ``V(h)``, by a recursion over histories through the exact Bayes
  belief (:func:`belief`).

Their agreement in expectation over ``s | h`` (T1) is therefore a real check of both.
Histories are tuples of ``(action, observation)`` pairs; ``steps`` is the remaining horizon.
"""

from functools import cache
from itertools import product
from math import exp

__all__ = [
    "ACTIONS",
    "GAMMA",
    "HORIZON",
    "OBSERVATIONS",
    "STATES",
    "belief",
    "histories",
    "history_q",
    "history_value",
    "oracle_value",
    "observation",
    "policy",
    "reward",
    "transition",
]

GAMMA, HORIZON = 0.9, 3
LISTEN, OPEN_LEFT, OPEN_RIGHT = 0, 1, 2
STATES, ACTIONS, OBSERVATIONS = (0, 1), (0, 1, 2), (0, 1)  # state 0: tiger behind the left door


def reward(s, a):
    """Reward of action ``a`` in state ``s``."""
    if a == LISTEN:
        return -1.0
    tiger_door = OPEN_LEFT if s == 0 else OPEN_RIGHT
    return -100.0 if a == tiger_door else 10.0


def transition(s_next, s, a):
    """``P(s_next | s, a)``: listening keeps the tiger, opening resets it uniformly."""
    return float(s_next == s) if a == LISTEN else 0.5


def observation(o, s_next, a):
    """``P(o | s_next, a)``: listening hears the tiger's side with probability 0.85."""
    if a != LISTEN:
        return 0.5
    return 0.85 if o == s_next else 0.15


def policy(a, history):
    """A history-dependent stochastic policy: open the door away from the heard tiger."""
    evidence = sum(1 if o == 0 else -1 for (act, o) in history if act == LISTEN)
    logits = [1.0, -1.0 - 0.8 * evidence, -1.0 + 0.8 * evidence]
    z = sum(exp(x) for x in logits)
    return exp(logits[a]) / z


@cache
def belief(history):
    """The exact Bayes belief ``(P(s=0 | h), P(s=1 | h))``, from the uniform prior."""
    b = [0.5, 0.5]
    for a, o in history:
        b = [
            observation(o, s2, a) * sum(transition(s2, s, a) * b[s] for s in STATES)
            for s2 in STATES
        ]
        z = sum(b)
        b = [x / z for x in b]
    return tuple(b)


@cache
def oracle_value(history, s, steps):
    """V(h, s), by recursion over (history, state) only."""
    if steps == 0:
        return 0.0
    total = 0.0
    for a in ACTIONS:
        future = sum(
            transition(s2, s, a)
            * observation(o, s2, a)
            * oracle_value(history + ((a, o),), s2, steps - 1)
            for s2, o in product(STATES, OBSERVATIONS)
        )
        total += policy(a, history) * (reward(s, a) + GAMMA * future)
    return total


def observation_probability(o, history, a):
    """``P(o | h, a)`` under the belief."""
    b = belief(history)
    return sum(
        b[s] * transition(s2, s, a) * observation(o, s2, a) for s, s2 in product(STATES, STATES)
    )


@cache
def history_q(history, a, steps):
    """Q(h, a), through the belief."""
    b = belief(history)
    future = sum(
        observation_probability(o, history, a) * history_value(history + ((a, o),), steps - 1)
        for o in OBSERVATIONS
    )
    return sum(b[s] * reward(s, a) for s in STATES) + GAMMA * future


@cache
def history_value(history, steps):
    """V(h), by recursion over histories through the belief."""
    if steps == 0:
        return 0.0
    return sum(policy(a, history) * history_q(history, a, steps) for a in ACTIONS)


def histories(max_len):
    """Every history of at most ``max_len`` (action, observation) pairs."""
    out = [()]
    for n in range(1, max_len + 1):
        out += [tuple(pairs) for pairs in product(product(ACTIONS, OBSERVATIONS), repeat=n)]
    return out
