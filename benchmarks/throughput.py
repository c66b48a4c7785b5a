"""End-to-end training frames/s: our recipes against torch-ac and sb3-contrib, side by side.

    python benchmarks/throughput.py [--frames 30000] [--rounds 3] [--only NAME,NAME]
        [--record benchmarks/records/throughput/NAME.json]
    python benchmarks/throughput.py --report RECORD.json [--doc docs/results/trunks.md]

Every contender trains on the same env with matched settings (MiniGrid DoorKey-5x5, default 7x7
view, 16 envs; PPO: 128 steps per env, 4 epochs, minibatch 256, recurrence 4; A2C: 8 steps per
env, RMSprop; LSTM and heads of 64). Each run is its own process, and the contenders run in
alternation (A B C A B C ...) so that drifts of a noisy machine hit all of them. Start-up is
excluded: ours report training time only, the peers time from their second update. Prints the
median frames/s of each and the ratios. Peers need the [bench] extra
(torch-ac, stable-baselines3, sb3-contrib).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from torchrl_dcrl.training import read_summary
from torchrl_dcrl.training.summary import machine

ROOT = Path(__file__).parents[1]
ENV = "MiniGrid-DoorKey-5x5-v0"


def recipe_fps(recipe: str, *flags: str) -> dict:
    """One recipe run in its own process: training frames/s, train return, whole-process seconds."""
    with tempfile.TemporaryDirectory() as log_dir:
        cmd = [sys.executable, str(ROOT / "recipes" / f"{recipe}.py"), "--eval-episodes", "0",
               "--no-progress", "--log-dir", log_dir, *flags]  # fmt: skip
        start = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, text=True)
        wall = time.perf_counter() - start
        summary = read_summary(log_dir)
    return {"fps": summary["fps"], "return": summary["train_return"], "wall": wall}


def ours(recipe: str, algo: str, frames: int, seed: int, *flags: str) -> dict:
    extra = ["--sequence-length", "4"] if recipe == "ppo_dcrl" else []
    if "--trunks" not in flags:  # the contenders' names say their layout: separate unless named
        extra += ["--trunks", "separate"]
    return recipe_fps(recipe, "--algo", algo, "--env", ENV, "--agent-view-size", "7",
                      "--num-envs", "16", "--total-frames", str(frames), "--seed", str(seed),
                      *extra, *flags)  # fmt: skip


def peer(script: str, frames: int, seed: int, *args: str) -> dict:
    cmd = [sys.executable, str(ROOT / "benchmarks" / "peers" / script), "--env", ENV,
           "--frames", str(frames), "--seed", str(seed), *args]  # fmt: skip
    start = time.perf_counter()
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return {**json.loads(out.strip().splitlines()[-1]), "wall": time.perf_counter() - start}


#: the learner on one thread, the collector process on the other core
ASYNC = ("--collector", "async", "--threads", "1")
CONTENDERS = {
    "ours PPO recurrent": lambda f, s: ours("ppo_dcrl", "recurrent", f, s),
    "ours PPO dcrl": lambda f, s: ours("ppo_dcrl", "dcrl", f, s),
    "ours PPO uaac": lambda f, s: ours("ppo_dcrl", "uaac", f, s),
    "ours PPO dcrl critics": lambda f, s: ours("ppo_dcrl", "dcrl", f, s, "--trunks", "critics"),
    "ours PPO dcrl all": lambda f, s: ours("ppo_dcrl", "dcrl", f, s, "--trunks", "all"),
    "ours PPO uaac all": lambda f, s: ours("ppo_dcrl", "uaac", f, s, "--trunks", "all"),
    "ours PPO recurrent all": lambda f, s: ours("ppo_dcrl", "recurrent", f, s, "--trunks", "all"),
    "ours PPO recurrent async": lambda f, s: ours("ppo_dcrl", "recurrent", f, s, *ASYNC),
    "ours PPO dcrl async": lambda f, s: ours("ppo_dcrl", "dcrl", f, s, *ASYNC),
    "torch-ac PPO": lambda f, s: peer("torch_ac_peer.py", f, s, "--algo", "ppo"),
    "sb3-contrib RecurrentPPO": lambda f, s: peer("sb3_peer.py", f, s),
    "ours A2C recurrent": lambda f, s: ours("a2c_dcrl", "recurrent", f, s),
    "ours A2C dcrl": lambda f, s: ours("a2c_dcrl", "dcrl", f, s),
    "ours A2C uaac": lambda f, s: ours("a2c_dcrl", "uaac", f, s),
    "ours A2C dcrl critics": lambda f, s: ours("a2c_dcrl", "dcrl", f, s, "--trunks", "critics"),
    "ours A2C dcrl all": lambda f, s: ours("a2c_dcrl", "dcrl", f, s, "--trunks", "all"),
    "torch-ac A2C": lambda f, s: peer("torch_ac_peer.py", f, s, "--algo", "a2c"),
    # the two candidates of docs/results/trunks.md ("Two candidates"): a layout and one change
    **{
        f"ours {name} dcrl {layout} {change}": (
            lambda f, s, r=recipe, a=(layout, *flags): ours(r, "dcrl", f, s, "--trunks", *a)
        )
        for name, recipe in (("PPO", "ppo_dcrl"), ("A2C", "a2c_dcrl"))
        for layout, change, flags in (
            ("critics", "halved", ("--standard-critic-weight", "0.5")),
            ("all", "detached", ("--detach-standard-head",)),
        )
    },
}
NEEDS = {"torch-ac": "torch_ac", "sb3-contrib": "sb3_contrib"}

#: (numerator, denominator, what the ratio says, target)
RATIOS = [
    ("ours PPO dcrl critics", "ours PPO uaac", "DCRL critics / UAAC, PPO (fps)", ">= 0.95"),
    ("ours PPO dcrl all", "torch-ac PPO", "DCRL all / torch-ac PPO (fps)", ">= 1.5"),
    (
        "ours PPO dcrl critics halved",
        "ours PPO uaac",
        "DCRL critics halved / UAAC, PPO (fps)",
        ">= 0.95",
    ),  # fmt: skip
    ("ours PPO dcrl", "ours PPO uaac", "DCRL separate / UAAC, PPO (fps)", ""),
    ("ours PPO dcrl all", "ours PPO uaac", "DCRL all / UAAC, PPO (fps)", ""),
    ("ours PPO recurrent all", "torch-ac PPO", "recurrent all / torch-ac PPO (fps)", ""),
    ("ours A2C dcrl critics", "ours A2C uaac", "DCRL critics / UAAC, A2C (fps)", ">= 0.95"),
    ("ours A2C dcrl all", "torch-ac A2C", "DCRL all / torch-ac A2C (fps)", ">= 1.5"),
    ("ours A2C dcrl", "ours A2C uaac", "DCRL separate / UAAC, A2C (fps)", ""),
    ("ours PPO dcrl", "torch-ac PPO", "DCRL PPO / torch-ac PPO (fps)", ">= 1.5"),
    ("ours PPO dcrl async", "torch-ac PPO", "DCRL PPO async / torch-ac PPO (fps)", ">= 1.5"),
    ("ours PPO recurrent async", "torch-ac PPO", "recurrent async / torch-ac PPO (fps)", ">= 2"),
    ("ours PPO recurrent async", "ours PPO dcrl async", "DCRL / recurrent, async (wall)", "<= 1.1"),
    ("ours PPO recurrent", "torch-ac PPO", "recurrent PPO / torch-ac PPO (fps)", ">= 2"),
    ("ours PPO dcrl", "sb3-contrib RecurrentPPO", "DCRL PPO / sb3-contrib (fps)", ">= 4"),
    ("ours PPO recurrent", "sb3-contrib RecurrentPPO", "recurrent PPO / sb3-contrib (fps)", ">= 4"),
    ("ours PPO recurrent", "ours PPO dcrl", "DCRL / recurrent, PPO (wall time)", "<= 1.1"),
    ("ours A2C recurrent", "ours A2C dcrl", "DCRL / recurrent, A2C (wall time)", ""),
    ("ours A2C dcrl", "torch-ac A2C", "DCRL A2C / torch-ac A2C (fps)", ">= 1.2"),
    # each layout and candidate against separate DCRL, as the default's rule reads them
    *(
        (f"ours {a} dcrl {v}", f"ours {a} dcrl", f"DCRL {v} / DCRL separate, {a} (fps)", "> 1.05")
        for a in ("PPO", "A2C")
        for v in ("critics", "all", "critics halved", "all detached")
    ),
]


ROUND_LINE = re.compile(r"^  round (\d+)  (.+?)\s+(\d+) fps\s+([\d.]+) s  return (-?[\d.]+|nan)$")


def parse_log(text: str) -> dict[str, list[dict]]:
    """The rounds a run of this script printed, ``{contender: [{fps, wall, return}, ...]}``.

    For a run that printed its rounds but was started without ``--record``.
    """
    results: dict[str, list[dict]] = {}
    for line in text.splitlines():
        match = ROUND_LINE.match(line.rstrip())
        if match:
            _, name, fps, wall, ret = match.groups()
            results.setdefault(name.strip(), []).append(
                {"fps": float(fps), "wall": float(wall), "return": float(ret)}
            )
    return results


def medians(results: dict[str, list[dict]], key: str = "fps") -> dict[str, float]:
    """Each contender's median ``key`` (``fps`` or ``wall``) over its rounds.

    Examples:
        >>> medians({"a": [{"fps": 3.0}, {"fps": 1.0}, {"fps": 2.0}]})
        {'a': 2.0}
    """
    return {n: statistics.median(r[key] for r in rs) for n, rs in results.items()}


def table(record: dict) -> str:
    """The markdown of a record: each contender's median frames/s and whole-process seconds,
    the range over its rounds, and the ratios of :data:`RATIOS` it holds."""
    results = record["results"]
    median, wall = medians(results), medians(results, "wall")
    lines = [
        f"`python benchmarks/throughput.py --frames {record['frames']} --rounds "
        f"{record['rounds']}` on `{record['commit']}`, {record['date']}, {record['cpu']}; "
        f"{ENV}, view 7x7, 16 envs; the contenders in alternation on a quiet machine.",
        "",
        "| contender | frames/s (median) | range over rounds | whole process, s (median) |",
        "|---|---|---|---|",
    ]
    for name, rs in results.items():
        fps = [r["fps"] for r in rs]
        lines.append(
            f"| {name} | {median[name]:,.0f} | {min(fps):,.0f}-{max(fps):,.0f} | {wall[name]:.1f} |"
        )
    lines += ["", "| ratio | frames/s | whole process | target |", "|---|---|---|---|"]
    for a, b, label, target in RATIOS:
        if a in median and b in median:
            lines.append(
                f"| {label.removesuffix(' (fps)').removesuffix(' (wall time)')} | "
                f"{median[a] / median[b]:.2f} | {wall[b] / wall[a]:.2f} | {target or '-'} |"
            )
    return "\n".join(lines)


def write_doc(doc: Path, record: dict, marker: str = "throughput:trunks") -> None:
    """Put :func:`table` between ``<!-- marker -->`` and ``<!-- /marker -->`` of ``doc``."""
    text = doc.read_text()
    start, end = f"<!-- {marker} -->", f"<!-- /{marker} -->"
    if start not in text or end not in text:
        raise SystemExit(f"{doc} has no {start} ... {end} markers")
    head, rest = text.split(start, 1)
    _, tail = rest.split(end, 1)
    doc.write_text(f"{head}{start}\n{table(record)}\n{end}{tail}")


def commit() -> str:
    out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, text=True,
                         capture_output=True)  # fmt: skip
    dirty = subprocess.run(["git", "status", "--porcelain", "torchrl_dcrl", "recipes"], cwd=ROOT,
                           text=True, capture_output=True).stdout.strip()  # fmt: skip
    return out.stdout.strip() + ("+changes" if dirty else "")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=30_000, help="timed frames per run")
    parser.add_argument("--rounds", type=int, default=3, help="runs of each contender")
    parser.add_argument("--only", default="", help="comma-separated contender names")
    parser.add_argument("--record", type=Path, help="write every round here (JSON)")
    parser.add_argument("--doc", type=Path, help="with --report: the page whose table to write")
    parser.add_argument("--report", type=Path, help="render this record's table; train nothing")
    parser.add_argument("--marker", default="throughput:trunks", help="with --doc: its block")
    args = parser.parse_args()
    if args.report:
        record = json.loads(args.report.read_text())
        if args.doc:
            write_doc(args.doc, record, args.marker)
            print(f"wrote the table of {args.report} into {args.doc}")
        else:
            print(table(record))
        return
    names = [n for n in CONTENDERS if not args.only or n in args.only.split(",")]
    missing = {n for n in names for p, mod in NEEDS.items()
               if n.startswith(p) and importlib.util.find_spec(mod) is None}  # fmt: skip
    if missing:
        print(f"skipping {sorted(missing)}: pip install 'torchrl-dcrl[bench]'")
        names = [n for n in names if n not in missing]
    print(f"{ENV}, view 7x7, 16 envs, {args.frames} timed frames per run, {args.rounds} rounds")
    results: dict[str, list[dict]] = {n: [] for n in names}
    for round_ in range(args.rounds):
        for name in names:
            result = CONTENDERS[name](args.frames, round_)
            results[name].append(result)
            line = (
                f"{result['fps']:7.0f} fps  {result['wall']:6.1f} s  return {result['return']:.3f}"
            )
            print(f"  round {round_ + 1}  {name:26s} {line}", flush=True)
    if args.record:
        record = {"commit": commit(), "date": time.strftime("%Y-%m-%d"), "cpu": machine(),
                  "frames": args.frames, "rounds": args.rounds, "results": results}  # fmt: skip
        args.record.write_text(json.dumps(record, indent=1) + "\n")
    median, wall = medians(results), medians(results, "wall")
    print("\nmedian frames/s (training), median whole-process seconds (start-up included)")
    for name, fps in median.items():
        print(f"  {name:26s} {fps:7.0f}  {wall[name]:6.1f} s")
    print("\nratios")
    for a, b, label, target in RATIOS:
        if a in median and b in median:
            print(f"  {label:38s} {median[a] / median[b]:5.2f}   target {target or '-'}   "
                  f"whole process {wall[b] / wall[a]:5.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
