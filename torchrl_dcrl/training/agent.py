"""Which networks each method trains: the one place that maps an algorithm to its parts."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from tensordict.nn import TensorDictModuleBase, TensorDictSequential
from tensordict.utils import NestedKey
from torchrl.envs import EnvBase
from torchrl.modules import ProbabilisticActor

from torchrl_dcrl.envs import make_env
from torchrl_dcrl.envs.dials import add_state_dial
from torchrl_dcrl.keys import STATE_KEY, privileged_state_keys
from torchrl_dcrl.modules import (
    LinearDecay,
    OracleGuidance,
    RecordRecurrentStates,
    collector_policy,
    make_actor,
    make_actor_critic,
    make_dual_critic,
    make_history_critic,
    make_oracle_critic,
    make_oracle_guiding_actor,
    make_state_critic,
    observation_keys,
    set_keep_probability,
)
from torchrl_dcrl.objectives import (
    AdaptiveBeta,
    BetaSchedule,
    ConstantBeta,
    CosineBeta,
    DualCriticLoss,
    DualGAE,
    LinearBeta,
)
from torchrl_dcrl.objectives.value import CRITICS
from torchrl_dcrl.training.config import ConfigError, TrainConfig, env_kwargs

__all__ = ["Agent", "beta_schedule", "build_agent", "horizon_moves"]

#: algorithm -> the kind of critic in (the oracle slot, the standard slot): "hs" is V(h, s), "h"
#: is V(h), "s" is V(s), None an empty slot.
CRITIC_KINDS = {
    "recurrent": (None, "h"),
    "aac": ("s", None),
    "uaac": ("hs", None),
    "oracle_guiding": ("hs", None),
    "dcrl": ("hs", "h"),
    "dcrl_noclip": ("hs", "h"),
    "dcrl_state": ("hs", "s"),
}


def _critic_coeff(config: TrainConfig, oracle, standard) -> float | dict[str, float]:
    """``--critic-coeff``, or with ``--standard-critic-weight`` other than 1 each critic's own."""
    if config.standard_critic_weight == 1:
        return config.critic_coeff
    weights = {"standard": config.critic_coeff * config.standard_critic_weight}
    return weights | ({"oracle": config.critic_coeff} if oracle is not None else {})


@dataclass
class Agent:
    """The networks of one method, the policy to collect with, its loss and its schedules.

    The policy is the actor alone; ``memory`` writes the critics' recurrent states into each
    collected batch before the advantages are computed. What changes with the frames seen is
    the agent's own business: :meth:`advance` moves a beta schedule and Oracle Guiding's
    keep-probability, :meth:`deploy` readies the actor to act without the state.
    """

    actor: ProbabilisticActor
    oracle_critic: TensorDictModuleBase | None
    standard_critic: TensorDictModuleBase | None
    policy: TensorDictSequential
    memory: RecordRecurrentStates
    loss: DualCriticLoss
    #: Oracle Guiding's keep-probability against frames (None for the other methods)
    guide_schedule: LinearDecay | None = None

    @property
    def guided(self) -> bool:
        """Whether the actor reads the state through Oracle Guiding's mask."""
        return any(isinstance(m, OracleGuidance) for m in self.actor.modules())

    def advance(self, frames: int) -> dict[str, float]:
        """Set what depends on the frames collected so far; return it as metrics.

        A beta schedule reads the count at the next advantage estimate; Oracle Guiding's
        keep-probability (``keep_probability`` in the returned metrics) applies from the next
        collected step on (the losses reuse the masks recorded while acting).
        """
        estimator = self.loss.value_estimator
        if isinstance(estimator, DualGAE) and estimator.schedule is not None:
            estimator.set_frames(frames)
        if self.guide_schedule is None:
            if self.guided:
                raise ValueError(
                    "an Oracle Guiding actor needs its keep-probability schedule: "
                    "Agent(..., guide_schedule=LinearDecay(frames)), as build_agent gives it"
                )
            return {}
        keep = self.guide_schedule(frames)
        set_keep_probability(self.actor, keep)
        return {"keep_probability": keep}

    def deploy(self) -> ProbabilisticActor:
        """The actor, readied to act without the state (Oracle Guiding's mask closed)."""
        if self.guided:
            set_keep_probability(self.actor, 0.0)
        return self.actor


