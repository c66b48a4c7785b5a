"""README's examples run as written."""

import re
from pathlib import Path

README = Path(__file__).parents[1] / "README.md"
EXAMPLE = Path(__file__).parents[1] / "docs" / "examples" / "own_agent.py"


def _python_block(section: str) -> str:
    text = README.read_text()
    body = text[text.index(section) :]
    return re.search(r"```python\n(.*?)```", body, re.S).group(1)


def test_readme_agent_example_is_the_example_file_and_it_learns():
    code = EXAMPLE.read_text()
    body = code[code.index('"""', 3) + 4 :].lstrip("\n")  # the file after its docstring
    assert _python_block("## Use in your own TorchRL agent") == body
    namespace: dict = {}
    exec(compile(code, str(EXAMPLE), "exec"), namespace)
    # 10 batches x 4 epochs x 8 minibatches of 64 slices: one Adam step each
    steps = {int(s["step"]) for s in namespace["optimizer"].state.values()}
    assert steps == {10 * 4 * 8}
    out = namespace["out"]
    assert {"loss_objective", "loss_critic_oracle", "loss_critic_standard"} <= set(out.keys())
    # the slices are [64, 4]: whole sequences, and the ratio was computed on them
    assert namespace["slices"].batch_size == (64, 4)
    assert abs(float(out["kl_approx"])) < 0.05
    # the first batch is the untrained policy's (about 0.4 on this grid); it learns to ~0.9
    returns = namespace["returns"]
    assert len(returns) == 10 and returns[-1] > 0.85 and returns[-1] > returns[0] + 0.3
