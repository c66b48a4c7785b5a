"""How much the oracle critic's value spreads over the states a history allows (Fig. 9).

For a history ``h``, the states consistent with it have a distribution ``b(s | h)``. Over it,
the oracle critic ``V(h, s)`` spreads, the standard critic ``V(h)`` is one number, and the dual
value ``V_dual(h, s) = (1 - beta) V(h, s) + beta V(h)`` spreads ``(1 - beta)`` times as much
(T2). :class:`ValueSpread` holds one history's values and weights and computes those
statistics; :func:`plot_value_violins` draws them as the paper's violins.

Three sources of spreads:

* :func:`tiger_spreads`: the Tiger POMDP, exact beliefs and values (closed form), where T1
  (``E[V(h, s)] = V(h)``) and T2 hold exactly and can be checked;
* :func:`minigrid_spreads`: a trained run on an ``Empty`` MiniGrid (Empty-Random-6x6 with a 3x3
  view in the paper). There the only hidden part of the state is where the agent started, so the
  states consistent with a history are found exactly by enumeration: every start cell and
  heading is replayed with the history's actions, and kept when it reproduces every
  observation. With a uniform start, ``b(s | h)`` is uniform over the survivors;
* :func:`bandit_spreads`: a trained run on POPGym's ``MultiarmedBandit``, whose state (each
  arm's payout probability, uniform at reset, fixed for the episode) has an exact posterior
  given the pulls and payouts a history shows: independent ``Beta(1 + paid, 1 + unpaid)`` per
  arm. ``b(s | h)`` is sampled from it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

__all__ = [
    "ValueSpread",
    "bandit_spreads",
    "minigrid_spreads",
    "plot_value_violins",
    "tiger_spreads",
]

from torchrl_dcrl.diagnostics import tiger
from torchrl_dcrl.envs import make_env, simulator_of
from torchrl_dcrl.envs.minigrid import encode_full_grid
from torchrl_dcrl.modules import recurrent_primers
from torchrl_dcrl.training import TrainConfig, build_agent, env_kwargs, load_checkpoint


@dataclass
class ValueSpread:
    """One history: ``V(h, s)`` over the states it allows, their weights, and ``V(h)``.

    Examples:
        >>> spread = ValueSpread("h", [1.0, 3.0], [0.5, 0.5], history_value=2.0, beta=0.5)
        >>> spread.oracle_var, spread.dual_var, spread.ratio
        (1.0, 0.25, 0.25)
    """

    label: str
    oracle_values: Sequence[float]
    weights: Sequence[float]
    history_value: float
    beta: float
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.oracle_values = np.asarray(self.oracle_values, dtype=np.float64)
        weights = np.asarray(self.weights, dtype=np.float64)
        if weights.shape != self.oracle_values.shape or weights.sum() <= 0:
            raise ValueError(f"{self.label}: one positive weight per state is needed")
        self.weights = weights / weights.sum()

    @property
    def dual_values(self) -> np.ndarray:
        """``V_dual(h, s) = (1 - beta) V(h, s) + beta V(h)`` per state."""
        return (1 - self.beta) * self.oracle_values + self.beta * self.history_value

    def _moments(self, values: np.ndarray) -> tuple[float, float]:
        mean = float(self.weights @ values)
        return mean, float(self.weights @ (values - mean) ** 2)

    @property
    def oracle_mean(self) -> float:
        """``E_{s|h}[V(h, s)]``, which T1 says equals ``V(h)`` for exact critics."""
        return self._moments(self.oracle_values)[0]

    @property
    def oracle_var(self) -> float:
        """``Var_{s|h}[V(h, s)]``."""
        return self._moments(self.oracle_values)[1]

    @property
    def dual_var(self) -> float:
        """``Var_{s|h}[V_dual(h, s)]``."""
        return self._moments(self.dual_values)[1]

    @property
    def ratio(self) -> float:
        """``Var[V_dual] / Var[V(h, s)]`` (nan when the oracle value does not spread)."""
        scale = max(1.0, float(np.abs(self.oracle_values).max()) ** 2)
        return self.dual_var / self.oracle_var if self.oracle_var > 1e-12 * scale else float("nan")

    def samples(self, values: np.ndarray, n: int = 400) -> np.ndarray:
        """``values`` repeated in proportion to the weights (for a violin)."""
        counts = np.maximum(1, np.round(self.weights * n)).astype(int)
        return np.repeat(values, counts)


def plot_value_violins(spreads: Sequence[ValueSpread], path: str | Path, title: str) -> Path:
    """Violins of ``V(h, s)`` and ``V_dual(h, s)`` per history, ``V(h)`` as a black bar."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(max(6, 1.3 * len(spreads)), 4), dpi=120)
    x = np.arange(len(spreads))
    for values, offset, color, name in [
        (lambda s: s.oracle_values, -0.18, "tab:blue", "V(h, s)"),
        (lambda s: s.dual_values, 0.18, "tab:orange", "V_dual(h, s)"),
    ]:
        data = [s.samples(values(s)) for s in spreads]
        spread = [np.ptp(d) > 1e-9 for d in data]
        parts = ax.violinplot(
            [d for d, keep in zip(data, spread, strict=True) if keep],
            positions=[p + offset for p, keep in zip(x, spread, strict=True) if keep],
            widths=0.32,
            showextrema=False,
        ) if any(spread) else {"bodies": []}  # fmt: skip
        for body in parts["bodies"]:
            body.set_facecolor(color)
            body.set_alpha(0.5)
        ax.scatter(
            np.repeat(x + offset, [len(np.unique(values(s))) for s in spreads]),
            np.concatenate([np.unique(values(s)) for s in spreads]),
            s=8, color=color, label=name, zorder=3,
        )  # fmt: skip
    ax.hlines([s.history_value for s in spreads], x - 0.4, x + 0.4, color="black", label="V(h)")
    ax.set_xticks(x, [s.label for s in spreads], fontsize=7, rotation=20)
    ax.set_ylabel("value")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