def _critic(
    kind: str | None, slot: str, spec, keys, hidden: int, encoder: dict, memory: str,
    privileged: list[NestedKey], state_key: NestedKey,
):  # fmt: skip
    value_key = f"{slot}_value"
    if kind is None:
        return None
    shared = {"embedding": hidden, "encoder": encoder}
    if kind == "h":
        return make_history_critic(
            spec, keys, value_key=value_key, hidden=hidden, name=slot, memory=memory,
            privileged_keys=privileged, **shared,
        )  # fmt: skip
    if kind == "hs":
        return make_oracle_critic(
            spec, keys, value_key=value_key, hidden=hidden, name=slot, memory=memory,
            state_key=state_key, **shared,
        )  # fmt: skip
    return make_state_critic(
        spec, value_key=value_key, name=f"{slot}_state", state_key=state_key, **shared
    )


def state_key_of(env: EnvBase, config: TrainConfig) -> NestedKey:
    """The privileged state the critics of ``config.algo`` read in ``env``.

    The env's one privileged entry (:func:`~torchrl_dcrl.keys.privileged_state_keys`: a
    ``PrivilegedState``'s ``state_key``), or ``"state"`` when it has none (then only
    ``--algo recurrent``, which reads no state, builds).

    Raises:
        ConfigError: the env has several privileged entries and the algorithm reads the state.
    """
    keys = privileged_state_keys(env)
    if len(keys) > 1 and config.algo != "recurrent":
        raise ConfigError(
            f"{config.env} has several privileged states {keys} and the critics read one: "
            "put the state under one PrivilegedState, or drop all but one"
        )
    return keys[0] if keys else STATE_KEY


def encoder_options(config: TrainConfig) -> dict:
    """The :class:`~torchrl_dcrl.modules.ObservationEncoder` options of ``config``."""
    return {"grid_coding": config.grid_coding, "embedding_norm": config.embedding_norm}


def beta_schedule(config: TrainConfig) -> BetaSchedule:
    """The beta schedule of ``config`` (``--beta-schedule`` and its flags)."""
    if config.beta_schedule == "linear":
        return LinearBeta(config.beta, config.beta_end, config.total_frames)
    if config.beta_schedule == "cosine":
        return CosineBeta(config.beta, config.beta_end, config.total_frames)
    if config.beta_schedule == "adaptive":
        initial = min(config.beta_max, max(config.beta_min, config.beta))
        return AdaptiveBeta(config.beta_min, config.beta_max, initial=initial)
    return ConstantBeta(config.beta)


def horizon_moves(before: TrainConfig, after: TrainConfig, frames: int) -> list[str]:
    """What a resume with another horizon moves, one line per schedule.

    A linear or cosine beta runs over the budget (``total_frames``), and Oracle Guiding's
    keep-probability over ``guide_decay_fraction`` of it, so a run extended (or cut) at resume,
    or given another fraction, takes the new horizon from the resume on, and its value there
    can jump. The run goes on as it is asked to; each line names the schedule, both horizons
    and the value the run will use next under each: the beta of the first update after the
    resume (read at the end of its batch, ``frames + frames_per_batch``), the keep-probability
    of the first batch collected (read at ``frames``). Silent where nothing reads the schedule
    (beta without two critics to mix; a budget already reached) or nothing moves (both
    horizons passed).

    Examples:
        >>> import dataclasses
        >>> old = TrainConfig(beta_schedule="linear", beta=0.5, beta_end=0.0, total_frames=1000,
        ...                   num_envs=4, steps_per_env=25)
        >>> extended = dataclasses.replace(old, total_frames=2000)
        >>> horizon_moves(old, extended, frames=400)[0].split(": ")[1]
        "the next update's beta (frame 500) is 0.375, not 0.25"
        >>> horizon_moves(old, dataclasses.replace(old, total_frames=300), frames=400)
        []
    """
    if frames >= after.total_frames:  # no update will run
        return []
    moved = []
    if after.beta_schedule in ("linear", "cosine") and all(CRITIC_KINDS[after.algo]):
        at = frames + after.frames_per_batch
        old, new = beta_schedule(before)(at), beta_schedule(after)(at)
        moved.append((f"the {after.beta_schedule} beta schedule", "the next update's beta", at,
                      old, new, before.total_frames, after.total_frames))  # fmt: skip
    if after.algo == "oracle_guiding":
        old_frames, new_frames = _decay_frames(before), _decay_frames(after)
        old, new = LinearDecay(old_frames)(frames), LinearDecay(new_frames)(frames)
        moved.append(("Oracle Guiding's decay", "the keep-probability of the next batch",
                      frames, old, new, old_frames, new_frames))  # fmt: skip
    return [
        f"{name} runs over {new_horizon} frames, not {old_horizon}: {what} (frame {at}) is "
        f"{new:.4g}, not {old:.4g}"
        for name, what, at, old, new, old_horizon, new_horizon in moved
        if old != new
    ]


