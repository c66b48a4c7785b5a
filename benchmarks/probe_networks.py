"""Train a run and look inside its networks on the batches it collects: embeddings, LSTM gates.

    python benchmarks/probe_networks.py --recipe a2c --every 50 -- \
        --algo recurrent --env MiniGrid-DoorKey-5x5-v0 --observation-keys observation \
        --total-frames 100000 --log-dir runs/probe/recurrent_layer

Everything after ``--`` is the recipe's own flags. The run is the recipe's run, frame for frame:
every ``--every`` updates the probe reads the batch just collected with the parameters that
collected it, before the update, and draws no random number. Per network (``actor``,
``oracle``, ``standard``) and probe it prints and writes to ``<log-dir>/probe.csv``:

- ``dead``: the share of embedding units that are zero on every frame of the batch (a ReLU unit
  no input reaches), ``zero``: the share of zero entries over all frames;
- ``distinct``: distinct embeddings over distinct inputs (the network's own observation
  entries) in the batch, after rounding to 1e-4: below 1, the encoder maps different inputs
  to one embedding and the LSTM cannot tell them apart;
- the LSTM's gates at every step, from the recorded state before the step: the mean of the
  input, forget and output gates (``i``, ``f``, ``o``), the share of gate pre-activations beyond
  |3| (``sat_gates``: sigmoid below 0.05 or above 0.95, slope below 0.045), the share of cell
  candidates beyond |2| (``sat_g``), the mean |c| after the step and the share of |h| > 0.96;
- ``h_var``: the variance of h over the batch's frames, averaged over units (0: the memory is
  the same whatever happened).

The training loop's own scalars (entropy, head saturation, each critic against Monte-Carlo
returns, gradient norms) are in ``<log-dir>/metrics`` as usual.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.modules import LSTMModule

from torchrl_dcrl.modules import ObservationEncoder
from torchrl_dcrl.training import a2c_defaults, parse_args, ppo_defaults
from torchrl_dcrl.training.loop import run_to_end, setup

#: a sigmoid gate beyond this |pre-activation| is saturated (slope below 0.045)
GATE_SATURATION = 3.0
#: a tanh cell candidate beyond this |pre-activation| is saturated (slope below 0.071)
TANH_SATURATION = 2.0


def _parts(network: nn.Module) -> tuple[TensorDictModule, LSTMModule] | None:
    """The network's observation encoder (as its TensorDictModule) and its LSTM, or None."""
    encoder = lstm = None
    for module in network.modules():
        if isinstance(module, LSTMModule) and lstm is None:
            lstm = module
        elif (
            isinstance(module, TensorDictModule)
            and isinstance(module.module, ObservationEncoder)
            and encoder is None
            and "state" not in module.in_keys
        ):
            encoder = module
    return None if encoder is None or lstm is None else (encoder, lstm)


def _distinct(x: torch.Tensor) -> int:
    return int(torch.unique(x.reshape(x.shape[0], -1).float().round(decimals=4), dim=0).shape[0])


@torch.no_grad()
def probe(network: nn.Module, batch: TensorDictBase) -> dict[str, float] | None:
    """The embedding and gate statistics of ``network`` on ``batch`` (``[B, T]``, states recorded).

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import Bounded, Composite
        >>> from torchrl_dcrl.modules import RecordRecurrentStates, make_history_critic
        >>> spec = Composite(observation=Bounded(0, 10, (3, 3, 3), dtype=torch.uint8))
        >>> critic = make_history_critic(spec)
        >>> batch = TensorDict(
        ...     observation=torch.randint(0, 10, (2, 5, 3, 3, 3), dtype=torch.uint8),
        ...     is_init=torch.zeros(2, 5, 1, dtype=torch.bool), batch_size=[2, 5])
        >>> stats = probe(critic, RecordRecurrentStates(critic)(batch))
        >>> 0 <= stats["f"] <= 1
        True
    """
    parts = _parts(network)
    if parts is None:
        return None
    encoder, module = parts
    flat = batch.reshape(-1)
    inputs = [flat[k] for k in encoder.in_keys]
    embedding = encoder.module(*inputs)  # [N, E]
    h_key, c_key = module.in_keys[1:3]
    h = flat[h_key][:, 0]  # [N, H]: one layer
    c = flat[c_key][:, 0]
    lstm = module.lstm
    gates = embedding @ lstm.weight_ih_l0.T + lstm.bias_ih_l0 + h @ lstm.weight_hh_l0.T
    gates = gates + lstm.bias_hh_l0
    i, f, g, o = gates.chunk(4, -1)  # PyTorch's order
    c_next = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
    h_next = torch.sigmoid(o) * torch.tanh(c_next)
    sigmoid_gates = torch.cat([i, f, o], -1)
    joint = torch.cat([x.reshape(x.shape[0], -1).float() for x in inputs], -1)
    return {
        "dead": float((embedding == 0).all(0).float().mean()),
        "zero": float((embedding == 0).float().mean()),
        "distinct": _distinct(embedding) / max(1, _distinct(joint)),
        "i": float(torch.sigmoid(i).mean()),
        "f": float(torch.sigmoid(f).mean()),
        "o": float(torch.sigmoid(o).mean()),
        "sat_gates": float((sigmoid_gates.abs() > GATE_SATURATION).float().mean()),
        "sat_g": float((g.abs() > TANH_SATURATION).float().mean()),
        "abs_c": float(c_next.abs().mean()),
        "sat_h": float((h_next.abs() > 0.96).float().mean()),
        "h_var": float(h_next.var(0).mean()),
    }


def networks(agent) -> dict[str, nn.Module]:
    """The agent's networks by the names its logs use."""
    out = {"actor": agent.actor}
    for name, critic in (("oracle", agent.oracle_critic), ("standard", agent.standard_critic)):
        if critic is not None:
            out[name] = critic
    return out


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n")[0],
        usage="%(prog)s [--recipe ppo|a2c] [--every N] -- RECIPE FLAGS",
    )
    parser.add_argument("--recipe", choices=("ppo", "a2c"), default="a2c")
    parser.add_argument("--every", type=int, default=50, help="probe every N updates")
    argv = sys.argv[1:]
    split = argv.index("--") if "--" in argv else len(argv)
    args = parser.parse_args(argv[:split])
    # separate networks unless --trunks says otherwise: the probe reads each network's own
    recipe = a2c_defaults() if args.recipe == "a2c" else ppo_defaults()
    defaults = {**recipe, "trunks": "separate"}
    config = parse_args(argv[split + 1 :], defaults, prog="probe_networks.py")
    run = setup(config)
    rows = []
    names = networks(run.agent)

    def on_batch(run, batch) -> None:  # before the update: the collecting parameters
        state = run.state
        if state.updates % args.every == 0:
            for name, network in names.items():
                stats = probe(network, batch)
                if stats is not None:
                    rows.append({"frames": state.frames + batch.numel(), "network": name, **stats})
                    shown = " ".join(f"{k} {v:.3g}" for k, v in stats.items())
                    print(f"{rows[-1]['frames']:>7} {name:>8}: {shown}", flush=True)

    summary = run_to_end(run, on_batch)  # the probes' time counts as training time
    with open(Path(run.log_dir) / "probe.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    print(f"train return {summary['train_return']:.3f}; probe.csv in {run.log_dir}")


if __name__ == "__main__":
    main()
