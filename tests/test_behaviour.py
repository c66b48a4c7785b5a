"""The training loop's behaviour, pinned: every logged scalar as tests/golden/behaviour.json has it.

The file was written by ``python tests/behaviour.py`` before the loop was split into modules
(issue 32); a change that alters any number of any update of these runs fails here. Exact on
the CPU the file was written on, to 1e-5 elsewhere (tests/behaviour.py says why).
"""

import json
import math

import pytest
from behaviour import CASES, GOLDEN, cpu, run_case, run_resumed

GOLD = json.loads(GOLDEN.read_text())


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
    else:
        assert actual == pytest.approx(expected, rel=1e-5, abs=1e-7), f"{where}"


@pytest.mark.parametrize("name", [*CASES, "dcrl_ppo_resumed"])
def test_every_logged_scalar_is_as_before(name, tmp_path):
    if name == "dcrl_ppo_resumed":
        got = run_resumed(tmp_path)
    else:
        got = run_case(CASES[name], tmp_path)
    expected = GOLD["cases"][name]
    assert expected["scalars"], "the golden file holds no scalars"
    same(json.loads(json.dumps(got)), expected, exact=GOLD["cpu"] == cpu(), where=name)
