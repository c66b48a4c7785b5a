"""One config object for a training run, and its command line."""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from dataclasses import dataclass, field, fields
from typing import Any, Literal

from torchrl_dcrl.envs.factory import MINIGRID_PREFIXES

__all__ = [
    "ALGORITHMS",
    "ConfigError",
    "TrainConfig",
    "choices",
    "env_kwargs",
]

#: The methods of the paper, all in one code path (docs/algorithm.md, "Baselines").
ALGORITHMS = ("recurrent", "aac", "uaac", "oracle_guiding", "dcrl", "dcrl_noclip", "dcrl_state")


#: The methods each shared layout of ``--trunks`` applies to.
TRUNK_ALGORITHMS = {
    "critics": ("dcrl", "dcrl_noclip"),
    "all": ("recurrent", "uaac", "dcrl", "dcrl_noclip"),
}
#: ``--trunks auto`` (the default): each method's layout and ``V(h)``'s loss weight, chosen by
#: docs/results/trunks.md's pre-registered rule (level or better than separate networks on every
#: suite, and faster). A method not named here trains separate networks at weight 1.
DEFAULT_LAYOUTS = {"dcrl": ("critics", 0.5)}
#: what a run recorded before a setting existed ran with: a config read back from a record or a
#: checkpoint (:meth:`TrainConfig.from_record`) takes these for the keys it lacks, not today's
#: defaults (before ``--trunks auto`` every network was separate)
RECORDED_BEFORE = {"trunks": "separate", "standard_critic_weight": 1.0}
#: Why the others are left out.
TRUNK_REASONS = {
    "critics": "it puts two history critics, V(h, s) and V(h), on one trunk, and only DCRL "
    "has both",
    "all": "it puts the critics on the actor's history trunk; a state critic V(s) has no "
    "history, and Oracle Guiding's actor reads the state",
}


class ConfigError(ValueError):
    """A bad configuration value; the message names the option."""


#: ``--help``'s sections, in order; each field names its own (``group`` in its metadata)
METHOD = "method"
ENVIRONMENT = "environment"
OPTIMIZATION = "optimization"
LOGGING = "logging and checkpoints"
COLLECTION = "collection, threads and distribution"
FLAG_GROUPS = (METHOD, ENVIRONMENT, OPTIMIZATION, LOGGING, COLLECTION)


def _help(text: str, *, group: str, identity: bool = False, **kwargs: Any) -> Any:
    """A config field with its ``--help`` text, its section, and whether it defines the run.

    ``identity``: a resumed run must agree with its checkpoint on the field (the method, the
    env, the seed, the networks' shapes); the others (the budget, the logger) may change.
    """
    return field(metadata={"help": text, "group": group, "identity": identity}, **kwargs)