def tiger_spreads(beta: float = 0.5, max_len: int = 2) -> list[ValueSpread]:
    """Exact spreads on the Tiger POMDP, one per distinct (belief, values) history.

    Histories that give the same belief and values as an earlier one (e.g. the mirror image of
    a listen) are left out, so every violin is a different case.
    """
    out, seen = [], set()
    names = {0: "L", 1: "OL", 2: "OR"}
    for history in tiger.histories(max_len):
        steps = tiger.HORIZON - len(history)
        b = tiger.belief(history)
        values = [tiger.oracle_value(history, s, steps) for s in tiger.STATES]
        key = (round(max(b), 9), round(max(values), 6), round(min(values), 6), steps)
        if key in seen:
            continue
        seen.add(key)
        label = " ".join(f"{names[a]}{'lr'[o]}" for a, o in history) or "(start)"
        out.append(ValueSpread(label, values, b, tiger.history_value(history, steps), beta))
    return out


def load_two_critic_run(run_dir: str | Path):
    """``(config, agent)`` of a run's checkpoint, checked to hold both ``V(h, s)`` and ``V(h)``.

    Raises:
        CheckpointError: no readable checkpoint in ``run_dir``.
        ValueError: the run's method lacks one of the two critics.
    """
    state = load_checkpoint(str(run_dir))
    config = TrainConfig.from_record(state["config"])
    agent = build_agent(config)
    if agent.oracle_critic is None or agent.standard_critic is None or config.algo == "dcrl_state":
        raise ValueError(f"{run_dir} ({config.algo}) does not have both V(h, s) and V(h)")
    agent.loss.load_state_dict(state["loss"])
    return config, agent


def _values(critic, batch, key: str) -> torch.Tensor:
    """``[rows, steps]``: ``critic``'s value at every step of each of ``batch``'s sequences."""
    from torchrl.modules import set_recurrent_mode

    with set_recurrent_mode(True):
        return critic(batch.select(*critic.in_keys, strict=False).clone())[key][..., 0]


