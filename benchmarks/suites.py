"""The reproduction suites: which games, methods, budgets and recipe defaults each one runs.

Definitions only: :mod:`records` says where a suite's runs live, :mod:`report` what is made of
them, and ``suite.py`` runs and reports them from the command line.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

from torchrl_dcrl.training import a2c_defaults, ppo_defaults
from torchrl_dcrl.training.defaults import control_defaults
from torchrl_dcrl.training.sweep import SweepRun

A2C_GAMES = [
    "MiniGrid-Empty-Random-6x6-v0",
    "MiniGrid-DoorKey-5x5-v0",
    "MiniGrid-DoorKey-6x6-v0",
    "MiniGrid-LavaGapS5-v0",
    "MiniGrid-SimpleCrossingS9N1-v0",
    "MiniGrid-KeyCorridorS3R1-v0",
    "MiniGrid-MemoryS7-v0",
    "MiniGrid-Unlock-v0",
]
PPO_GAMES = [
    "MiniGrid-DoorKey-6x6-v0",
    "MiniGrid-KeyCorridorS3R1-v0",
    "MiniGrid-SimpleCrossingS9N1-v0",
    "MiniGrid-MemoryS7-v0",
]
#: docs/distributed.md's stand-in for the paper's 27 games: four games whose reward depends on
#: the text mission, which no network here reads (GoToDoor-5x5, GoToObject-6x6-N2, Fetch-5x5-N2,
#: PutNear-6x6-N2), are replaced by Empty-5x5, Empty-Random-5x5, Dynamic-Obstacles-8x8, MemoryS11
GAMES_27 = [
    *A2C_GAMES,
    "MiniGrid-Empty-8x8-v0",
    "MiniGrid-DoorKey-8x8-v0",
    "MiniGrid-LavaGapS6-v0",
    "MiniGrid-LavaGapS7-v0",
    "MiniGrid-SimpleCrossingS9N2-v0",
    "MiniGrid-LavaCrossingS9N1-v0",
    "MiniGrid-KeyCorridorS3R2-v0",
    "MiniGrid-MemoryS9-v0",
    "MiniGrid-UnlockPickup-v0",
    "MiniGrid-FourRooms-v0",
    "MiniGrid-MultiRoom-N2-S4-v0",
    "MiniGrid-RedBlueDoors-6x6-v0",
    "MiniGrid-Dynamic-Obstacles-5x5-v0",
    "MiniGrid-DistShift1-v0",
    "MiniGrid-ObstructedMaze-1Dl-v0",
    "MiniGrid-Empty-5x5-v0",
    "MiniGrid-Empty-Random-5x5-v0",
    "MiniGrid-Dynamic-Obstacles-8x8-v0",
    "MiniGrid-MemoryS11-v0",
]
#: POPGym at Easy (issue 18): the four the issue names (StatelessCartPole is POPGym 1.0.7's
#: PositionOnlyCartPole), then RepeatFirst and VelocityOnlyCartpole, which the POPGym paper's
#: recurrent (GRU, LSTM) baselines learn (Morad et al., 2023, appendix tables), then two spares,
#: NoisyPositionOnlyCartPole and MultiarmedBandit; ``--suite popgym_probe`` runs the recurrent
#: baseline on each (one seed) and the suite takes six of them
POPGYM_CANDIDATES = [
    "popgym-RepeatPreviousEasy-v0",
    "popgym-CountRecallEasy-v0",
    "popgym-AutoencodeEasy-v0",
    "popgym-PositionOnlyCartPoleEasy-v0",
    "popgym-RepeatFirstEasy-v0",
    "popgym-VelocityOnlyCartpoleEasy-v0",
    "popgym-NoisyPositionOnlyCartPoleEasy-v0",
    "popgym-MultiarmedBanditEasy-v0",
]
#: the popgym suite's envs, chosen by ``popgym_probe`` (seed 0, 1e6 frames, popgym_defaults,
#: commit 399000f; MMER): the four the issue names, RepeatPrevious (1.00) and PositionOnlyCartPole
#: (1.00), solved, CountRecall (-0.20, from -0.93) and Autoencode (-0.42, from -0.52), learned in
#: part, and the two spares with room left, NoisyPositionOnlyCartPole (0.63) and MultiarmedBandit
#: (0.51). RepeatFirst and VelocityOnlyCartpole (1.00 each, 0.8 reached by 120k frames) are left
#: out: solved as early as their siblings RepeatPrevious and PositionOnlyCartPole, they could show
#: a difference in speed only, on the same kind of memory
POPGYM_GAMES = [
    "popgym-RepeatPreviousEasy-v0",
    "popgym-CountRecallEasy-v0",
    "popgym-AutoencodeEasy-v0",
    "popgym-PositionOnlyCartPoleEasy-v0",
    "popgym-NoisyPositionOnlyCartPoleEasy-v0",
    "popgym-MultiarmedBanditEasy-v0",
]


def popgym_defaults(**overrides: object) -> dict[str, object]:
    """The PPO recipe's defaults with the advantage standardized per minibatch (CleanRL's, SB3's).

    POPGym scales every episode's return into [-1, 1], so a step pays about 1/length: against
    advantages that small, the entropy bonus of 0.01 (set for MiniGrid's terminal reward of ~1)
    keeps the policy near uniform. Standardized advantages give the bonus the same weight
    whatever the reward's scale. Measured (docs/results/popgym.md; recurrent, seed 0, one
    change each): CountRecall's MMER is -0.84 over 5e5 frames at the defaults, -0.84 with
    128-step BPTT slices, -0.47 without the bonus and -0.45 standardized; over 1e6 frames
    without the bonus RepeatPrevious solves the task (MMER 1.00) and then collapses to a
    deterministic wrong policy (-0.51 at the end, entropy 0.00), standardized it holds 0.94 or
    more from 2e5 frames on and ends at 1.00.
    """
    return ppo_defaults(**{"normalize_advantage": True, **overrides})


#: MiniWorld candidates (issue 18): WallGap (the paper's) and the tasks a recurrent PPO agent can
#: plausibly learn in a few 1e5 frames; ``--suite miniworld_probe`` runs the recurrent baseline on
#: each, and the suite takes WallGap and the three it learns best
MINIWORLD_CANDIDATES = [
    "MiniWorld-WallGap-v0",
    "MiniWorld-Hallway-v0",
    "MiniWorld-OneRoom-v0",
    "MiniWorld-TMazeLeft-v0",
    "MiniWorld-YMazeLeft-v0",
    "MiniWorld-FourRooms-v0",
]
#: MiniWorld at this machine's scale: a quarter of MiniWorld's 60x80 pixels. Measured on a quiet
#: machine (benchmarks/miniworld_throughput.py, commit 3c0246d; WallGap, top view, PPO, 16 envs):
#: one run on one thread trains at 160 (dcrl) to 214 (recurrent) frames/s, two side by side at
#: 407-548 together, one run with two collector workers at 215-271: the suites run two at once
MINIWORLD_INPUT = {"obs_size": "30x40", "miniworld_state": "top_view"}
#: issue 18's budget, about 6 core-hours for the 42 runs at ~480 frames/s on 2 cores: 120k frames
#: each (about 9 min of wall time per pair of runs)
MINIWORLD_FRAMES = 120_000
#: the miniworld suite's tasks: WallGap and the three candidates the recurrent baseline learns
#: fastest in ``miniworld_probe`` (seed 0, 120k frames, commit a84c6e6; learning speed, the mean
#: height of the training curve): Hallway 0.85 and OneRoom 0.79 (both learned, training return
#: 0.95 and 0.90), FourRooms 0.15 (partly, 0.23); TMazeLeft (0.04) and YMazeLeft (0.03) are not
#: learned at all. WallGap, the paper's task, is kept although the probe barely learns it (0.07)
MINIWORLD_GAMES = [
    "MiniWorld-WallGap-v0",
    "MiniWorld-Hallway-v0",
    "MiniWorld-OneRoom-v0",
    "MiniWorld-FourRooms-v0",
]
#: continuous control under partial observability (issue 33): ``--suite control_probe`` runs
#: the memoryless and the recurrent baseline on the issue's three tasks (one seed, 3e5 frames:
#: a first look at this machine's speed and at whether memory matters) before the suite
CONTROL_CANDIDATES = ["Pendulum-P-v1", "HalfCheetah-V-v5", "Hopper-P-v5"]
CONTROL_PROBE_FRAMES = 300_000
CONTROL_GAMES = ["Pendulum-P-v1", "HalfCheetah-V-v5", "Hopper-P-v5"]
#: the memoryless baseline: the recurrent actor-critic with a Linear + Tanh in each LSTM's place
MEMORYLESS = {"algo": "recurrent", "memory": "none"}
CONTROL_FRAMES = 1_000_000
#: POPGym's MMER (max-mean episodic reward): the mean episodic return over each window of this many
#: frames, maximized over training; 65,536 is the train batch of POPGym's PPO, its "epoch"
MMER_WINDOW = 65_536
#: the paper's figures a suite answers (../shared/DCRL.md, the rebuttal table: the mean return
#: over its MiniGrid games, 5 seeds, mean +- std over seeds): suite -> (the paper's column, the
#: metric of :func:`report.metrics_of` that answers it, the frames it is read at, {method:
#: (mean, std)})
PAPER = {
    "paper_27": (
        "A2C 1e5",
        "training return",
        100_000,
        {
            "recurrent": (0.32, 0.13),
            "aac": (0.26, 0.10),
            "uaac": (0.31, 0.08),
            "dcrl": (0.63, 0.07),
        },
    ),
    "paper_ppo": (
        "PPO 1e5",
        "return at 100,000 frames",
        100_000,
        {
            "recurrent": (0.26, 0.07),
            "aac": (0.27, 0.08),
            "uaac": (0.28, 0.10),
            "dcrl": (0.47, 0.08),
        },
    ),
}
#: suites whose runs are also read at an earlier frame count: the paper's PPO table has a
#: 1e5-frame column beside its 1e6 one, answered here from the same 5e5-frame runs
EARLY = {"paper_ppo": 100_000, "ppo": 100_000}
DEFAULT_VIEW = 3
BETAS = {"beta1-5": 0.2, "beta1-3": 1 / 3, "beta1-2": 0.5, "beta2-3": 2 / 3, "beta4-5": 0.8}

#: the paper's input: the image alone (the DCRL authors' networks never read MiniGrid's heading)
IMAGE_ONLY = {"observation_keys": "observation"}
A2C_METHODS = {
    **{a: {"algo": a} for a in ("recurrent", "aac", "uaac", "oracle_guiding", "dcrl")},
    # issue 7: the adaptive beta against the constant 1/2 of "dcrl", same seeds/frames
    "dcrl_adaptive": {"algo": "dcrl", "beta_schedule": "adaptive"},
}
ABLATIONS = {
    **{n: {"algo": "dcrl", "beta": b} for n, b in BETAS.items()},
    "dcrl_noclip": {"algo": "dcrl_noclip"},
    "dcrl_state": {"algo": "dcrl_state"},
    "dcrl_adaptive": {"algo": "dcrl", "beta_schedule": "adaptive"},
    "std_critic_only": {"algo": "recurrent"},
    "orc_critic_only": {"algo": "uaac"},
}


def image_only(methods: dict[str, dict]) -> dict[str, dict]:
    """``methods`` with every network reading the image only, as in the paper."""
    return {name: {**overrides, **IMAGE_ONLY} for name, overrides in methods.items()}


class Suite(NamedTuple):
    """One reproduction suite: a recipe's defaults, a budget, games, and methods to run."""

    #: the recipe's defaults (``a2c_defaults``, ``ppo_defaults``, :func:`popgym_defaults`)
    defaults: Callable[..., dict[str, object]]
    #: frames per run
    frames: int
    games: list[str]
    #: method name -> config overrides (``algo`` and any other field)
    methods: dict[str, dict[str, object]]


