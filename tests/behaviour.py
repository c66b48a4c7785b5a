"""Every logged scalar of a few small training runs: the behaviour a refactor must keep.

``python tests/behaviour.py`` writes ``tests/golden/behaviour.json``: for each case of
:data:`CASES` (and a run stopped and resumed), every training scalar the loop logs at every
update (times and frames/s aside) and the summary's returns, with the CPU they were computed
on. ``python tests/behaviour.py NAME...`` records only the named cases, each with its own
CPU, and keeps the others as they were: a case added later does not rewrite the old ones.
``tests/test_behaviour.py`` runs the same cases and compares. Floating point differs between
CPUs (another vector unit sums in another order, and a few hundred updates later two runs of
one seed part: docs/results/fair_baselines.md), so the comparison is exact on the CPU a case
was recorded on and to 1e-4 elsewhere (``test_behaviour.CROSS_CPU``; an explained
variance, a difference of nearly equal numbers, by its ``1 - EV``).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import torch

from torchrl_dcrl.training import TrainConfig, a2c_defaults, ppo_defaults, train
from torchrl_dcrl.training.plotting import read_scalar
from torchrl_dcrl.training.summary import machine

GOLDEN = Path(__file__).parent / "golden" / "behaviour.json"
SMALL = {
    "env": "MiniGrid-Empty-Random-5x5-v0",
    "num_envs": 4,
    "hidden_size": 16,
    "eval_episodes": 3,
    "progress": False,
    "agent_view_size": 3,
    "seed": 3,
    "threads": 1,
    "trunks": "separate",  # the layout the golden file was written with (the paper's)
}
PPO = {**ppo_defaults(), **SMALL, "steps_per_env": 32, "sequence_length": 8,
       "minibatch_size": 64, "epochs": 2, "total_frames": 512}  # fmt: skip
A2C = {**a2c_defaults(), **SMALL, "total_frames": 512}
#: the two critics on one history trunk, ``V(h)``'s loss at half weight (issue 42)
HALVED = {"algo": "dcrl", "trunks": "critics", "standard_critic_weight": 0.5}
#: case -> config: the paper's method and its baselines under both objectives
CASES = {
    "dcrl_ppo": {**PPO, "algo": "dcrl"},
    "dcrl_a2c": {**A2C, "algo": "dcrl"},
    "uaac_ppo": {**PPO, "algo": "uaac"},
    "oracle_guiding_a2c": {**A2C, "algo": "oracle_guiding"},
    "dcrl_adaptive_ppo": {**PPO, "algo": "dcrl", "beta_schedule": "adaptive"},
    # DCRL's default layout (config.DEFAULT_LAYOUTS), named rather than ``auto`` so that a
    # change of the default does not move what these cases pin
    "dcrl_critics_halved_ppo": {**PPO, **HALVED},
    "dcrl_critics_halved_a2c": {**A2C, **HALVED},
}
#: scalars that measure the machine, not the run
UNTIMED = ("fps",)


#: what decides the floating-point results (the golden file records it)
cpu = machine


def scalars(log_dir: Path) -> dict[str, list[list[float]]]:
    """Every training scalar of a run: ``{name: [[frames, value], ...]}``."""
    root = log_dir / "metrics" / "scalars"
    out = {}
    for path in sorted((root / "train").glob("*.csv")):
        if path.stem in UNTIMED:
            continue
        steps, values = read_scalar(root, f"train/{path.stem}")
        out[path.stem] = [[s, v] for s, v in zip(steps, values, strict=True)]
    return out


def outcome(summary: dict) -> dict[str, float]:
    """The summary's numbers that the training and the evaluation decide."""
    keys = ("frames", "updates", "train_return", "train_length", "eval_return",
            "eval_success_rate", "eval_length")  # fmt: skip
    return {k: summary[k] for k in keys}


def run_case(config: dict, log_dir: Path) -> dict:
    """Train one case and return what the golden file holds of it."""
    summary = train(TrainConfig(**config, log_dir=str(log_dir)).validate())
    return {"scalars": scalars(log_dir), "summary": outcome(summary)}


def run_resumed(log_dir: Path) -> dict:
    """DCRL PPO stopped after 2 of its 4 updates, then resumed to the end."""
    config = {**CASES["dcrl_ppo"], "checkpoint_every": 1}
    train(TrainConfig(**{**config, "total_frames": 256}, log_dir=str(log_dir)).validate())
    resumed = TrainConfig(**config, log_dir=str(log_dir), resume=str(log_dir))
    resumed.given = frozenset({"total_frames"})  # as the flag --total-frames would
    summary = train(resumed.validate())
    return {"scalars": scalars(log_dir), "summary": outcome(summary)}


#: every case of the golden file: the configs of :data:`CASES`, then the resumed run
NAMES = (*CASES, "dcrl_ppo_resumed")


def run_named(name: str, log_dir: Path) -> dict:
    """Train the case ``name`` of :data:`NAMES` under ``log_dir``; what the golden file holds."""
    return run_resumed(log_dir) if name == "dcrl_ppo_resumed" else run_case(CASES[name], log_dir)


def record_all(root: Path) -> dict:
    """Every case, and the resumed run, under ``root``."""
    return {name: run_named(name, root / name) for name in NAMES}


def case_cpu(golden: dict, name: str) -> str:
    """The CPU a case of the golden file was computed on (its own, else the file's)."""
    return golden["cases"][name].get("cpu", golden["cpu"])


def main(names: list[str]) -> None:
    import tempfile

    torch.set_num_threads(1)
    names = list(dict.fromkeys(names))  # a name given twice is recorded once
    unknown = sorted(set(names) - set(NAMES))
    if unknown:
        raise SystemExit(f"no case named {unknown}; the cases: {list(NAMES)}")
    if names and not GOLDEN.is_file():
        raise SystemExit(f"no {GOLDEN} to add cases to: run python tests/behaviour.py first")
    with tempfile.TemporaryDirectory() as tmp:
        if not names:
            golden = {"cpu": cpu(), "cases": record_all(Path(tmp))}
        else:
            golden = json.loads(GOLDEN.read_text())
            for name in names:
                golden["cases"][name] = {**run_named(name, Path(tmp) / name), "cpu": cpu()}
    GOLDEN.parent.mkdir(exist_ok=True)
    GOLDEN.write_text(json.dumps(golden, indent=1) + "\n")
    print(f"wrote {GOLDEN} ({cpu()}): {', '.join(names or golden['cases'])}", file=sys.stderr)


if __name__ == "__main__":
    main(sys.argv[1:])