def _spread(label, oracle, standard, sequence, batch, beta: float, extra: dict) -> ValueSpread:
    """``V(h, s)`` at the last step of each of ``batch``'s rows, ``V(h)`` of ``sequence``'s."""
    values = _values(oracle, batch, "oracle_value")[:, -1].tolist()
    history = float(_values(standard, sequence, "standard_value")[0, -1])
    return ValueSpread(label, values, [1.0] * len(values), history, beta, extra=extra)


def _replay(env_id: str, view: int, start: tuple[int, int, int], actions: Sequence[int]):
    """Observations (image, direction) and full grids along ``actions`` from a given start."""
    import gymnasium as gym

    env = gym.make(env_id, agent_view_size=view).unwrapped
    env.reset(seed=0)
    x, y, d = start
    env.agent_pos, env.agent_dir = np.array((x, y)), d
    obs = env.gen_obs()
    observations, grids = [(obs["image"].copy(), obs["direction"])], [encode_full_grid(env)]
    for a in actions:
        obs, _, terminated, truncated, _ = env.step(int(a))
        observations.append((obs["image"].copy(), obs["direction"]))
        grids.append(encode_full_grid(env))
        if terminated or truncated:
            break
    env.close()
    return observations, grids


def _starts(env_id: str, view: int) -> list[tuple[int, int, int]]:
    import gymnasium as gym

    env = gym.make(env_id, agent_view_size=view).unwrapped
    env.reset(seed=0)
    cells = [
        (x, y, d)
        for x in range(env.width)
        for y in range(env.height)
        if env.grid.get(x, y) is None
        for d in range(4)
    ]
    env.close()
    return cells