#: issue 31's tuning budget, the same for every method: the four input conditionings that cross
#: the two parts of the input fix (docs/algorithm.md, decision 14): integer codes scaled to
#: [0, 1] or fed raw, and every encoder's embedding with or without its LayerNorm. scale_layer is
#: the recipes' default, raw_none the DCRL authors' networks
CONDITIONINGS = {
    "scale_layer": {"grid_coding": "scale", "embedding_norm": "layer"},
    "scale_none": {"grid_coding": "scale", "embedding_norm": "none"},
    "raw_layer": {"grid_coding": "raw", "embedding_norm": "layer"},
    "raw_none": {"grid_coding": "raw", "embedding_norm": "none"},
}
#: the methods of the paper's A2C protocol (paper_a2c without the adaptive beta, a DCRL variant)
TUNED_METHODS = ("recurrent", "aac", "uaac", "oracle_guiding", "dcrl")
#: the games each method's conditioning is chosen on: three of paper_27's where some method
#: learns at 1e5 frames and DCRL leads (docs/results/paper_27.md), so that the choice gives the
#: baselines their best chance where they lose; the other 24 games (DistShift1, the other game
#: that carries DCRL's margin, among them) confirm the choice
TUNING_GAMES = [
    "MiniGrid-DoorKey-5x5-v0",
    "MiniGrid-LavaGapS6-v0",
    "MiniGrid-MultiRoom-N2-S4-v0",
]
#: each method's own conditioning, as benchmarks/tuning.py's rule chose it on TUNING_GAMES from
#: paper_tuning's 180 runs (docs/results/fair_baselines.md; a test checks it against the records)
TUNED = {
    "recurrent": "scale_none",
    "aac": "raw_layer",
    "uaac": "raw_layer",
    "oracle_guiding": "raw_layer",
    "dcrl": "scale_layer",  # raw_layer 0.865 against 0.851: within the rule's 0.02
}
#: paper_27's methods
PAPER_27_METHODS = ("recurrent", "aac", "uaac", "dcrl")
#: paper_27's games with the tuning games last, so that a partial paper_27_tuned covers the
#: games the choice was not made on first
HELD_OUT_FIRST = [g for g in GAMES_27 if g not in TUNING_GAMES] + TUNING_GAMES


