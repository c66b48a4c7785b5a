"""The recipes' command line: parse the flags, train, print the summary; bad input is one line."""

from __future__ import annotations

import argparse
import math
import sys
import textwrap
from collections.abc import Callable
from pathlib import Path
from typing import Any

from torchrl_dcrl.training.checkpoint import CheckpointError
from torchrl_dcrl.training.config import (
    FLAG_GROUPS,
    ConfigError,
    TrainConfig,
    choices,
    flag,
    setting_type,
    settings,
)
from torchrl_dcrl.training.evaluation import success_text
from torchrl_dcrl.training.faults import RunStopped
from torchrl_dcrl.training.loop import run_to_end, setup

__all__ = ["OneLineParser", "main", "parse_args"]


def main(
    defaults: dict[str, Any],
    argv: list[str] | None = None,
    prog: str | None = None,
    examples: str = "",
    env_defaults: Callable[[str], dict[str, Any]] | None = None,
) -> int:
    """Command line of the recipes: parse, train, print the summary; return the exit status.

    A bad flag, env or checkpoint is one line on stderr and status 2; a run that stops early
    says why (status 1, or 128 + the signal); a finished run prints its returns and files.
    ``env_defaults`` as :func:`parse_args` takes it.
    """
    config = parse_args(argv, defaults, prog=prog, examples=examples, env_defaults=env_defaults)
    try:
        run = setup(config)
    except (ConfigError, CheckpointError, ValueError, KeyError, ImportError) as err:
        message = err.args[0] if isinstance(err, KeyError) and err.args else err
        print(f"{prog or 'train'}: error: {message}", file=sys.stderr)
        return 2
    try:
        summary = run_to_end(run)
    except (RunStopped, CheckpointError) as err:
        print(f"{prog or 'train'}: {err}", file=sys.stderr)
        return getattr(err, "exit_code", 1)
    trained = summary["train_return"]
    trained = "no episode ended" if math.isnan(trained) else f"train return {trained:.3f}"
    evaluated = (
        f"eval without state: return {summary['eval_return']:.3f}, "
        f"{success_text(summary['eval_success_rate'])} over {summary['episodes']} episodes"
        if summary["episodes"]
        else "not evaluated (--eval-episodes 0)"
    )
    print(
        f"{run.config.algo} on {run.config.env}: {summary['frames']} frames in "
        f"{summary['wall_s']:.0f} s ({summary['fps']:.0f} fps); {trained}; {evaluated}"
    )
    written = ["metrics/", "checkpoint.pt", "summary.json"]
    written += [Path(summary[k]).name for k in ("learning_curve", "health_plot") if summary[k]]
    print(f"written to {run.log_dir}: {', '.join(written)}")
    return 0


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line (no usage block), exit status 2.

    Examples:
        >>> parser = OneLineParser(prog="evaluate.py")
        >>> _ = parser.add_argument("--episodes", type=int)
        >>> parser.parse_args(["--episodes", "3"]).episodes
        3
    """

    def error(self, message: str) -> None:  # type: ignore[override]
        """Print ``<prog>: error: <message> (see --help)`` and exit with status 2."""
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


DESCRIPTION = (
    "Train the actor and critics of --algo on --env, evaluate the actor on envs that hold no "
    "state, and write to --log-dir: metrics/ (CSV), checkpoint.pt, config.json, summary.json, "
    "learning_curve.png and health.png. --resume DIR continues a stopped run."
)


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Defaults in every flag's help; the description and the examples as written."""


def parse_args(
    argv: list[str] | None = None,
    defaults: dict[str, Any] | None = None,
    prog: str | None = None,
    examples: str = "",
    env_defaults: Callable[[str], dict[str, Any]] | None = None,
) -> TrainConfig:
    """Build a validated :class:`TrainConfig` from the command line.

    Every setting is a ``--flag`` (``--total-frames``, ``--no-progress``...), in the ``--help``
    section its field names (:data:`FLAG_GROUPS`); ``defaults`` overrides the dataclass defaults;
    ``env_defaults(env_id)`` (if given) overrides those for the ``--env`` given (a recipe's
    settings for a family of envs: the PPO recipe's for continuous control); ``examples`` ends
    ``--help``. Bad values exit with status 2 and a one-line message.
    """
    defaults = {**(defaults or {})}
    if env_defaults is not None:
        peek = argparse.ArgumentParser(add_help=False)
        peek.add_argument("--env", default=defaults.get("env", ""))
        env = peek.parse_known_args(sys.argv[1:] if argv is None else argv)[0].env
        defaults.update(env_defaults(env))
    parser = OneLineParser(
        prog=prog,
        usage="%(prog)s [--flag value ...]  (every flag below; none is required)",
        description=textwrap.fill(DESCRIPTION, 79),
        epilog=f"examples:\n{examples}" if examples else None,
        formatter_class=_HelpFormatter,
    )
    groups = {title: parser.add_argument_group(title) for title in FLAG_GROUPS}
    allowed = choices()
    for f in settings():
        group, option = groups[f.metadata["group"]], f"--{flag(f.name)}"
        default = defaults.get(f.name, f.default)
        if setting_type(f) is bool:
            group.add_argument(
                option,
                default=default,
                action=argparse.BooleanOptionalAction,
                help=f.metadata["help"],
            )
            continue
        group.add_argument(
            option,
            type=setting_type(f),
            default=default,
            choices=allowed.get(f.name),
            help=f.metadata["help"],
        )
    args = parser.parse_args(argv)
    typed = {token.split("=", 1)[0] for token in (sys.argv[1:] if argv is None else argv)}
    # the flags the user typed: a resumed run keeps its checkpoint's values for the others
    given = frozenset(
        f.name for f in settings() if {f"--{flag(f.name)}", f"--no-{flag(f.name)}"} & typed
    )
    config = TrainConfig(**vars(args), given=given)
    try:
        return config.validate()
    except ConfigError as err:
        parser.exit(2, f"{parser.prog}: error: {err}\n")
    return config  # pragma: no cover