@dataclass
class TrainConfig:
    """Every setting of a run. The recipes only change the defaults (PPO vs A2C)."""

    env: str = _help(
        "environment id (MiniGrid-*, MiniWorld-*, popgym-*)",
        group=ENVIRONMENT,
        identity=True,
        default="",
    )
    algo: str = _help(
        f"method: one of {', '.join(ALGORITHMS)}", group=METHOD, identity=True, default="dcrl"
    )
    objective: Literal["ppo", "a2c"] = _help(
        "policy objective", group=OPTIMIZATION, identity=True, default="ppo"
    )
    beta: float = _help(
        "DCRL's weight of the standard critic, in [0, 1] (with a linear or cosine schedule: "
        "its start)",
        group=METHOD,
        identity=True,
        default=0.5,
    )
    beta_schedule: Literal["constant", "linear", "cosine", "adaptive"] = _help(
        "constant: --beta throughout; linear/cosine: from --beta to --beta-end over "
        "--total-frames; adaptive: the minimum-variance weight of the two advantages per batch, "
        "clipped to [--beta-min, --beta-max] (docs/algorithm.md). DCRL's clip stays on top",
        group=METHOD,
        identity=True,
        default="constant",
    )
    beta_end: float = _help(
        "final beta of a linear or cosine schedule", group=METHOD, identity=True, default=1.0
    )
    beta_min: float = _help(
        "adaptive beta: smallest value", group=METHOD, identity=True, default=0.0
    )
    beta_max: float = _help(
        "adaptive beta: largest value", group=METHOD, identity=True, default=1.0
    )
    total_frames: int = _help(
        "environment frames to train for (rounded up to whole batches)",
        group=OPTIMIZATION,
        default=200_000,
    )
    num_envs: int = _help(
        "environments stepped in parallel", group=ENVIRONMENT, identity=True, default=16
    )
    steps_per_env: int = _help(
        "steps per env per batch (update)", group=OPTIMIZATION, identity=True, default=128
    )
    agent_view_size: int = _help(
        "MiniGrid egocentric view side (odd)", group=ENVIRONMENT, identity=True, default=3
    )
    miniworld_state: Literal["top_view", "vector"] = _help(
        "MiniWorld's privileged state: top_view, the overhead map rendered at the observation's "
        "size (the paper's); vector, the agent's pose and the movable objects' positions",
        group=ENVIRONMENT,
        identity=True,
        default="top_view",
    )
    obs_size: str = _help(
        "MiniWorld: the first-person view (and top view) as HEIGHTxWIDTH pixels; MiniWorld's "
        "own is 60x80. The renderer's cost grows with it",
        group=ENVIRONMENT,
        identity=True,
        default="60x80",
    )
    previous_action: Literal["auto", "on", "off"] = _help(
        "POPGym: append the one-hot previous action to the observation. auto: only for the envs "
        "POPGym marks obs_requires_prev_action (MultiarmedBandit, Battleship, Concentration, "
        "MineSweeper), which cannot be solved without it; on: every env, as POPGym's own "
        "baselines feed it; off: none",
        group=ENVIRONMENT,
        default="auto",
    )
    seed: int = _help(
        "seed of the networks, the envs and the sampling",
        group=ENVIRONMENT,
        identity=True,
        default=0,
    )
    gamma: float = _help("discount", group=OPTIMIZATION, identity=True, default=0.99)
    lmbda: float = _help("GAE lambda", group=OPTIMIZATION, identity=True, default=0.95)
    lr: float = _help("learning rate", group=OPTIMIZATION, default=1e-3)
    optimizer: Literal["adam", "rmsprop"] = _help(
        "optimizer", group=OPTIMIZATION, identity=True, default="adam"
    )
    optimizer_eps: float = _help("optimizer epsilon", group=OPTIMIZATION, default=1e-8)
    rmsprop_alpha: float = _help("RMSprop smoothing", group=OPTIMIZATION, default=0.99)
    max_grad_norm: float = _help("gradient-norm clip", group=OPTIMIZATION, default=0.5)
    grad_clip: Literal["per_network", "global"] = _help(
        "per_network: the actor and each critic clip their own gradient to --max-grad-norm, so "
        "one network's gradient never shrinks another's step; global: one clip over all "
        "parameters together (this library before 0.2)",
        group=OPTIMIZATION,
        default="per_network",
    )
    entropy_coeff: float = _help("entropy bonus weight", group=OPTIMIZATION, default=0.01)
    critic_coeff: float = _help("weight of each critic's loss", group=OPTIMIZATION, default=0.5)
    detach_standard_head: bool = _help(
        "V(h)'s head reads the shared trunk's features detached: its loss trains the head "
        "alone, not the trunk (with --trunks critics or all; a diagnosis)",
        group=METHOD,
        identity=True,
        default=False,
    )
    standard_critic_weight: float | None = _help(
        "V(h)'s loss at this multiple of --critic-coeff (1: every critic at --critic-coeff); "
        "with --trunks critics or all it sets V(h)'s share of the shared trunk's gradient. "
        "Default: the layout's, 0.5 where --trunks auto puts DCRL's critics on one trunk, else 1",
        group=OPTIMIZATION,
        identity=True,
        default=None,
    )
    epochs: int = _help("PPO epochs per batch", group=OPTIMIZATION, default=4)
    minibatch_size: int = _help("PPO minibatch size in frames", group=OPTIMIZATION, default=256)
    sequence_length: int = _help(
        "PPO: the batch is cut into slices of this many steps (each starts from the stored "
        "recurrent state); must divide --steps-per-env",
        group=OPTIMIZATION,
        identity=True,
        default=32,
    )
    clip_epsilon: float = _help("PPO ratio clip", group=OPTIMIZATION, default=0.2)
    normalize_advantage: bool = _help(
        "standardize the advantage per minibatch", group=OPTIMIZATION, default=False
    )
    hidden_size: int = _help("LSTM and embedding width", group=METHOD, identity=True, default=64)
    grid_coding: Literal["scale", "embed", "raw"] = _help(
        "how integer-coded grids (MiniGrid views and full grids) enter the conv: scale: each "
        "channel's codes to [0, 1] from the spec's bounds; embed: a learned table per channel "
        "(BabyAI's models); raw: the codes as floats (the DCRL authors' input, for comparison)",
        group=METHOD,
        identity=True,
        default="scale",
    )
    embedding_norm: Literal["layer", "layer_linear", "none"] = _help(
        "layer: Linear + LayerNorm + ReLU in every encoder's projection, so embeddings have a "
        "fixed scale in front of the tanh heads and the LSTMs; layer_linear: Linear + "
        "LayerNorm (zero mean, unit variance); none: Linear + ReLU",
        group=METHOD,
        identity=True,
        default="layer",
    )
    memory: Literal["lstm", "none"] = _help(
        "what each network remembers of the history: lstm (the paper's networks), or none: the "
        "memoryless baseline, each network reading the current observation only (a Linear + "
        "Tanh of the LSTM's width in its place)",
        group=METHOD,
        identity=True,
        default="lstm",
    )
    trunks: Literal["auto", "separate", "critics", "all"] = _help(
        "how the networks share their history trunk (encoder and LSTM): separate (each its "
        "own, the paper's and the authors' layout); critics (V(h) and V(h, s) on one trunk, "
        "the state entering the oracle head only); all (the actor and the critics on the "
        "actor's trunk, torch-ac's layout plus a state embedding); auto: critics with V(h)'s "
        "loss at half weight for dcrl (as fast or faster and level with separate on every "
        "suite, docs/results/trunks.md), separate for every other method",
        group=METHOD,
        identity=True,
        default="auto",
    )
    state_dial: str = _help(
        "a dial of the privileged state's quality, '<dial>=<level>' (torchrl_dcrl.envs.dials): "
        "noise=SIGMA (Gaussian, in units of each channel's range), distractors=N (channels of "
        "noise appended), scale=FACTOR, mask=FRACTION (entries zeroed, the same all run); "
        "empty: none",
        group=METHOD,
        identity=True,
        default="",
    )
    observation_keys: str = _help(
        "comma-separated observations the networks read (default: all the env gives; "
        "'observation' alone on MiniGrid drops the heading, as the authors' code reads the "
        "image only)",
        group=METHOD,
        identity=True,
        default="",
    )
    guide_decay_fraction: float = _help(
        "oracle guiding: fraction of training over which the state's keep-probability decays "
        "linearly from 1 to 0",
        group=METHOD,
        default=0.5,
    )
    eval_episodes: int = _help(
        "episodes of the final evaluation (without the state)", group=ENVIRONMENT, default=100
    )
    log_dir: str = _help(
        "where logs, checkpoints and summary.json go", group=LOGGING, default="runs/default"
    )
    logger: Literal["csv", "tensorboard", "wandb"] = _help(
        "metrics backend", group=LOGGING, default="csv"
    )
    checkpoint_every: int = _help("updates between checkpoints", group=LOGGING, default=10)
    resume: str = _help("continue the run whose log dir this is", group=LOGGING, default="")
    collector: Literal["single", "async", "multi", "ray"] = _help(
        "single: one process, collection and learning take turns; async: one collector "
        "process collects the next batch while the learner updates on this one (the policy "
        "that collects lags the learner by at most one update; docs/training.md); multi: "
        "worker processes, synchronous (MultiCollector); ray: remote workers on a Ray cluster "
        "(RayCollector; needs the [distributed] extra)",
        group=COLLECTION,
        default="single",
    )
    num_workers: int = _help(
        "collector workers with --collector multi or ray", group=COLLECTION, default=2
    )
    ray_address: str = _help(
        "--collector ray: the cluster to join (default: start a local one on loopback)",
        group=COLLECTION,
        default="",
    )
    threads: int = _help(
        "torch threads of the learner (0: torch's default)", group=COLLECTION, default=0
    )
    device: str = _help("torch device", group=COLLECTION, default="cpu")
    progress: bool = _help("show a progress bar", group=LOGGING, default=True)
    #: the fields set on purpose (the flags typed on the command line): a resumed run takes
    #: these from this config and the others from its checkpoint. Not a flag, not saved.
    given: frozenset[str] = field(default=frozenset(), repr=False, metadata={"cli": False})

    def __post_init__(self) -> None:
        self._resolve_layout()  # a config is concrete from the start: build_agent reads it

    @classmethod
    def from_record(cls, data: dict[str, Any]) -> TrainConfig:
        """The config a record or checkpoint holds (``config.to_dict()``), as that run ran.

        A key the record lacks takes :data:`RECORDED_BEFORE`'s value where it has one: a DCRL
        checkpoint written before ``--trunks`` existed has separate networks.

        Examples:
            >>> TrainConfig.from_record({"env": "MiniGrid-Empty-5x5-v0", "algo": "dcrl"}).trunks
            'separate'
        """
        return cls(**{**RECORDED_BEFORE, **data})

    def _resolve_layout(self) -> None:
        """``--trunks auto`` and an unset ``--standard-critic-weight`` as the method's own."""
        if self.algo not in ALGORITHMS:  # validate() names it
            return
        if self.trunks == "auto":
            self.auto_layout = True  # not a setting: resume_config reads it to resolve again
            self.trunks, weight = DEFAULT_LAYOUTS.get(self.algo, ("separate", 1.0))
            if self.standard_critic_weight is None and _has_standard_critic(self.algo):
                self.standard_critic_weight = weight
        if self.standard_critic_weight is None:
            self.standard_critic_weight = 1.0

    def validate(self) -> TrainConfig:
        """Raise :class:`ConfigError` naming the first bad option."""
        if not self.env:
            raise ConfigError("--env is required")
        for name, allowed in choices().items():
            if getattr(self, name) not in allowed:
                raise ConfigError(
                    f"--{flag(name)} must be {_either(allowed)}, got {getattr(self, name)!r}"
                )
        self._resolve_layout()
        if self.beta_min > self.beta_max:
            raise ConfigError(f"--beta-min {self.beta_min} exceeds --beta-max {self.beta_max}")
        for name in (
            "beta",
            "beta_end",
            "beta_min",
            "beta_max",
            "gamma",
            "lmbda",
            "guide_decay_fraction",
        ):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ConfigError(f"--{flag(name)} must lie in [0, 1], got {value}")
        for name in (
            "total_frames",
            "num_envs",
            "steps_per_env",
            "epochs",
            "minibatch_size",
            "sequence_length",
            "hidden_size",
            "checkpoint_every",
            "num_workers",
        ):
            if getattr(self, name) < 1:
                raise ConfigError(f"--{flag(name)} must be >= 1, got {getattr(self, name)}")
        _obs_size(self.obs_size)
        if self.threads < 0:
            raise ConfigError(f"--threads must be >= 0, got {self.threads}")
        if self.eval_episodes < 0:
            raise ConfigError(f"--eval-episodes must be >= 0, got {self.eval_episodes}")
        if self.objective == "ppo" and self.steps_per_env % self.sequence_length:
            raise ConfigError(
                f"--sequence-length {self.sequence_length} must divide --steps-per-env "
                f"{self.steps_per_env}"
            )
        if self.lr <= 0 or self.clip_epsilon <= 0 or self.max_grad_norm <= 0:
            raise ConfigError("--lr, --clip-epsilon and --max-grad-norm must be > 0")
        if self.trunks != "separate" and self.algo not in TRUNK_ALGORITHMS[self.trunks]:
            raise ConfigError(
                f"--trunks {self.trunks} is for {_either(TRUNK_ALGORITHMS[self.trunks])}, not "
                f"--algo {self.algo}: {TRUNK_REASONS[self.trunks]}"
            )
        if not (0 < self.standard_critic_weight < math.inf):
            raise ConfigError(
                f"--standard-critic-weight must be > 0 (at 0 V(h) would never train while its "
                f"advantage still reaches the policy), got {self.standard_critic_weight}"
            )
        if self.standard_critic_weight != 1 and not _has_standard_critic(self.algo):
            raise ConfigError(
                f"--standard-critic-weight weights V(h)'s loss, and --algo {self.algo} has no "
                "V(h) critic"
            )
        if self.detach_standard_head and (
            self.trunks == "separate" or not _has_standard_critic(self.algo)
        ):
            raise ConfigError(
                "--detach-standard-head keeps V(h)'s loss off a shared trunk: it needs --trunks "
                f"critics or all and a method with V(h) (got --trunks {self.trunks}, --algo "
                f"{self.algo})"
            )
        if self.state_dial:
            from torchrl_dcrl.envs.dials import make_dial

            try:
                make_dial(self.state_dial)
            except ValueError as err:
                raise ConfigError(f"--state-dial: {err}") from None
        if self.trunks == "all" and self.collector == "async":
            raise ConfigError(
                "--trunks all reads the critics' values from the actor's recurrent states, and "
                "--collector async records those with weights one update old: the critics' "
                "targets would start from states their trunk no longer gives. Use --collector "
                "single, multi or ray, or --trunks critics"
            )
        if self.collector == "ray":
            require_ray("--collector ray")
        if self.collector in ("multi", "ray") and self.num_envs % self.num_workers:
            raise ConfigError(
                f"--num-envs {self.num_envs} must be a multiple of --num-workers {self.num_workers}"
            )
        return self

    @property
    def frames_per_batch(self) -> int:
        """Frames collected per update."""
        return self.num_envs * self.steps_per_env

    def to_dict(self) -> dict[str, Any]:
        """The config as plain data (for JSON): every setting, without :attr:`given`."""
        out = dataclasses.asdict(self)
        del out["given"]
        return out