def tuned(method: str) -> dict[str, object]:
    """``method``'s overrides at its :data:`TUNED` conditioning (none at the default)."""
    choice = TUNED[method]
    return {"algo": method, **({} if choice == "scale_layer" else CONDITIONINGS[choice])}


#: issue 40 item 1: grid worlds outside every list used so far (paper_27's 27 games, the tuning
#: games, the a2c/ppo suites'), to find games that tell methods apart at A2C 1e5 frames. MiniGrid:
#: the siblings of the games that discriminated in paper_27 (DistShift1, Dynamic-Obstacles,
#: LavaGap/LavaCrossing, MultiRoom) and of those learned by all (Empty-16x16, larger than the
#: four saturated Empty games); Memory (at chance in paper_27), KeyCorridor S3R3+, ObstructedMaze
#: and the mission games are left out. BabyAI: every level whose mission is one fixed sentence
#: over 30 resets (no network reads the text, so a level whose goal changes with it cannot be
#: learned by any method; checked when the list was made). docs/results/when_dcrl_pays.md
#: pre-registers how the probe's runs choose the study's games
PAYS_CANDIDATES = [
    "MiniGrid-DistShift2-v0",
    "MiniGrid-Dynamic-Obstacles-6x6-v0",
    "MiniGrid-Dynamic-Obstacles-Random-5x5-v0",
    "MiniGrid-Dynamic-Obstacles-Random-6x6-v0",
    "MiniGrid-LavaCrossingS9N2-v0",
    "MiniGrid-SimpleCrossingS9N3-v0",
    "MiniGrid-RedBlueDoors-8x8-v0",
    "MiniGrid-Empty-16x16-v0",
    "MiniGrid-MultiRoom-N4-S5-v0",
    "BabyAI-GoToRedBallGrey-v0",
    "BabyAI-GoToRedBallNoDists-v0",
    "BabyAI-GoToRedBall-v0",
    "BabyAI-OpenRedDoor-v0",
    "BabyAI-OneRoomS8-v0",
    "BabyAI-UnlockLocal-v0",
    "BabyAI-KeyInBox-v0",
    "BabyAI-OpenRedBlueDoors-v0",
]
#: the probe's methods: DCRL and UAAC at the default conditioning (issue 40: "a cheap probe")
PAYS_PROBE_METHODS = ("uaac", "dcrl")
#: issue 40 part 2 onward: the probed games that discriminate, as benchmarks/pays.py's
#: pre-registered rule picks them from pays_probe's records once every candidate is probed (a
#: test checks the list against the records; empty until then), then DistShift1
PAYS_GAMES: list[str] = [
    "MiniGrid-Dynamic-Obstacles-Random-5x5-v0",
    "MiniGrid-Dynamic-Obstacles-Random-6x6-v0",
    "BabyAI-GoToRedBallNoDists-v0",
    "BabyAI-GoToRedBall-v0",
    "BabyAI-OneRoomS8-v0",
]
PAYS_KNOWN = ["MiniGrid-DistShift1-v0"]
#: fewer than 6 discriminate at 1e5, so part 1's tier 2: the candidates whose best 1e5 run
#: reached 0.05 but not 0.3, probed at 3e5 frames (``pays_probe_3e5``; a test checks the list)
PAYS_TIER2 = ["MiniGrid-RedBlueDoors-8x8-v0", "BabyAI-OpenRedBlueDoors-v0"]
#: the tier-2 games that discriminate at 3e5 frames (benchmarks/pays.py's rule on
#: pays_probe_3e5's records; a test checks the list; empty until the tier-2 probe is done):
#: part 2 studies them at 3e5 (``pays_conditioning_3e5``), parts 3-4 do not
PAYS_GAMES_3E5: list[str] = []
#: part 2's methods, each under each of the four conditionings
PAYS_METHODS = ("recurrent", "aac", "uaac", "dcrl")
#: part 3: each dial's levels beyond the neutral one (``--state-dial <dial>=<level>``; the
#: neutral level hands the networks the default's input, so it is the default's run)
DIAL_LEVELS = {
    "noise": (0.1, 0.3, 1.0),
    "distractors": (8, 32, 128),
    "scale": (3, 10, 30),
    "mask": (0.25, 0.5, 0.75),
}
#: part 3's games, chosen from the probe by benchmarks/pays.py (``dial_games``; a test checks
#: them against the records); empty until the probe is done
PAYS_DIAL_GAMES: list[str] = [
    "BabyAI-GoToRedBallNoDists-v0",
    "BabyAI-OneRoomS8-v0",
    "MiniGrid-Dynamic-Obstacles-Random-5x5-v0",
]
#: part 3's and part 4's methods
PAYS_PAIR = ("uaac", "dcrl")
#: part 4's Tiger dial: the listening accuracy, from an ear that says nothing to a perfect one
TIGER_ACCURACIES = (0.5, 0.6, 0.7, 0.85, 1.0)
TIGER_GAMES = [f"Tiger-{a}-v0" for a in TIGER_ACCURACIES]