@torch.no_grad()
def minigrid_spreads(
    run_dir: str | Path,
    *,
    histories: int = 8,
    episodes: int = 20,
    seed: int = 0,
    max_steps: int = 40,
) -> list[ValueSpread]:
    """Spreads of a trained two-critic run on an ``Empty`` MiniGrid, states by enumeration.

    Plays the run's actor (sampling) for ``episodes`` episodes; for every prefix of each, every
    start (cell, heading) of the grid is replayed with the prefix's actions and kept if it
    reproduces all of its observations. Returns the ``histories`` most ambiguous distinct
    prefixes (most consistent states; at most two per episode); each one's
    ``extra["consistent_state_counts"]`` lists the count of every prefix examined.

    Args:
        run_dir: a run with both critics (``--algo dcrl``, ``dcrl_noclip``) on an
            ``MiniGrid-Empty*`` env, whose only hidden variable is the start.
        histories: how many histories to return.
        episodes: how many episodes to draw them from.
        seed: seed of the episodes.
        max_steps: longest prefix considered.

    Raises:
        ValueError: the run lacks a critic or is not on an Empty MiniGrid.
    """
    from torchrl.envs import ExplorationType, set_exploration_type

    config, agent = load_two_critic_run(run_dir)
    if not config.env.startswith("MiniGrid-Empty"):
        raise ValueError(f"minigrid_spreads enumerates starts of Empty grids, not {config.env}")
    oracle, standard = agent.oracle_critic, agent.standard_critic
    view, beta = config.agent_view_size, config.beta
    heading = "direction" in agent.actor.in_keys  # a history holds only what the actor reads
    starts = _starts(config.env, view)
    env = make_env(config.env, num_envs=1, seed=seed, agent_view_size=view)
    env.append_transform(recurrent_primers(agent.actor))
    torch.manual_seed(seed)
    candidates = []  # (number of consistent states, episode, t, rollout, their full grids)
    sizes = []
    for episode in range(episodes):
        td = env.reset()
        sim = simulator_of(env.base_env).envs[0].unwrapped
        true_start = (*map(int, sim.agent_pos), int(sim.agent_dir))
        with set_exploration_type(ExplorationType.RANDOM):
            rollout = env.rollout(max_steps, agent.actor, auto_reset=False, tensordict=td)
        actions = rollout["action"].argmax(-1)[0].tolist()
        truth, true_grids = _replay(config.env, view, true_start, actions)
        # the replay must show what the TorchRL env showed the agent, and its states
        shown = rollout["observation"][0].numpy(), rollout["state"][0].numpy()
        for t in range(len(actions)):
            if not (np.array_equal(truth[t][0], shown[0][t]) and
                    np.array_equal(true_grids[t], shown[1][t])):  # fmt: skip
                raise RuntimeError(f"the replay of episode {episode} departs at step {t}")
        replays = [_replay(config.env, view, start, actions) for start in starts]
        for t in range(len(actions)):
            alive = [
                grids[t]
                for observations, grids in replays
                if len(observations) > t
                and all(
                    np.array_equal(o[0], g[0]) and (o[1] == g[1] or not heading)
                    for o, g in zip(observations[: t + 1], truth[: t + 1], strict=True)
                )
            ]
            if not any(np.array_equal(g, true_grids[t]) for g in alive):
                raise RuntimeError(f"the true state of episode {episode}, step {t} was lost")
            sizes.append(len(alive))
            key = (tuple(actions[:t]), rollout["observation"][0, : t + 1].numpy().tobytes())
            candidates.append((len(alive), episode, t, rollout, alive, key))
    # the most ambiguous histories, at most two per episode
    candidates.sort(key=lambda c: (-c[0], c[1], c[2]))
    chosen, per_episode, seen = [], {}, set()
    for candidate in candidates:  # distinct histories only (many episodes start alike)
        episode, key = candidate[1], candidate[5]
        if per_episode.get(episode, 0) < 2 and len(chosen) < histories and key not in seen:
            chosen.append(candidate)
            seen.add(key)
            per_episode[episode] = per_episode.get(episode, 0) + 1
    out: list[ValueSpread] = []
    for n, episode, t, rollout, alive, _ in chosen:
        sequence = rollout[:, : t + 1]
        batch = sequence.expand(n, t + 1).clone()
        batch["state"][:, t] = torch.as_tensor(np.stack(alive))
        extra = {"states": n, "consistent_state_counts": sizes}
        out.append(_spread(f"ep{episode} t={t}", oracle, standard, sequence, batch, beta, extra))
    env.close()
    return out


BANDIT_STEPS = (0, 2, 5, 10, 20, 50, 100, 199)
"""The history lengths :func:`bandit_spreads` looks at (MultiarmedBanditEasy: 200 steps)."""


def bandit_posterior(observations: np.ndarray, arms: int) -> tuple[np.ndarray, np.ndarray]:
    """Payouts and misses per arm shown by a MultiarmedBandit history, from what the actor read.

    Args:
        observations: ``[t + 1, 2 + arms]``: each step's one-hot of "the last pull paid" and
            one-hot of the arm pulled (zeros at the first step, which follows no pull).
        arms: how many arms the bandit has.

    Returns:
        ``(paid, unpaid)`` per arm: the posterior of each arm's probability is
        ``Beta(1 + paid, 1 + unpaid)``.
    """
    pulls = observations[1:]  # step j shows the outcome of the pull at j - 1
    if pulls.shape[-1] != 2 + arms or (len(pulls) and not (pulls[:, 2:].sum(1) == 1).all()):
        raise ValueError(
            f"expected [steps, 2 + {arms}] observations with one pulled arm each, got "
            f"shape {tuple(observations.shape)}"
        )
    arm, paid = pulls[:, 2:].argmax(1), pulls[:, 1] > 0.5
    return (
        np.bincount(arm[paid], minlength=arms).astype(float),
        np.bincount(arm[~paid], minlength=arms).astype(float),
    )


