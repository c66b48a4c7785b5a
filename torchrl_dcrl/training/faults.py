"""How a run stops before its budget, and says why: the errors, signals and the guards.

Every way a run can stop early is a :class:`RunStopped` whose message says what happened and
what was kept (``--resume`` from the last checkpoint): a signal (:class:`Interrupted`), a
non-finite loss, gradient, parameter or policy output (:class:`NonFiniteError`), an env or a
collector worker that raised (:class:`CollectionError`). A bad log dir is refused before any
env or network is built (:func:`check_log_dir`).
"""

from __future__ import annotations

import errno
import os
import signal
import sys
import tempfile
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDictBase
from torch import nn
from torchrl.modules import set_recurrent_mode

from torchrl_dcrl.training.config import ConfigError

__all__ = [
    "CollectionError",
    "Interrupted",
    "NonFiniteError",
    "PolicyOutputs",
    "RunStopped",
    "StopOnSignal",
    "check_log_dir",
    "check_workers",
    "guarded",
]


class RunStopped(RuntimeError):
    """The run stopped before its budget; the message says why and what was kept."""

    exit_code = 1


class Interrupted(RunStopped):
    """SIGTERM or SIGINT: the run checkpointed after its current update and stopped."""

    def __init__(self, message: str, signum: int) -> None:
        super().__init__(message)
        self.exit_code = 128 + signum  # the shell's convention: 143 for SIGTERM, 130 for SIGINT


class NonFiniteError(RunStopped):
    """A NaN or infinite loss term, gradient, parameter or policy output; no checkpoint holds it."""


class CollectionError(RunStopped):
    """An env (or a collector worker) raised while collecting."""


def check_log_dir(path: Path) -> None:
    """Create ``path`` and write a probe file in it, or raise a one-line :class:`ConfigError`.

    Raises:
        ConfigError: ``path`` cannot be created, is not a directory, is not writable or is on a
            full disk (named, with the reason).
    """
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path, prefix=".write-test-") as probe:
            probe.write(b"\0" * 4096)
            probe.flush()
            os.fsync(probe.fileno())
    except OSError as err:
        reason = {
            errno.ENOSPC: "the disk is full",
            errno.EEXIST: "it exists and is not a directory",
            errno.ENOENT: "it cannot be created (no such file or directory)",
            errno.ENOTDIR: "a part of it is not a directory",
            errno.EACCES: "not writable (permission denied)",
            errno.EROFS: "on a read-only file system",
        }.get(err.errno, err.strerror or str(err))
        raise ConfigError(f"--log-dir {path}: {reason}") from err


class StopOnSignal:
    """Within it, SIGTERM and SIGINT only set ``signum``: the loop stops at the update's end.

    A second signal of either kind restores Python's default behaviour first, so it stops the
    process at once. Outside the main thread (where signals cannot be handled) it does nothing.

    Examples:
        >>> with StopOnSignal() as stop:
        ...     pass  # an update; then the loop checks stop.signum
        >>> stop.signum
        0
    """

    def __init__(self) -> None:
        self.signum = 0
        self._previous: dict[int, Any] = {}

    def _handle(self, signum: int, frame) -> None:
        self.signum = signum
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        name = signal.Signals(signum).name
        sys.stderr.write(f"{name}: stopping after the current update (again: stop at once)\n")
        sys.stderr.flush()

    def __enter__(self) -> StopOnSignal:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGTERM, signal.SIGINT):
                self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


def check_workers(collector) -> None:
    """Raise if a worker process of a ``MultiCollector`` has died."""
    for i, process in enumerate(getattr(collector, "procs", None) or []):
        if not process.is_alive():
            raise RuntimeError(f"collector worker {i} died (exit code {process.exitcode})")