def conditioning_methods() -> dict[str, dict]:
    """Part 2's cells: each of its methods under each conditioning, the image only."""
    return image_only(
        {f"{a}-{c}": {"algo": a, **o} for a in PAYS_METHODS for c, o in CONDITIONINGS.items()}
    )


#: part 3's dials that run under a conditioning other than the default, and that
#: conditioning: the state encoder's LayerNorm undoes a scale (at initialization exactly,
#: tests/test_dials.py), so the scale dial runs without it, from ``scale_none``'s cells up
DIAL_CONDITIONING = {"scale": "scale_none"}


def dial_neutral(method: str, dial: str) -> str:
    """The cell of ``method`` at ``dial``'s neutral level: the default's run, or the run of
    the dial's conditioning (:data:`DIAL_CONDITIONING`)."""
    return f"{method}-{DIAL_CONDITIONING[dial]}" if dial in DIAL_CONDITIONING else method


def dial_methods() -> dict[str, dict]:
    """Part 3's cells: DCRL and UAAC at each dial's neutral level (:func:`dial_neutral`), and
    at its every other level."""
    return {
        **{m: {"algo": m} for m in PAYS_PAIR},
        **{
            f"{m}-{c}": {"algo": m, **CONDITIONINGS[c]}
            for m in PAYS_PAIR
            for c in sorted(set(DIAL_CONDITIONING.values()))
        },
        **{
            f"{m}-{dial}={level}": {
                "algo": m,
                "state_dial": f"{dial}={level}",
                **CONDITIONINGS.get(DIAL_CONDITIONING.get(dial, ""), {}),
            }
            for m in PAYS_PAIR
            for dial, levels in DIAL_LEVELS.items()
            for level in levels
        },
    }


#: issue 42: each shared layout of ``--trunks`` beside the separate networks of its method
#: (docs/results/trunks.md); the separate cells are the suites' own runs (:data:`SHARED`)
TRUNK_LAYOUTS = {
    "dcrl-critics": {"algo": "dcrl", "trunks": "critics"},
    "dcrl-all": {"algo": "dcrl", "trunks": "all"},
    "uaac-all": {"algo": "uaac", "trunks": "all"},
}
TRUNK_METHODS = {"dcrl": {"algo": "dcrl"}, "uaac": {"algo": "uaac"}, **TRUNK_LAYOUTS}
#: the one-change cell on DoorKey-5x5: DCRL `all` at critic_coeff 0.25 (docs/results/trunks.md)
TRUNK_ONE_CHANGE = "dcrl-all-critic0.25"
#: the second: DCRL `all` at beta 0, the actor's advantage UAAC's, the V(h) head still trained
TRUNK_BETA0 = "dcrl-all-beta0"
#: the one-change cell on Hopper-P: DCRL `critics` with V(h)'s loss at half --critic-coeff
TRUNK_CONTROL_ONE_CHANGE = "dcrl-critics-vh0.5"
#: ... and `critics` rerun unchanged on the machine the change's runs trained on
TRUNK_CONTROL_RERUN = "dcrl-critics-rerun"
#: the seed count's fresh seeds (docs/results/trunks.md): seeds 0-4 formed its question
TRUNK_FRESH_SEEDS = tuple(range(5, 25))
#: the third one change on DoorKey-5x5: DCRL `all` with V(h)'s head detached from the trunk,
#: at seeds fresh again (the seed count's 5-24 formed its question)
TRUNK_DETACHED = "dcrl-all-detached"
TRUNK_DETACHED_LAYOUT = {**TRUNK_LAYOUTS["dcrl-all"], "detach_standard_head": True}
TRUNK_DETACH_SEEDS = tuple(range(25, 45))
#: the Hopper-P change's config: `critics` with V(h)'s loss at half --critic-coeff
TRUNK_HALVED_LAYOUT = {**TRUNK_LAYOUTS["dcrl-critics"], "standard_critic_weight": 0.5}
#: the two candidates (docs/results/trunks.md, "Two candidates"), each a layout with one change
TRUNK_CANDIDATES = {
    TRUNK_CONTROL_ONE_CHANGE: TRUNK_HALVED_LAYOUT,
    TRUNK_DETACHED: TRUNK_DETACHED_LAYOUT,
}
#: ... and each one's layout without its change
TRUNK_WITHOUT = {TRUNK_CONTROL_ONE_CHANGE: "dcrl-critics", TRUNK_DETACHED: "dcrl-all"}