@torch.no_grad()
def bandit_spreads(
    run_dir: str | Path,
    *,
    samples: int = 256,
    steps: Sequence[int] = BANDIT_STEPS,
    seed: int = 0,
) -> list[ValueSpread]:
    """Spreads of a trained two-critic run on MultiarmedBandit, states from the exact posterior.

    Plays one episode with the run's actor (sampling). At each of ``steps``, ``samples`` arm
    probabilities are drawn from the posterior the history allows (:func:`bandit_posterior`)
    and the oracle critic reads the history with the drawn state at every step so far (the
    state does not change within an episode), giving ``V(h, s)`` per draw. Each spread's
    ``extra`` also holds ``td_var``, the variance over the same draws of the oracle's one-step
    TD error ``r + gamma V(h', s) - V(h, s)`` at that step (the part of UAAC's advantage that
    the state moves; not at the episode's last step), and ``episode_td_var``, the variance of
    that TD error with the true state over the episode's steps.

    Args:
        run_dir: a run with both critics on a ``popgym-MultiarmedBandit*`` env, trained with
            the previous action observed (``--previous-action auto`` or ``on``).
        samples: draws from the posterior per history.
        steps: the history lengths (steps into the episode) to look at.
        seed: seed of the episode and of the draws.

    Raises:
        ValueError: the run lacks a critic, is not on a MultiarmedBandit or does not observe
            the arm it pulled.
    """
    from torchrl.envs import ExplorationType, set_exploration_type

    config, agent = load_two_critic_run(run_dir)
    if "MultiarmedBandit" not in config.env:
        raise ValueError(f"bandit_spreads samples arm probabilities, not states of {config.env}")
    if config.previous_action == "off":
        raise ValueError(f"{run_dir} was trained with --previous-action off: no pulls to count")
    oracle, standard = agent.oracle_critic, agent.standard_critic
    env = make_env(config.env, num_envs=1, seed=seed, **env_kwargs(config))
    env.append_transform(recurrent_primers(agent.actor))
    torch.manual_seed(seed)
    with set_exploration_type(ExplorationType.RANDOM):
        rollout = env.rollout(max(steps) + 1, agent.actor, auto_reset=False, tensordict=env.reset())
    env.close()
    true_state = rollout["state"][0]
    if not (true_state == true_state[0]).all():
        raise RuntimeError("the bandit's state changed within the episode")
    arms, length = true_state.shape[-1], rollout.shape[1]
    observations = rollout["observation"][0].numpy()
    reward = rollout["next", "reward"][0, :, 0]
    # the one-step TD error of the oracle critic with the true state, over the whole episode
    true_values = _values(oracle, rollout, "oracle_value")[0]
    td = reward[:-1] + config.gamma * true_values[1:] - true_values[:-1]
    history_values = _values(standard, rollout, "standard_value")[0]  # V(h_t) at every t
    rng = np.random.default_rng(seed)
    out: list[ValueSpread] = []
    for t in (t for t in steps if t < length):
        paid, unpaid = bandit_posterior(observations[: t + 1], arms)
        drawn = rng.beta(1 + paid, 1 + unpaid, size=(samples, arms)).astype(np.float32)
        ahead = min(t + 2, length)  # one step past t, for the TD error at t
        batch = rollout[:, :ahead].expand(samples, ahead).clone()
        batch["state"] = torch.as_tensor(drawn)[:, None].expand(samples, ahead, arms).clone()
        v = _values(oracle, batch, "oracle_value")  # V(h_t, s) per draw, and at t + 1
        extra = {"pulls": t, "paid": paid, "unpaid": unpaid, "episode_td_var": float(td.var())}
        if ahead > t + 1:  # how much the TD error at t spreads over the same states
            extra["td_var"] = float((reward[t] + config.gamma * v[:, t + 1] - v[:, t]).var())
        values, history = v[:, t].tolist(), float(history_values[t])
        out.append(ValueSpread(f"t={t}", values, [1.0] * samples, history, config.beta, extra))
    return out
