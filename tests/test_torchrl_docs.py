"""docs/torchrl.md's three recipes run as written (a TorchRL user copies them)."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

DOC = Path(__file__).parents[1] / "docs" / "torchrl.md"


def recipe(title: str) -> str:
    text = DOC.read_text()
    body = text[text.index(f"## {title}") :]
    return re.search(r"```python\n(.*?)```", body, re.S).group(1)


def run(code: str, tmp_path: Path) -> str:
    script = tmp_path / "recipe.py"
    script.write_text(code)
    done = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=600, cwd=tmp_path
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout


def test_recipe_the_loss_in_your_own_loop(tmp_path):
    out = run(recipe("Recipe 1"), tmp_path)
    assert "['loss_critic', 'loss_entropy', 'loss_objective']" in out


def test_recipe_dual_gae_ahead_of_a_torchrl_loss(tmp_path):
    critic, oracle = map(float, run(recipe("Recipe 2"), tmp_path).split())
    assert critic > 0 and oracle > 0


@pytest.mark.xdist_group("ray")  # processes of its own: kept off the other worker's back
def test_recipe_a_multi_process_collector_and_a_slice_sampler(tmp_path):
    out = run(recipe("Recipe 3"), tmp_path)
    assert "torch.Size([2, 4, 16]) torch.Size([8, 4])" in out
