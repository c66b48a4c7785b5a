"""Evaluate a trained run without the privileged state.

    python recipes/evaluate.py runs/ppo_dcrl --episodes 100 [--deterministic] [--gif ep.gif]

Loads the run's checkpoint, plays ``--episodes`` episodes on envs that hold no ``state`` (so a
policy that read it would fail), and prints the mean and std of the return, the success rate
and how often the policy took each action. ``--gif`` also saves one episode as an animated GIF
(MiniGrid: the full grid with the agent's view highlighted; MiniWorld: the agent's first-person
view).
"""

import sys
from pathlib import Path

import torch

from torchrl_dcrl.envs import simulator_of
from torchrl_dcrl.envs.factory import MINIGRID_PREFIXES
from torchrl_dcrl.training import CheckpointError, evaluate
from torchrl_dcrl.training.cli import OneLineParser
from torchrl_dcrl.training.evaluation import (
    deployment_env,
    load_trained_actor,
    run_env_kwargs,
    success_text,
)


def _frame(env, config):
    sim = simulator_of(env.base_env).envs[0].unwrapped
    if config.env.startswith(MINIGRID_PREFIXES):
        return sim.get_frame(highlight=True, tile_size=24)
    if config.env.startswith("MiniWorld-"):
        return sim.render_obs()
    raise ValueError(f"--gif: no images to draw for {config.env}")


def action_text(freq: list[float], env_id: str) -> str:
    """``"left 49%, right 51%, forward 0%"``: MiniGrid's actions by name, others by index."""
    names = [str(i) for i in range(len(freq))]
    if env_id.startswith(MINIGRID_PREFIXES):
        from minigrid.core.actions import Actions

        names = [Actions(i).name for i in range(len(freq))]
    return ", ".join(f"{name} {f:.0%}" for name, f in zip(names, freq, strict=True))


@torch.no_grad()
def save_gif(actor, config, state, path: str, seed: int, max_steps: int = 500) -> int:
    from PIL import Image

    env = deployment_env(actor, config.env, num_envs=1, seed=seed, **run_env_kwargs(config, state))
    td = env.reset()
    frames = [_frame(env, config)]
    for _ in range(max_steps):
        td = env.step(actor(td))
        frames.append(_frame(env, config))
        if td["next", "done"].any():
            break
        td = td["next"]
    images = [Image.fromarray(f) for f in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=150, loop=0)
    return len(frames)


def main(argv=None) -> int:
    parser = OneLineParser(prog="evaluate.py", description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", help="log dir of a run (holds checkpoint.pt)")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--deterministic", action="store_true", help="act with the mode")
    parser.add_argument("--seed", type=int, default=12345)
    parser.add_argument("--num-envs", type=int, default=16)
    parser.add_argument("--gif", default="", help="save one episode to this GIF file")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    try:
        actor, config, state = load_trained_actor(args.run_dir)
    except (CheckpointError, ValueError, KeyError) as err:
        print(f"evaluate.py: error: {err}", file=sys.stderr)
        return 2
    results = evaluate(
        actor,
        config.env,
        episodes=args.episodes,
        num_envs=args.num_envs,
        seed=args.seed,
        deterministic=args.deterministic,
        **run_env_kwargs(config, state),
    )
    print(
        f"{config.algo} on {config.env} after {state['frames']} frames, "
        f"{results['episodes']} episodes without the state: return "
        f"{results['eval_return']:.3f} +- {results['eval_return_std']:.3f}, "
        f"{success_text(results['eval_success_rate'])}, length {results['eval_length']:.1f}"
    )
    if "eval_action_freq" in results:
        print("actions taken: " + action_text(results["eval_action_freq"], config.env))
    if args.gif:
        try:
            n = save_gif(actor, config, state, args.gif, args.seed)
        except ValueError as err:
            print(f"evaluate.py: error: {err}", file=sys.stderr)
            return 2
        print(f"saved a {n}-frame episode to {Path(args.gif)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