def env_kwargs(config: TrainConfig, statistics: dict | None = None) -> dict[str, Any]:
    """The suite-specific ``make_env`` arguments of ``config``.

    MiniGrid's view size; MiniWorld's state and resolution; POPGym's previous action; and,
    given ``statistics``, a continuous-control run's normalization (``make_control_env``'s
    ``statistics``: :func:`~torchrl_dcrl.envs.control.initial_statistics`).

    Examples:
        >>> env_kwargs(TrainConfig(env="MiniWorld-WallGap-v0", obs_size="30x40"))
        {'state': 'top_view', 'obs_height': 30, 'obs_width': 40}
        >>> env_kwargs(TrainConfig(env="popgym-CountRecallEasy-v0", previous_action="on"))
        {'previous_action': True}
    """
    kwargs: dict[str, Any] = {}
    if config.env.startswith(MINIGRID_PREFIXES):
        kwargs = {"agent_view_size": config.agent_view_size}
    elif config.env.startswith("MiniWorld-"):
        height, width = _obs_size(config.obs_size)
        kwargs = {"state": config.miniworld_state, "obs_height": height, "obs_width": width}
    elif config.env.startswith("popgym-"):
        kwargs = {"previous_action": _PREVIOUS_ACTION[config.previous_action]}
    if statistics is not None:
        kwargs["statistics"] = statistics
    return kwargs


