"""Train a run and measure each value loss's gradient on the history trunk that its critic reads.

    python benchmarks/trunk_gradients.py --recipe ppo --every 10 -- \
        --algo dcrl --trunks critics --env Hopper-P-v5 --total-frames 200000 \
        --log-dir runs/probe/trunk_gradients_critics

Everything after ``--`` is the recipe's own flags (``--recipe control`` takes the control
suite's defaults, ``benchmarks/suites.py``'s ``control_defaults``). The run is the recipe's run,
frame for frame (``loop.run_to_end``, checkpoints and all): every ``--every`` updates, on the
first minibatch of the update, the probe takes each critic's loss term (``loss_critic_oracle``,
``loss_critic_standard``, at the weights the loss gives them) and computes its gradient with
``torch.autograd.grad`` on the parameters of the trunk (encoder and LSTM) that critic reads,
without touching ``.grad`` and drawing no random number. With ``--trunks critics`` the two
critics read one trunk; with separate networks each reads its own. Per probe it prints and
writes to ``<log-dir>/trunk_gradients.csv``:

- ``norm_oracle``, ``norm_standard``: each term's gradient norm on its trunk (before any clip);
- ``share_standard``: ``norm_standard / (norm_standard + norm_oracle)``, V(h)'s part of the two;
- ``cosine``: the cosine of the two gradients where they share the trunk (``-`` otherwise): 1 is
  two losses pulling the trunk the same way, 0 unrelated, below 0 against each other.

At the end it prints each column's mean over the probes after ``--after`` frames.
"""

from __future__ import annotations

import argparse
import csv
import math
import statistics
import sys
from pathlib import Path

import torch
from torch import nn

from torchrl_dcrl.modules import SharedTrunk
from torchrl_dcrl.training import a2c_defaults, parse_args, ppo_defaults
from torchrl_dcrl.training.defaults import control_defaults
from torchrl_dcrl.training.loop import run_to_end, setup

#: the recipes' defaults the probe can start from
RECIPES = {"ppo": ppo_defaults, "a2c": a2c_defaults, "control": control_defaults}


def trunk_parameters(critic: nn.Module) -> list[nn.Parameter]:
    """The parameters of the history trunk ``critic`` reads: a shared trunk's modules, or a
    separate critic's modules up to and including its first recurrent one (encoder and LSTM);
    a module with neither is all trunk.

    Examples:
        >>> from torchrl.data import Bounded, Composite
        >>> from torchrl_dcrl.modules import make_dual_critic
        >>> spec = Composite(observation=Bounded(0, 10, (3, 3, 3), dtype=torch.uint8),
        ...                  state=Bounded(0, 10, (5, 5, 3), dtype=torch.uint8))
        >>> critics = make_dual_critic(spec)
        >>> len(trunk_parameters(critics)) == sum(len(list(m.parameters())) for m in critics.trunk)
        True
    """
    if isinstance(critic, SharedTrunk):
        return [p for m in critic.trunk for p in m.parameters()]
    modules = list(getattr(critic, "module", []))
    for i, module in enumerate(modules):
        if any(isinstance(m, nn.RNNBase) for m in module.modules()):
            return [p for m in modules[: i + 1] for p in m.parameters()]
    return list(critic.parameters())


def gradient_split(out, loss) -> dict[str, float]:
    """Each critic's loss term's gradient norm on its trunk, V(h)'s share, and their cosine
    where the trunk is shared; the terms' graphs are kept for the update's own backward.

    Examples:
        >>> lin = nn.Linear(2, 1)
        >>> class Loss(nn.Module):
        ...     oracle_critic_network = standard_critic_network = lin
        >>> x = torch.ones(2)
        >>> out = {"loss_critic_oracle": lin(x).sum(), "loss_critic_standard": 3 * lin(x).sum()}
        >>> found = gradient_split(out, Loss())
        >>> round(found["share_standard"], 3), round(found["cosine"], 3)
        (0.75, 1.0)
    """
    found, grads = {}, {}
    for critic in ("oracle", "standard"):
        network = getattr(loss, f"{critic}_critic_network")
        params = trunk_parameters(network)
        got = torch.autograd.grad(
            out[f"loss_critic_{critic}"], params, retain_graph=True, allow_unused=True
        )
        flat = torch.cat([(g if g is not None else torch.zeros_like(p)).flatten()
                          for g, p in zip(got, params, strict=True)])  # fmt: skip
        grads[critic] = (flat, {id(p) for p in params})
        found[f"norm_{critic}"] = float(flat.norm())
    total = found["norm_oracle"] + found["norm_standard"]
    found["share_standard"] = found["norm_standard"] / total if total else math.nan
    (o, o_ids), (s, s_ids) = grads["oracle"], grads["standard"]
    found["cosine"] = (
        float(torch.nn.functional.cosine_similarity(o, s, dim=0)) if o_ids == s_ids else math.nan
    )
    return found


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n")[0],
        usage="%(prog)s [--recipe ppo|a2c|control] [--every N] [--after F] -- RECIPE FLAGS",
    )
    parser.add_argument("--recipe", choices=list(RECIPES), default="control")
    parser.add_argument("--every", type=int, default=10, help="probe every N updates")
    parser.add_argument("--after", type=int, default=0, help="summarize the probes after F frames")
    argv = sys.argv[1:]
    split = argv.index("--") if "--" in argv else len(argv)
    args = parser.parse_args(argv[:split])
    if args.every < 1:
        parser.error(f"--every must be >= 1, got {args.every}")
    config = parse_args(argv[split + 1 :], RECIPES[args.recipe](), prog="trunk_gradients.py")
    run = setup(config)
    loss = run.agent.loss
    if loss.oracle_critic_network is None or loss.standard_critic_network is None:
        parser.error(
            f"the probe needs both critics (--algo dcrl or dcrl_noclip), got {config.algo}"
        )
    rows: list[dict] = []
    probing = {"frames": None}
    forward = loss.forward

    def probed(tensordict):
        out = forward(tensordict)
        if probing["frames"] is not None:  # the update's first minibatch only
            rows.append({"frames": probing["frames"], **gradient_split(out, loss)})
            probing["frames"] = None
            shown = " ".join(f"{k} {v:.3g}" for k, v in rows[-1].items() if k != "frames")
            print(f"{rows[-1]['frames']:>8}: {shown}", flush=True)
        return out

    loss.forward = probed

    def on_batch(run, batch) -> None:  # the next update's first minibatch is probed
        if run.state.updates % args.every == 0:
            probing["frames"] = run.state.frames + batch.numel()

    summary = run_to_end(run, on_batch)
    if not rows:
        print(f"nothing probed (no update ran); train return {summary['train_return']:.1f}")
        return
    with open(Path(run.log_dir) / "trunk_gradients.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    kept = [r for r in rows if r["frames"] > args.after]
    means = {
        k: statistics.fmean(r[k] for r in kept) if kept else math.nan
        for k in rows[0]
        if k != "frames"
    }
    print(
        f"over {len(kept)} probes after {args.after:,} frames: "
        + ", ".join(f"{k} {v:.3f}" for k, v in means.items())
        + f"; train return {summary['train_return']:.1f}; csv in {run.log_dir}"
    )


if __name__ == "__main__":
    main()