def _decay_frames(config: TrainConfig) -> int:
    """Oracle Guiding's decay horizon: ``--guide-decay-fraction`` of the budget."""
    return max(1, int(config.guide_decay_fraction * config.total_frames))


def build_agent(config: TrainConfig, env: EnvBase | Callable[..., EnvBase] | None = None) -> Agent:
    """Build the actor, the critics and the loss of ``config.algo`` for ``env``'s specs.

    ``env`` may be an env, or a factory called as ``env(num_envs=1, seed=config.seed)``; without
    it, ``config.env`` by id (with ``config.state_dial`` on its state). A probe built here gives
    the specs and is closed again.

    Examples:
        >>> from torchrl_dcrl.envs import make_env
        >>> from torchrl_dcrl.training import TrainConfig
        >>> env = make_env("MiniGrid-DoorKey-5x5-v0", num_envs=2)
        >>> agent = build_agent(TrainConfig(env="MiniGrid-DoorKey-5x5-v0", algo="uaac"), env)
        >>> agent.loss.critics
        ('oracle',)
    """
    if not isinstance(env, EnvBase):
        if env is None:
            probe = make_env(config.env, num_envs=1, seed=config.seed, **env_kwargs(config))
            if config.state_dial:  # the critics read the dialed state's spec
                add_state_dial(probe, config.state_dial, config.seed)
        else:
            probe = env(num_envs=1, seed=config.seed)
        try:
            return build_agent(config, probe)
        finally:
            probe.close()
    keys = observation_keys(env)  # without the privileged state, whatever its name
    privileged, state_key = privileged_state_keys(env), state_key_of(env, config)
    if config.observation_keys:
        chosen = [k.strip() for k in config.observation_keys.split(",") if k.strip()]
        unknown = [k for k in chosen if k not in keys]
        if unknown or not chosen:
            raise ConfigError(
                f"--observation-keys: {unknown[0] if unknown else '(none)'!r} is not an "
                f"observation of {config.env} (it has {', '.join(keys)})"
            )
        keys = chosen
    spec, hidden = env.observation_spec, config.hidden_size
    encoder = encoder_options(config)
    memory = config.memory
    shared = {"embedding": hidden, "hidden": hidden, "encoder": encoder, "memory": memory}
    if config.algo == "oracle_guiding":
        actor = make_oracle_guiding_actor(
            spec, env.action_spec, keys, state_key=state_key, privileged_keys=privileged, **shared
        )
    else:
        actor = make_actor(spec, env.action_spec, keys, privileged_keys=privileged, **shared)
    oracle_kind, standard_kind = CRITIC_KINDS[config.algo]
    critics = (spec, keys, hidden, encoder, memory, privileged, state_key)
    if config.trunks == "critics":  # V(h, s) and V(h) as two heads of one trunk
        oracle = standard = make_dual_critic(
            spec, keys, state_key=state_key, privileged_keys=privileged,
            detach_standard=config.detach_standard_head, **shared,
        )  # fmt: skip
    elif config.trunks == "all":  # the critics' heads on the actor's trunk
        slots = [s for s, kind in zip(CRITICS, (oracle_kind, standard_kind), strict=True) if kind]
        actor, critic = make_actor_critic(
            spec, env.action_spec, keys, critics=slots, state_key=state_key,
            privileged_keys=privileged, detach_standard=config.detach_standard_head, **shared,
        )  # fmt: skip
        oracle = critic if oracle_kind else None
        standard = critic if standard_kind else None
    else:
        oracle = _critic(oracle_kind, "oracle", *critics)
        standard = _critic(standard_kind, "standard", *critics)
    loss = DualCriticLoss(
        actor,
        oracle,
        standard,
        beta=beta_schedule(config) if config.beta_schedule != "constant" else config.beta,
        clip_beta=config.algo != "dcrl_noclip",
        objective=config.objective,
        clip_epsilon=config.clip_epsilon,
        entropy_coeff=config.entropy_coeff,
        critic_coeff=_critic_coeff(config, oracle, standard),
        loss_critic_type="l2",
        normalize_advantage=config.normalize_advantage,
    )
    loss.set_keys(state=state_key)  # the env's privileged entry: checked unread by the actor
    loss.make_value_estimator(gamma=config.gamma, lmbda=config.lmbda)
    recorder = RecordRecurrentStates(oracle, standard, actor=actor)  # and checks its primer
    guide = None
    if config.algo == "oracle_guiding":
        guide = LinearDecay(_decay_frames(config))
    return Agent(actor, oracle, standard, collector_policy(actor), recorder, loss, guide)