#: suite -> its :class:`Suite`. The ``paper_*`` suites are the paper's protocol (issue 15): the
#: image only; the others observe the heading too
SUITES = {
    "paper_a2c": Suite(a2c_defaults, 100_000, A2C_GAMES, image_only(A2C_METHODS)),
    "paper_27": Suite(
        a2c_defaults,
        100_000,
        GAMES_27,
        image_only({a: {"algo": a} for a in ("recurrent", "aac", "uaac", "dcrl")}),
    ),
    # two games of paper_a2c that the state-reading methods learn at 1e5 frames without all
    # saturating: DoorKey-5x5 (returns 0.1-0.93 across methods and seeds) and LavaGapS5 (every
    # method ends near 0.91 but learning speeds differ by up to 0.12); the other six are
    # either solved by all early (Empty-Random-6x6) or by none (docs/results/paper_a2c.md)
    "paper_ablation": Suite(
        a2c_defaults,
        100_000,
        ["MiniGrid-DoorKey-5x5-v0", "MiniGrid-LavaGapS5-v0"],
        image_only(ABLATIONS),
    ),
    # the one-change check of the post-fix result: the same runs as paper_a2c's on two games,
    # with the networks of before the input fix (raw codes, no LayerNorm, one global clip)
    "paper_authors_nets": Suite(
        a2c_defaults,
        100_000,
        ["MiniGrid-DoorKey-5x5-v0", "MiniGrid-LavaGapS5-v0"],
        {
            name: {
                **overrides,
                "grid_coding": "raw",
                "embedding_norm": "none",
                "grad_clip": "global",
            }
            for name, overrides in image_only(
                {a: {"algo": a} for a in ("recurrent", "aac", "uaac", "dcrl")}
            ).items()
        },
    ),
    "paper_ppo": Suite(
        ppo_defaults,
        500_000,
        PPO_GAMES,
        image_only({a: {"algo": a} for a in ("recurrent", "uaac", "dcrl")}),
    ),
    # issue 18: the recurrent baseline alone, one seed, to choose the suites' envs
    "popgym_probe": Suite(
        popgym_defaults,
        1_000_000,
        POPGYM_CANDIDATES,
        {"recurrent": {"algo": "recurrent"}},
    ),
    # ... the same probe at the PPO recipe's own defaults (raw advantages), run first
    "popgym_probe_entropy": Suite(
        ppo_defaults,
        1_000_000,
        POPGYM_CANDIDATES,
        {"recurrent": {"algo": "recurrent"}},
    ),
    "popgym": Suite(
        popgym_defaults,
        1_000_000,
        POPGYM_GAMES,
        {a: {"algo": a} for a in ("recurrent", "uaac", "dcrl")},
    ),
    "miniworld_probe": Suite(
        ppo_defaults,
        MINIWORLD_FRAMES,
        MINIWORLD_CANDIDATES,
        {"recurrent": {"algo": "recurrent", **MINIWORLD_INPUT}},
    ),
    # issue 18 item 1: the oracle critic reads the overhead view (the paper's state)
    "miniworld": Suite(
        ppo_defaults,
        MINIWORLD_FRAMES,
        MINIWORLD_GAMES,
        {a: {"algo": a, **MINIWORLD_INPUT} for a in ("recurrent", "uaac", "dcrl")},
    ),
    # ... and on WallGap the agent's and objects' poses instead (the recurrent cell is the same
    # run as miniworld's: it reads no state)
    "miniworld_vector": Suite(
        ppo_defaults,
        MINIWORLD_FRAMES,
        ["MiniWorld-WallGap-v0"],
        {
            "recurrent": {"algo": "recurrent", **MINIWORLD_INPUT},
            **{
                f"{a}_vector": {"algo": a, **MINIWORLD_INPUT, "miniworld_state": "vector"}
                for a in ("uaac", "dcrl")
            },
        },
    ),
    "a2c": Suite(
        a2c_defaults,
        100_000,
        A2C_GAMES,
        A2C_METHODS,
    ),
    "ppo": Suite(
        ppo_defaults,
        500_000,
        PPO_GAMES,
        {a: {"algo": a} for a in ("recurrent", "uaac", "dcrl")},
    ),
    # issue 33: which control tasks separate memory from none at this machine's budget
    "control_probe": Suite(
        control_defaults,
        CONTROL_PROBE_FRAMES,
        CONTROL_CANDIDATES,
        {"memoryless": MEMORYLESS, "recurrent": {"algo": "recurrent"}},
    ),
    "control": Suite(
        control_defaults,
        CONTROL_FRAMES,
        CONTROL_GAMES,
        {"memoryless": MEMORYLESS, **{a: {"algo": a} for a in ("recurrent", "uaac", "dcrl")}},
    ),
    # issue 42: the shared trunks on paper_a2c's protocol and games, on popgym, on Hopper-P
    "trunks_a2c": Suite(a2c_defaults, 100_000, A2C_GAMES, image_only(TRUNK_METHODS)),
    "trunks_popgym": Suite(popgym_defaults, 1_000_000, POPGYM_GAMES, TRUNK_METHODS),
    "trunks_control": Suite(control_defaults, CONTROL_FRAMES, ["Hopper-P-v5"], TRUNK_METHODS),
    # ... and on the study games of docs/results/when_dcrl_pays.md (empty until the probe is done)
    "trunks_pays": Suite(a2c_defaults, 100_000, PAYS_GAMES, image_only(TRUNK_METHODS)),
    # the one changes on DoorKey-5x5 (docs/results/trunks.md): DCRL `all` with each of its two
    # value losses at half the weight, so that the shared trunk takes UAAC `all`'s total; and
    # at beta 0, the actor's advantage UAAC's with V(h)'s head still on the trunk
    "trunks_one_change": Suite(
        a2c_defaults,
        100_000,
        ["MiniGrid-DoorKey-5x5-v0"],
        image_only(
            {
                TRUNK_ONE_CHANGE: {**TRUNK_LAYOUTS["dcrl-all"], "critic_coeff": 0.25},
                TRUNK_BETA0: {**TRUNK_LAYOUTS["dcrl-all"], "beta": 0.0},
            }
        ),
    ),
    # the one change on Hopper-P (docs/results/trunks.md): DCRL `critics` with V(h)'s loss at
    # half its weight, so that the two losses shape the shared trunk about equally; beside it
    # the cells it is read against, trunks_control's `critics` and control's separate DCRL
    "trunks_control_one_change": Suite(
        control_defaults,
        CONTROL_FRAMES,
        ["Hopper-P-v5"],
        {
            "dcrl": {"algo": "dcrl"},
            "dcrl-critics": TRUNK_LAYOUTS["dcrl-critics"],
            TRUNK_CONTROL_ONE_CHANGE: TRUNK_HALVED_LAYOUT,
        },
    ),
    # the two candidates where they were not read (docs/results/trunks.md, "Two candidates"):
    # `all` detached on Hopper-P, beside control's separate DCRL and trunks_control's `all`;
    # both on POPGym, beside popgym's and trunks_popgym's cells
    "trunks_control_detached": Suite(
        control_defaults,
        CONTROL_FRAMES,
        ["Hopper-P-v5"],
        {
            "dcrl": {"algo": "dcrl"},
            "dcrl-all": TRUNK_LAYOUTS["dcrl-all"],
            TRUNK_DETACHED: TRUNK_DETACHED_LAYOUT,
        },
    ),
    "trunks_popgym_candidates": Suite(
        popgym_defaults,
        1_000_000,
        POPGYM_GAMES,
        {
            "dcrl": {"algo": "dcrl"},
            "dcrl-critics": TRUNK_LAYOUTS["dcrl-critics"],
            "dcrl-all": TRUNK_LAYOUTS["dcrl-all"],
            **TRUNK_CANDIDATES,
        },
    ),
    # the detached layout found on DoorKey-5x5, confirmed on games it was not found on
    # (docs/results/trunks.md): DCRL `all` with V(h)'s head detached, on trunks_a2c's and
    # trunks_pays' protocols and games, beside their DCRL separate and DCRL `all` cells; and
    # the same for `critics` with V(h)'s loss halved ("Two candidates"), beside `critics`
    **{
        f"{home}_{suffix}": Suite(
            a2c_defaults,
            100_000,
            games,
            image_only(
                {
                    "dcrl": {"algo": "dcrl"},
                    TRUNK_WITHOUT[cell]: TRUNK_LAYOUTS[TRUNK_WITHOUT[cell]],
                    cell: TRUNK_CANDIDATES[cell],
                }
            ),
        )
        for suffix, cell in (("detached", TRUNK_DETACHED), ("halved", TRUNK_CONTROL_ONE_CHANGE))
        for home, games in (("trunks_a2c", A2C_GAMES), ("trunks_pays", PAYS_GAMES))
    },
    # ... and `critics` itself again on the machine of the change's runs, to tell the change
    # from the machine (docs/results/trunks.md): the same config as trunks_control's cell
    "trunks_control_rerun": Suite(
        control_defaults,
        CONTROL_FRAMES,
        ["Hopper-P-v5"],
        {TRUNK_CONTROL_RERUN: TRUNK_LAYOUTS["dcrl-critics"]},
    ),
    # the seed count on DoorKey-5x5 (docs/results/trunks.md): fresh seeds 5-24 of DCRL `all`,
    # UAAC `all` and DCRL `all` at beta 0, each as its own suite runs it, in a tree of their
    # own so that the earlier readings' seeds 0-4 stay where they were read
    "trunks_doorkey": Suite(
        a2c_defaults,
        100_000,
        ["MiniGrid-DoorKey-5x5-v0"],
        image_only(
            {
                "dcrl-all": TRUNK_LAYOUTS["dcrl-all"],
                "uaac-all": TRUNK_LAYOUTS["uaac-all"],
                TRUNK_BETA0: {**TRUNK_LAYOUTS["dcrl-all"], "beta": 0.0},
            }
        ),
    ),
    # the third one change on DoorKey-5x5 (docs/results/trunks.md): DCRL `all` with and without
    # V(h)'s head detached from the shared trunk, at seeds of their own
    "trunks_doorkey_detach": Suite(
        a2c_defaults,
        100_000,
        ["MiniGrid-DoorKey-5x5-v0"],
        image_only(
            {
                "dcrl-all": TRUNK_LAYOUTS["dcrl-all"],
                TRUNK_DETACHED: TRUNK_DETACHED_LAYOUT,
            }
        ),
    ),
    # issue 31: the one-change runs of the recurrent baseline's image-only DoorKey-5x5, where it
    # learned with no seed of paper_a2c's 5: each part of the input fix undone on its own
    "recurrent_doorkey": Suite(
        a2c_defaults,
        100_000,
        ["MiniGrid-DoorKey-5x5-v0"],
        image_only(
            {
                "layernorm_relu": {"algo": "recurrent"},  # the default: Linear, LayerNorm, ReLU
                "no_layernorm": {"algo": "recurrent", "embedding_norm": "none"},
                "layernorm_no_relu": {"algo": "recurrent", "embedding_norm": "layer_linear"},
                "raw_codes": {"algo": "recurrent", "grid_coding": "raw"},
                "global_clip": {"algo": "recurrent", "grad_clip": "global"},
            }
        ),
    ),
    # ... and the default given three times the frames: slower, or unable?
    "recurrent_doorkey_3e5": Suite(
        a2c_defaults,
        300_000,
        ["MiniGrid-DoorKey-5x5-v0"],
        image_only({"layernorm_relu": {"algo": "recurrent"}}),
    ),
    # issue 31: each method under each conditioning, to choose each method's own
    "paper_tuning": Suite(
        a2c_defaults,
        100_000,
        TUNING_GAMES,
        image_only(
            {f"{a}-{c}": {"algo": a, **o} for a in TUNED_METHODS for c, o in CONDITIONINGS.items()}
        ),
    ),
    # issue 31: paper_27 with each method at its own conditioning (TUNED), to confirm the
    # choice, or not, on the 24 games it was not made on
    "paper_27_tuned": Suite(
        a2c_defaults, 100_000, HELD_OUT_FIRST, image_only({m: tuned(m) for m in PAPER_27_METHODS})
    ),
    # issue 40 item 1: which grid worlds tell methods apart (docs/results/when_dcrl_pays.md)
    "pays_probe": Suite(
        a2c_defaults,
        100_000,
        PAYS_CANDIDATES,
        image_only({a: {"algo": a} for a in PAYS_PROBE_METHODS}),
    ),
    # ... and its tier 2 at 3e5 frames (docs/results/when_dcrl_pays.md, part 1)
    "pays_probe_3e5": Suite(
        a2c_defaults,
        300_000,
        PAYS_TIER2,
        image_only({a: {"algo": a} for a in PAYS_PROBE_METHODS}),
    ),
    # issue 40 part 2: the four methods under the four conditionings on the study's games
    "pays_conditioning": Suite(
        a2c_defaults,
        100_000,
        PAYS_GAMES + PAYS_KNOWN,
        conditioning_methods(),
    ),
    # ... and on the tier-2 games at their 3e5 frames
    "pays_conditioning_3e5": Suite(
        a2c_defaults,
        300_000,
        PAYS_GAMES_3E5,
        conditioning_methods(),
    ),
    # issue 40 part 3: DCRL and UAAC along each dial of the state's quality
    "pays_dials": Suite(a2c_defaults, 100_000, PAYS_DIAL_GAMES, image_only(dial_methods())),
    # issue 40, beside part 3: the second one change on DistShift1, DCRL at beta 0.8 (the
    # paper's largest) with the state scaled by 10 under scale_none (against pays_dials's
    # dcrl-scale=10, beta 1/2)
    "pays_beta": Suite(
        a2c_defaults,
        100_000,
        ["MiniGrid-DistShift1-v0"],
        image_only(
            {
                "dcrl_beta4-5-scale=10": {
                    "algo": "dcrl",
                    "beta": BETAS["beta4-5"],
                    "state_dial": "scale=10",
                    **CONDITIONINGS["scale_none"],
                }
            }
        ),
    ),
    # issue 40, beside part 3: the third one change on DistShift1, DCRL without the clip
    # (constant beta 1/2) with the state scaled by 10 under scale_none (against pays_dials's
    # dcrl-scale=10, the clipped rule)
    "pays_noclip": Suite(
        a2c_defaults,
        100_000,
        ["MiniGrid-DistShift1-v0"],
        image_only(
            {
                "dcrl_noclip-scale=10": {
                    "algo": "dcrl_noclip",
                    "state_dial": "scale=10",
                    **CONDITIONINGS["scale_none"],
                }
            }
        ),
    ),
    # issue 40 part 4: the same games at the views 5 and 7 (a cell's own agent_view_size, so
    # each view has its own directory); view 3 is the default's run
    "pays_view": Suite(
        a2c_defaults,
        100_000,
        PAYS_DIAL_GAMES,
        image_only(
            {
                **{m: {"algo": m} for m in PAYS_PAIR},
                **{
                    f"{m}-view{v}": {"algo": m, "agent_view_size": v}
                    for m in PAYS_PAIR
                    for v in (5, 7)
                },
            }
        ),
    ),
    # issue 40 part 4: DCRL and UAAC on Tiger along its listening accuracy
    # (dcrl_noclip: the one-change cell of the diagnosis, DCRL without the clip on A_std > 0;
    # the pre-registered rule reads dcrl and uaac only)
    "pays_tiger": Suite(
        a2c_defaults,
        10_000,
        TIGER_GAMES,
        {m: {"algo": m} for m in (*PAYS_PAIR, "dcrl_noclip")},
    ),
    # ... and the same cells at 3e4 frames: does DCRL's collapse at the low accuracies last?
    # (a check made after the study's verdict, not part of its rule)
    "pays_tiger_3e4": Suite(
        a2c_defaults,
        30_000,
        TIGER_GAMES,
        {m: {"algo": m} for m in (*PAYS_PAIR, "dcrl_noclip")},
    ),
    # the re-validation after the state-pathway fix (conditioned inputs, per-network clipping):
    # the five methods on the two games whose state-reading runs failed before it, seeds 0-4
    "recheck": Suite(
        a2c_defaults,
        100_000,
        ["MiniGrid-DoorKey-5x5-v0", "MiniGrid-LavaGapS5-v0"],
        {a: {"algo": a} for a in ("recurrent", "aac", "uaac", "oracle_guiding", "dcrl")},
    ),
    # two games of the A2C suite that some method learns at 1e5 frames (an ablation on a game
    # nobody learns, such as Unlock, measures nothing); see docs/results_prefix.md
    "ablation": Suite(
        a2c_defaults,
        100_000,
        ["MiniGrid-DoorKey-5x5-v0", "MiniGrid-LavaGapS5-v0"],
        ABLATIONS,
    ),
}

