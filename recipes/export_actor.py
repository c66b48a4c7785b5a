"""Export a trained run's actor alone (no critic, no state) as a torch.export program.

    python recipes/export_actor.py runs/ppo_dcrl --out actor.pt2

Then, anywhere with torch (TorchRL is not needed to run it):

    from torchrl_dcrl.deploy import load_actor
    policy = load_actor("actor.pt2")
    action = policy.act(observation=obs, direction=direction)   # greedy, [B]

A continuous-control run's export reads the env's raw observations: it standardizes them with
the run's statistics itself.

The script checks the export: both actors play the same envs (without the state) for
``--check-steps`` steps, and the exported one must choose the training actor's actions.
"""

import sys
from pathlib import Path

import torch
from torchrl.envs import ExplorationType, set_exploration_type

from torchrl_dcrl.deploy import export_actor, load_actor
from torchrl_dcrl.envs.control import ControlStatistics
from torchrl_dcrl.training import CheckpointError
from torchrl_dcrl.training.cli import OneLineParser
from torchrl_dcrl.training.evaluation import deployment_env, load_trained_actor, run_env_kwargs


def main(argv=None) -> int:
    parser = OneLineParser(prog="export_actor.py", description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", help="log dir of a run (holds checkpoint.pt)")
    parser.add_argument("--out", default="", help="output file (default: <run_dir>/actor.pt2)")
    parser.add_argument("--check-steps", type=int, default=100)
    args = parser.parse_args(argv)
    try:
        actor, config, state = load_trained_actor(args.run_dir)
    except (CheckpointError, ValueError, KeyError) as err:
        print(f"export_actor.py: error: {err}", file=sys.stderr)
        return 2
    kwargs = run_env_kwargs(config, state)
    env = deployment_env(actor, config.env, num_envs=4, seed=config.seed, **kwargs)
    # a continuous-control run's envs standardize "observation": the export does it itself
    stats = kwargs.get("statistics")
    norm = ControlStatistics.from_dict(stats) if stats is not None else None
    normalization = {"observation": (norm.observation_loc, norm.observation_scale)} if norm else {}
    out = Path(args.out or Path(args.run_dir) / "actor.pt2")
    example = env.reset()
    if norm:
        example["observation"] = raw(example["observation"], norm)
    export_actor(actor, out, example, normalization)
    deployed = load_actor(out)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        rollout = env.rollout(args.check_steps, actor, break_when_any_done=False)
    for t in range(rollout.shape[1]):
        step = rollout[:, t].select(*deployed.observation_keys, "is_init").clone()
        if norm:
            step["observation"] = raw(step["observation"], norm)
        mine, theirs = deployed(step)["action"], rollout[:, t]["action"]
        same = (
            torch.allclose(mine, theirs, atol=1e-5)
            if deployed.continuous
            else torch.equal(mine, theirs.long())
        )
        if not same:
            print(f"export_actor.py: error: the export differs at step {t}", file=sys.stderr)
            return 1
    print(
        f"exported the {config.algo} actor of {args.run_dir} to {out} "
        f"({out.stat().st_size / 1024:.0f} KiB); it matches the training actor on "
        f"{args.check_steps} steps of 4 envs without the state"
        + (" (fed the raw observations, which it standardizes itself)" if norm else "")
    )
    return 0


def raw(observation: torch.Tensor, norm: ControlStatistics) -> torch.Tensor:
    """The env's observation before its ``ObservationNorm``: what a deployed actor reads."""
    return observation * norm.observation_scale + norm.observation_loc


if __name__ == "__main__":
    sys.exit(main())