class PolicyOutputs:
    """Keeps the last distribution parameters an actor computed in this process, to check them.

    A forward hook on the part of a ``ProbabilisticActor`` that computes its distribution's
    parameters (``logits``; ``loc`` and ``scale``) keeps a reference to its last output, at no
    cost while acting. When collection raises, :meth:`finite` says from those values (not from
    the exception's text) whether the policy's outputs had overflowed. An actor without that
    structure (or one acting in other processes) is judged by its parameters alone.

    Examples:
        >>> import torch
        >>> from torchrl.data import Bounded, Composite, OneHot
        >>> from torchrl_dcrl.modules import make_actor
        >>> spec = Composite(observation=Bounded(0, 10, (3, 3, 3), dtype=torch.uint8))
        >>> actor = make_actor(spec, OneHot(7))
        >>> with PolicyOutputs(actor) as outputs:
        ...     pass  # collect with the actor
        >>> outputs.finite()
        True
    """

    def __init__(self, actor: nn.Module) -> None:
        self.actor = actor
        self._last: TensorDictBase | None = None
        self._handle = None
        modules = getattr(actor, "module", None)
        if not isinstance(modules, nn.ModuleList) or len(modules) < 2:
            modules = None
        self._inputs = list(getattr(modules[-1], "in_keys", [])) if modules else []
        self._source = modules[0] if modules else None

    def _record(self, module, args, output) -> None:
        # acting runs without gradients; a loss's forward (with them) is not what collected
        if isinstance(output, TensorDictBase) and not torch.is_grad_enabled():
            self._last = output

    def __enter__(self) -> PolicyOutputs:
        if self._source is not None:
            self._handle = self._source.register_forward_hook(self._record)
        return self

    def __exit__(self, *exc) -> None:
        if self._handle is not None:
            self._handle.remove()
            self._handle = None

    def finite(self, batch: TensorDictBase | None = None) -> bool:
        """Whether the actor's parameters and its distribution parameters are finite.

        The parameters of the distribution are those of the last step acted in this process;
        with ``batch`` (the last batch collected, ``[B, T]``) they are also recomputed on it
        with the actor's current weights, which covers collectors that act in other
        processes.
        """
        if not all(bool(torch.isfinite(p).all()) for p in self.actor.parameters()):
            return False
        outputs = [self._last]
        if batch is not None and self._source is not None:
            with torch.no_grad(), set_recurrent_mode(True):
                keys = [k for k in self._source.in_keys if k in batch.keys(True)]
                outputs.append(self._source(batch.select(*keys).clone(False)))
        for out in outputs:
            if out is None:
                continue
            values = [out.get(k, None) for k in self._inputs]
            if not all(v is None or bool(torch.isfinite(v).all()) for v in values):
                return False
        return True

    def largest_parameter(self) -> float:
        """The largest absolute parameter of the actor."""
        return max(float(p.detach().abs().max()) for p in self.actor.parameters())


def guarded(
    batches: Iterator[TensorDictBase],
    outputs: PolicyOutputs,
    *,
    env: str,
    where: Callable[[], tuple[int, int]],
    kept: Callable[[], str],
) -> Iterator[TensorDictBase]:
    """``batches``, with an env's or a worker's exception turned into one named error.

    Args:
        batches: the collection, e.g. :func:`~torchrl_dcrl.training.collection.collect_batches`.
        outputs: the actor's watched outputs (:class:`PolicyOutputs`), open while collecting.
        env: the env's name, for the message.
        where: ``(frames, updates)`` so far.
        kept: what a stopped run leaves to resume from.

    Raises:
        NonFiniteError: collection raised and the policy's outputs (or parameters) were not
            finite: the run diverged.
        CollectionError: collection raised for any other reason.
    """
    last = None
    while True:
        try:
            batch = next(batches)
        except StopIteration:
            return
        except Exception as err:
            frames, updates = where()
            if not outputs.finite(last):  # the actor's outputs overflowed: diverged, not broken
                raise NonFiniteError(
                    f"after update {updates} ({frames} frames) the actor's action "
                    f"probabilities are not finite ({err}); its largest parameter is "
                    f"{outputs.largest_parameter():.3g}: the run diverged (check --lr, "
                    f"--max-grad-norm); {kept()}"
                ) from err
            raise CollectionError(
                f"collecting from {env} failed after {frames} frames "
                f"({updates} updates): {type(err).__name__}: {err}; {kept()}"
            ) from err
        last = batch
        yield batch