#: cells that are the same run as another suite's (same recipe, budget, view and config): at the
#: suites' own budget and view they are run and read there, not run twice
_ABLATION_SHARED = {
    "beta1-2": "dcrl",
    "dcrl_adaptive": "dcrl_adaptive",
    "std_critic_only": "recurrent",
    "orc_critic_only": "uaac",
}
#: ... and only for the games the other suite runs (paper_27 holds paper_a2c's 8 games)
SHARED = {
    "ablation": {m: ("a2c", o) for m, o in _ABLATION_SHARED.items()},
    "paper_ablation": {m: ("paper_a2c", o) for m, o in _ABLATION_SHARED.items()},
    "paper_27": {m: ("paper_a2c", m) for m in ("recurrent", "aac", "uaac", "dcrl")},
    # the default conditioning's cells are paper_27's (and paper_a2c's) runs
    "paper_tuning": {
        **{f"{m}-scale_layer": ("paper_27", m) for m in ("recurrent", "aac", "uaac", "dcrl")},
        "oracle_guiding-scale_layer": ("paper_a2c", "oracle_guiding"),
    },
    # a method at the default is paper_27's own cell; one at another conditioning is the
    # tuning's cell on the tuning games
    "paper_27_tuned": {
        m: ("paper_27", m) if TUNED[m] == "scale_layer" else ("paper_tuning", f"{m}-{TUNED[m]}")
        for m in PAPER_27_METHODS
    },
    # the default's cells are the probe's runs on the probed games and paper_27's on DistShift1;
    # a baseline at its TUNED conditioning is paper_27_tuned's run on DistShift1
    # a tier-2 game's default DCRL and UAAC cells are its tier-2 probe's runs
    "pays_conditioning_3e5": {
        f"{m}-scale_layer": ("pays_probe_3e5", m) for m in PAYS_PROBE_METHODS
    },
    "pays_conditioning": {
        **{
            f"{m}-scale_layer": [("pays_probe", m), ("paper_27", m)]
            if m in PAYS_PROBE_METHODS
            else [("paper_27", m)]
            for m in PAYS_METHODS
        },
        **{
            f"{m}-{TUNED[m]}": [("paper_27_tuned", m)]
            for m in PAYS_METHODS
            if TUNED[m] != "scale_layer"
        },
    },
    # the default's cells of parts 3 and 4 (at view 3) are the probe's runs
    # ... and the scale dial's neutral level is part 2's scale_none cell
    "pays_dials": {
        **{m: ("pays_probe", m) for m in PAYS_PAIR},
        **{
            dial_neutral(m, "scale"): ("pays_conditioning", dial_neutral(m, "scale"))
            for m in PAYS_PAIR
        },
    },
    "pays_view": {m: ("pays_probe", m) for m in PAYS_PAIR},
    "trunks_a2c": {m: ("paper_a2c", m) for m in ("dcrl", "uaac")},
    "trunks_popgym": {m: ("popgym", m) for m in ("dcrl", "uaac")},
    "trunks_control": {m: ("control", m) for m in ("dcrl", "uaac")},
    "trunks_pays": {m: ("pays_probe", m) for m in ("dcrl", "uaac")},
    "miniworld_vector": {"recurrent": ("miniworld", "recurrent")},
    # the probes are the recurrent cells' seed 0 on the envs the suites keep
    "miniworld": {"recurrent": ("miniworld_probe", "recurrent")},
    "popgym": {"recurrent": ("popgym_probe", "recurrent")},
}
#: issue 42's later suites, each beside its home suite (docs/results/trunks.md): suite -> home;
#: it shares the home's separate DCRL and the runs of the home's layouts it holds
TRUNK_HOMES = {
    "trunks_a2c_detached": "trunks_a2c",
    "trunks_pays_detached": "trunks_pays",
    "trunks_control_one_change": "trunks_control",
    "trunks_a2c_halved": "trunks_a2c",
    "trunks_pays_halved": "trunks_pays",
    "trunks_control_detached": "trunks_control",
    "trunks_popgym_candidates": "trunks_popgym",
}
SHARED |= {
    suite: {
        "dcrl": SHARED[home]["dcrl"],
        **{m: (home, m) for m in SUITES[suite].methods if m in TRUNK_LAYOUTS},
    }
    for suite, home in TRUNK_HOMES.items()
}
#: the method each suite's paired table compares the others with (default: ``dcrl``); the
#: ablations compare every variant with the paper's DCRL, beta 1/2
TARGET = {"ablation": "beta1-2", "paper_ablation": "beta1-2"}