#: ``--previous-action`` -> ``make_popgym_env(previous_action=...)``
_PREVIOUS_ACTION = {"auto": None, "on": True, "off": False}


def _obs_size(text: str) -> tuple[int, int]:
    """``"HxW"`` as ``(H, W)``; :class:`ConfigError` naming ``--obs-size`` otherwise."""
    try:
        height, width = (int(v) for v in text.lower().split("x"))
    except ValueError:
        height = width = 0
    if height < 8 or width < 8:
        raise ConfigError(f"--obs-size must be HEIGHTxWIDTH, each >= 8 (e.g. 60x80), got {text!r}")
    return height, width


def require_ray(what: str):
    """Import Ray, or raise :class:`ConfigError` saying what to install for ``what``."""
    try:
        import ray
    except ImportError as err:
        raise ConfigError(
            f"{what} needs Ray: pip install -c constraints.txt -e '.[distributed]' (README)"
        ) from err
    return ray


def flag(name: str) -> str:
    """A field's command-line flag without its dashes: ``total_frames`` -> ``total-frames``."""
    return name.replace("_", "-")


def settings() -> list[dataclasses.Field]:
    """The fields of :class:`TrainConfig` that are settings (flags), in order."""
    return [f for f in fields(TrainConfig) if f.metadata.get("cli", True)]


