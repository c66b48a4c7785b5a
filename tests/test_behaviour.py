"""The training loop's behaviour, pinned: every logged scalar as tests/golden/behaviour.json has it.

The file was written by ``python tests/behaviour.py`` before the loop was split into modules
(issue 32), and DCRL's default layout's two cases were added on issue 42; a change that alters
any number of any update of these runs fails here. Exact on the CPU each case was recorded
on, to 1e-4 elsewhere (an explained variance by its ``1 - EV``; tests/behaviour.py says why).
"""

import json
import math

import pytest
from behaviour import GOLDEN, NAMES, case_cpu, cpu, run_named

GOLD = json.loads(GOLDEN.read_text())
#: relative tolerance on another CPU than the one a case was recorded on: the largest drift
#: seen, the golden file's AVX2 against AVX-512 over these runs, is 1.9e-5 (an explained variance's
#: ratio on the Oracle Guiding A2C run) and grows with the updates as the runs part
CROSS_CPU = 1e-4


def same(actual, expected, exact: bool, where: str) -> None:
    if isinstance(expected, dict):
        assert set(actual) == set(expected), f"{where}: keys {sorted(actual)} != {sorted(expected)}"
        for key in expected:
            same(actual[key], expected[key], exact, f"{where}/{key}")
    elif isinstance(expected, list):
        assert len(actual) == len(expected), f"{where}: {len(actual)} entries, {len(expected)}"
        for i, (a, e) in enumerate(zip(actual, expected, strict=True)):
            same(a, e, exact, f"{where}[{i}]")
    elif isinstance(expected, float) and math.isnan(expected):
        assert isinstance(actual, float) and math.isnan(actual), f"{where}: {actual} != nan"
    elif exact:
        assert actual == expected, f"{where}: {actual!r} != {expected!r}"
    elif "explained_variance" in where:
        # ``1 - var(y - v) / var(y)`` subtracts nearly equal numbers where the critic is good
        # (or bad) by a little, so another CPU's rounding moves it far more than the ratio:
        # compare the ratio
        assert 1 - actual == pytest.approx(1 - expected, rel=CROSS_CPU), where
    else:
        assert actual == pytest.approx(expected, rel=CROSS_CPU, abs=1e-7), where


@pytest.mark.parametrize("name", NAMES)
def test_every_logged_scalar_is_as_before(name, tmp_path):
    got = run_named(name, tmp_path)
    expected = GOLD["cases"][name]
    assert expected["scalars"], "the golden file holds no scalars"
    expected = {k: v for k, v in expected.items() if k != "cpu"}
    same(json.loads(json.dumps(got)), expected, exact=case_cpu(GOLD, name) == cpu(), where=name)