#: what benchmarks/inside.py shows of each cell: column -> the training scalar it averages


def early_frames(suite: str, frames: int) -> int | None:
    """The :data:`EARLY` frame count the suite's runs are also read at, if below ``frames``."""
    early = EARLY.get(suite)
    return early if early and early < frames else None


def home(suite: str, method: str, frames: int, view: int, game: str) -> tuple[str, str]:
    """The (suite, method) whose directory holds ``method``'s runs of ``suite`` on ``game``.

    A :data:`SHARED` cell lives in the other suite's tree when both are run at their own budget
    and view and the other suite runs ``game`` (the runs are then identical); otherwise it is
    run in its own. A cell shared with several suites lives in the first of them that runs
    ``game``. Shares are followed to the end of a chain (``miniworld_vector``'s recurrent
    is ``miniworld``'s, which is ``miniworld_probe``'s).
    """
    seen = {(suite, method)}
    while True:
        shares = SHARED.get(suite, {}).get(method)
        if not shares or view != DEFAULT_VIEW:
            return suite, method
        mine = SUITES[suite]
        # one (suite, method), or a list of them tried in order: the first that runs this game
        candidates = [shares] if isinstance(shares, tuple) else shares
        if not isinstance(candidates, list) or not all(
            isinstance(c, tuple) and len(c) == 2 and all(isinstance(x, str) for x in c)
            for c in candidates
        ):
            raise ValueError(
                f"SHARED[{suite!r}][{method!r}] must be a (suite, method) pair or a list of "
                f"them, got {shares!r}"
            )
        other = next(
            (
                (s, m) for s, m in candidates
                if SUITES[s].defaults is mine.defaults and SUITES[s].frames == mine.frames == frames
                and game in SUITES[s].games
            ),
            None,
        )  # fmt: skip
        if other is None:
            return suite, method
        if other in seen:
            raise ValueError(f"SHARED has a cycle through {other}")
        seen.add(other)
        suite, method = other


def runs_of(suite: str, games, methods, seeds, frames: int, view: int) -> list[SweepRun]:
    """The suite's cells as sweep runs, named ``<suite>/<game>/<method>/seed<k>``.

    A shared cell (see :func:`home`) is named after the suite and method it is run in. Seeds
    come first in the order, so a partial suite covers every game.
    """
    overrides = SUITES[suite].methods
    runs = []
    for seed in seeds:
        for game in games:
            for m in methods:
                owner, label = home(suite, m, frames, view, game)
                extra = tuple((k, v) for k, v in overrides[m].items() if k != "algo")
                runs.append(SweepRun(game, overrides[m]["algo"], seed, extra, label, owner))
    return runs