def _has_standard_critic(algo: str) -> bool:
    """Whether ``algo`` trains a ``V(h)`` critic (``agent.CRITIC_KINDS``)."""
    from torchrl_dcrl.training.agent import CRITIC_KINDS

    return CRITIC_KINDS[algo][1] == "h"


def identity_fields() -> tuple[str, ...]:
    """The settings a resumed run must share with its checkpoint (``identity`` metadata).

    Examples:
        >>> "seed" in identity_fields() and "total_frames" not in identity_fields()
        True
    """
    return tuple(f.name for f in settings() if f.metadata["identity"])


def parse_value(name: str, text: str) -> Any:
    """The typed value of setting ``name`` from its text.

    The one conversion of text to settings: the command line's types and the sweep's
    overrides both come from the field's type hint.

    Raises:
        ConfigError: ``name`` is no setting, or ``text`` is not of its type (both named).

    Examples:
        >>> parse_value("lr", "3e-4"), parse_value("normalize_advantage", "true")
        (0.0003, True)
    """
    kinds = {f.name: setting_type(f) for f in settings()}
    if name not in kinds:
        raise ConfigError(f"unknown option {name!r} (see recipes/ppo_dcrl.py --help)")
    kind = kinds[name]
    try:
        if kind is bool:
            if text.lower() not in ("true", "false", "1", "0"):
                raise ValueError(text)
            return text.lower() in ("true", "1")
        return kind(text)
    except ValueError:
        raise ConfigError(f"--{flag(name)} expects a {kind.__name__}, got {text!r}") from None


def setting_type(f: dataclasses.Field) -> type:
    """The Python type a setting's text converts to (a ``Literal`` of strings is ``str``)."""
    hint = typing.get_type_hints(TrainConfig)[f.name]
    if typing.get_origin(hint) is types.UnionType:  # ``float | None``: unset until validate
        hint = next(a for a in typing.get_args(hint) if a is not type(None))
    return hint if hint in (bool, int, float) else str


def choices() -> dict[str, tuple[str, ...]]:
    """The allowed values of ``--algo`` and of each ``Literal`` option, by field name.

    The one source of both ``--help``'s choices and :meth:`TrainConfig.validate`'s check.

    Examples:
        >>> choices()["objective"]
        ('ppo', 'a2c')
    """
    hints = typing.get_type_hints(TrainConfig)
    found = {
        f.name: typing.get_args(hints[f.name])
        for f in fields(TrainConfig)
        if typing.get_origin(hints[f.name]) is Literal
    }
    return {"algo": ALGORITHMS, **found}


def _either(allowed: tuple[str, ...]) -> str:
    """``('a', 'b', 'c')`` as ``"a, b or c"``."""
    return f"{', '.join(allowed[:-1])} or {allowed[-1]}" if len(allowed) > 1 else allowed[0]
