"""README's examples run as written."""

import re
from pathlib import Path

README = Path(__file__).parents[1] / "README.md"


def _python_block(section: str) -> str:
    text = README.read_text()
    body = text[text.index(section) :]
    return re.search(r"```python\n(.*?)```", body, re.S).group(1)


def test_readme_agent_example_runs_and_takes_every_optimizer_step():
    namespace: dict = {}
    exec(compile(_python_block("## Use in your own TorchRL agent"), "README.md", "exec"), namespace)
    # 4 batches x 4 epochs x 8 minibatches of 64 slices: one Adam step each
    steps = {int(s["step"]) for s in namespace["optimizer"].state.values()}
    assert steps == {4 * 4 * 8}
    out = namespace["out"]
    assert {"loss_objective", "loss_critic_oracle", "loss_critic_standard"} <= set(out.keys())
    # the slices are [64, 4]: whole sequences, and the ratio was computed on them
    assert namespace["slices"].batch_size == (64, 4)
    assert abs(float(out["kl_approx"])) < 0.05
