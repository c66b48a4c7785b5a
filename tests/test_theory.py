"""T1 and T2 of DCRL.md on the Tiger POMDP, where beliefs and values are exact.

``V(h, s)`` is computed by a recursion over (history, state) that never looks at the belief;
``V(h)`` by a recursion over histories through the exact Bayes belief
(``torchrl_dcrl.diagnostics.tiger``). That the two agree in expectation (T1) is therefore a real
check of both, and of the dual advantage built on them.
"""

from itertools import product

import pytest
import torch

from torchrl_dcrl.diagnostics.tiger import (
    ACTIONS,
    GAMMA,
    HORIZON,
    OBSERVATIONS,
    STATES,
    belief,
    histories,
    history_q,
    history_value,
    observation,
    oracle_value,
    reward,
    transition,
)
from torchrl_dcrl.objectives.functional import dual_generalized_advantage_estimate, dual_value


def spread(history, values):
    b = belief(history)
    mean = sum(p * v for p, v in zip(b, values, strict=True))
    return mean, sum(p * (v - mean) ** 2 for p, v in zip(b, values, strict=True))


def test_t1_oracle_value_is_unbiased_given_the_history():
    for history in histories(HORIZON - 1):
        steps = HORIZON - len(history)
        mean, _ = spread(history, [oracle_value(history, s, steps) for s in STATES])
        assert mean == pytest.approx(history_value(history, steps), rel=1e-12, abs=1e-9)


@pytest.mark.parametrize("beta", [0.2, 0.5, 0.8])
def test_t2_dual_value_variance_shrinks_by_one_minus_beta_squared(beta):
    informative = 0
    for history in histories(HORIZON - 1):
        steps = HORIZON - len(history)
        v_hs = torch.tensor([oracle_value(history, s, steps) for s in STATES], dtype=torch.float64)
        v_h = torch.full_like(v_hs, history_value(history, steps))
        mean_orc, var_orc = spread(history, v_hs.tolist())
        mean_dual, var_dual = spread(history, dual_value(v_hs, v_h, beta).tolist())
        assert mean_dual == pytest.approx(v_h[0].item(), abs=1e-9)  # T1 for V_dual
        assert var_dual == pytest.approx((1 - beta) ** 2 * var_orc, rel=1e-9, abs=1e-9)
        informative += var_orc > 1.0
    assert informative > 10, "the check must cover histories where the state matters"


@pytest.mark.parametrize("beta", [0.0, 0.5, 1.0])
def test_unclipped_dual_advantage_is_unbiased(beta):
    """E[A_dual | h, a] over (s, s', o) equals Q(h, a) - V(h): what T1 buys the policy gradient."""
    for history in histories(HORIZON - 2):
        steps = HORIZON - len(history)
        b = belief(history)
        for a in ACTIONS:
            rows = [
                (
                    b[s] * transition(s2, s, a) * observation(o, s2, a),
                    reward(s, a),
                    oracle_value(history, s, steps),
                    oracle_value(history + ((a, o),), s2, steps - 1),
                    history_value(history, steps),
                    history_value(history + ((a, o),), steps - 1),
                )
                for s, s2, o in product(STATES, STATES, OBSERVATIONS)
            ]
            p, r, v_orc, nv_orc, v_std, nv_std = (
                torch.tensor(col, dtype=torch.float64).view(-1, 1, 1)
                for col in zip(*rows, strict=True)
            )
            not_done = torch.zeros_like(r, dtype=torch.bool)
            out = dual_generalized_advantage_estimate(
                GAMMA, 0.95, beta, v_orc, nv_orc, v_std, nv_std, r, not_done, clip_beta=False
            )
            expected = history_q(history, a, steps) - history_value(history, steps)
            assert (p * out.advantage).sum().item() == pytest.approx(expected, abs=1e-9)
            assert (p * out.oracle_advantage).sum().item() == pytest.approx(expected, abs=1e-9)
