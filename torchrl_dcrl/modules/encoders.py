"""Observation and state encoders, chosen from the env's specs."""

from __future__ import annotations

import math
from collections.abc import Mapping

import torch
from torch import nn
from torchrl.data import TensorSpec, Unbounded

__all__ = [
    "EMBEDDING_NORMS",
    "GRID_CODINGS",
    "GridEncoder",
    "ImageEncoder",
    "ObservationEncoder",
    "VectorEncoder",
    "code_bounds",
    "is_conditioned_grid",
    "orthogonal_init",
]

#: An integer image whose spec bounds every entry below this holds codes (MiniGrid's objects,
#: colors and states, 0-10); one bounded at 255 (or not at all) holds pixels (MiniWorld's frames)
PIXEL_HIGH = 255

#: A vector bound at or beyond this magnitude counts as no bound (symlog instead of scaling).
UNBOUNDED = 1e10


def orthogonal_init(module: nn.Module, gain: float = math.sqrt(2)) -> nn.Module:
    """Orthogonal weights and zero biases for every linear, conv and LSTM layer of ``module``."""
    for layer in module.modules():
        if isinstance(layer, (nn.Linear, nn.Conv2d)):
            nn.init.orthogonal_(layer.weight, gain)
            nn.init.zeros_(layer.bias)
        elif isinstance(layer, nn.LSTM):
            for name, param in layer.named_parameters():
                if "weight" in name:
                    nn.init.orthogonal_(param, 1.0)
                else:
                    nn.init.zeros_(param)
    return module


def _flatten_batch(x: torch.Tensor, event_dims: int) -> tuple[torch.Tensor, torch.Size]:
    batch = x.shape[: x.ndim - event_dims]
    return x.reshape(-1, *x.shape[x.ndim - event_dims :]), batch


#: How a grid of integer codes enters the conv stack (docs/algorithm.md, decision 14).
GRID_CODINGS = ("scale", "embed", "raw")


def code_bounds(spec: TensorSpec) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-channel ``(low, high)`` of an integer grid spec ``[W, H, C]``, as int64 tensors.

    The bounds come from the spec's box (the lowest low and highest high over the cells); a
    spec without finite bounds is an error, since the codes' scale would be anybody's guess.
    """
    space = getattr(spec, "space", None)
    low, high = getattr(space, "low", None), getattr(space, "high", None)
    if low is None or high is None:
        raise ValueError(
            "an integer grid needs a bounded spec (Bounded with low/high), got "
            f"{type(spec).__name__}"
        )
    low = torch.as_tensor(low).expand(spec.shape).reshape(-1, spec.shape[-1]).amin(0)
    high = torch.as_tensor(high).expand(spec.shape).reshape(-1, spec.shape[-1]).amax(0)
    if not (torch.isfinite(low.double()).all() and torch.isfinite(high.double()).all()):
        raise ValueError(f"an integer grid needs finite bounds, got low {low} and high {high}")
    return low.long(), high.long()


class GridEncoder(nn.Module):
    """The MiniGrid CNN of DCRL's authors (2x2 convolutions, 16/32/64) on conditioned codes.

    Input ``[*B, W, H, C]`` cells of integer codes (MiniGrid: object, color, state), each
    channel in ``[low_c, high_c]``. ``coding="scale"`` maps channel c to
    ``(x - low_c) / (high_c - low_c)`` in [0, 1]; ``coding="embed"`` looks each channel's code
    up in its own learned table (``embedding_dim`` per channel, as BabyAI's models embed
    MiniGrid's codes) and stacks the tables' outputs as the conv's input channels;
    ``coding="raw"`` feeds the codes as floats (the DCRL authors' input, for comparison). Raw codes
    (up to 10) would put the conv's outputs at the scale of the codes. Grids with both sides
    >= 7 use the rl-starter-files layout (a 2x2 max-pool after the first convolution); smaller
    ones (a 3x3 view, KeyCorridorS3R1's 7x3 grid) would shrink to nothing, so the pool is
    dropped and the first convolution pads by one.

    Args:
        width: grid width.
        height: grid height.
        low: per-channel lowest code, ``[C]`` (see :func:`code_bounds`).
        high: per-channel highest code, ``[C]``.
        coding: ``"scale"``, ``"embed"`` or ``"raw"``.
        embedding_dim: features per channel with ``coding="embed"``.

    Examples:
        >>> import torch
        >>> enc = GridEncoder(3, 3, torch.zeros(3), torch.tensor([10, 5, 3]))
        >>> enc(torch.zeros(5, 3, 3, 3, dtype=torch.uint8)).shape
        torch.Size([5, 256])
    """

    def __init__(
        self,
        width: int,
        height: int,
        low: torch.Tensor,
        high: torch.Tensor,
        coding: str = "scale",
        embedding_dim: int = 8,
    ) -> None:
        super().__init__()
        if coding not in GRID_CODINGS:
            raise ValueError(f"coding must be one of {GRID_CODINGS}, got {coding!r}")
        low, high = torch.as_tensor(low).long(), torch.as_tensor(high).long()
        if low.shape != high.shape or low.ndim != 1 or bool((high < low).any()):
            raise ValueError(f"bad code bounds: low {low.tolist()}, high {high.tolist()}")
        self.coding = coding
        channels = len(low)
        self.register_buffer("low", low, persistent=False)
        if coding == "embed":
            sizes = (high - low + 1).tolist()
            # one table for all channels, each channel's codes at its own offset
            offsets = torch.tensor([0, *sizes[:-1]]).cumsum(0)
            self.register_buffer("offsets", offsets - low, persistent=False)
            self.embedding = nn.Embedding(sum(sizes), embedding_dim)
            conv_in = channels * embedding_dim
        else:
            self.register_buffer("span", (high - low).clamp_min(1).float(), persistent=False)
            conv_in = channels
        if min(width, height) >= 7:
            self.conv = nn.Sequential(
                nn.Conv2d(conv_in, 16, 2),
                nn.ReLU(),
                nn.MaxPool2d(2),
                nn.Conv2d(16, 32, 2),
                nn.ReLU(),
                nn.Conv2d(32, 64, 2),
                nn.ReLU(),
            )
        else:
            self.conv = nn.Sequential(
                nn.Conv2d(conv_in, 16, 2, padding=1),
                nn.ReLU(),
                nn.Conv2d(16, 32, 2),
                nn.ReLU(),
                nn.Conv2d(32, 64, 2),
                nn.ReLU(),
            )
        with torch.no_grad():
            self.out_features = self.conv(torch.zeros(1, conv_in, width, height)).numel()

    def condition(self, grid: torch.Tensor) -> torch.Tensor:
        """``[N, W, H, C]`` codes -> ``[N, C', W, H]`` floats of a chosen scale."""
        if self.coding == "embed":
            x = self.embedding(grid.long() + self.offsets)  # [N, W, H, C, E]
            return x.flatten(-2).permute(0, 3, 1, 2)
        if self.coding == "raw":  # the authors' input: the codes as floats, for comparison
            return grid.float().permute(0, 3, 1, 2)
        return ((grid.float() - self.low) / self.span).permute(0, 3, 1, 2)

    def forward(self, grid: torch.Tensor) -> torch.Tensor:
        """Encode ``[*B, W, H, C]`` integer grids to ``[*B, out_features]``."""
        x, batch = _flatten_batch(grid, 3)
        x = self.conv(self.condition(x))
        return x.reshape(*batch, -1)


class ImageEncoder(nn.Module):
    """A small CNN for RGB frames ``[*B, H, W, 3]`` uint8 (MiniWorld's first-person view).

    Three strided convolutions (5x5, 5x5, 4x4, stride 2) from 48x48 pixels up; a smaller frame
    gets three 3x3 convolutions of stride 2 with padding, which fit any size.

    Examples:
        >>> import torch
        >>> ImageEncoder(60, 80)(torch.zeros(2, 60, 80, 3, dtype=torch.uint8)).shape
        torch.Size([2, 2240])
        >>> ImageEncoder(16, 24)(torch.zeros(2, 16, 24, 3, dtype=torch.uint8)).shape
        torch.Size([2, 384])
    """

    def __init__(self, height: int, width: int, channels: int = 3) -> None:
        super().__init__()
        if min(height, width) >= 48:
            kernels, paddings = (5, 5, 4), (0, 0, 0)
        else:
            kernels, paddings = (3, 3, 3), (1, 1, 1)
        widths = (channels, 32, 32, 64)
        layers = []
        for i, (kernel, padding) in enumerate(zip(kernels, paddings, strict=True)):
            layers += [nn.Conv2d(widths[i], widths[i + 1], kernel, stride=2, padding=padding)]
            layers += [nn.ReLU()]
        self.conv = nn.Sequential(*layers)
        with torch.no_grad():
            self.out_features = self.conv(torch.zeros(1, channels, height, width)).numel()

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        """Encode ``[*B, H, W, C]`` frames to ``[*B, out_features]``."""
        x, batch = _flatten_batch(image, 3)
        x = self.conv(x.permute(0, 3, 1, 2).float() / 255.0)
        return x.reshape(*batch, -1)


class VectorEncoder(nn.Module):
    """A vector input brought to a chosen scale from its spec, then flattened.

    Entries with finite bounds ``[low, high]`` map linearly to [-1, 1]; entries without (a
    cart's velocity) go through ``symlog(x) = sign(x) log(1 + |x|)``, which keeps small values
    and compresses large ones without any statistics to carry into deployment. One-hot and
    binary specs pass as they are (already 0/1).

    Examples:
        >>> import torch
        >>> from torchrl.data import Bounded, Unbounded
        >>> VectorEncoder(Bounded(-2.0, 2.0, (2,)))(torch.tensor([[-2.0, 1.0]]))
        tensor([[-1.0000,  0.5000]])
        >>> VectorEncoder(Unbounded((1,)))(torch.tensor([[-(torch.e - 1)]]))
        tensor([[-1.]])
    """

    def __init__(self, spec: TensorSpec) -> None:
        super().__init__()
        shape = spec.shape
        self.event_dims = len(shape)
        self.out_features = math.prod(shape)
        space = getattr(spec, "space", None)
        low, high = getattr(space, "low", None), getattr(space, "high", None)
        self.scaled = low is not None and high is not None
        if self.scaled:
            low = torch.as_tensor(low, dtype=torch.float64).expand(shape).reshape(-1)
            high = torch.as_tensor(high, dtype=torch.float64).expand(shape).reshape(-1)
            # TorchRL's Unbounded spec holds +-float32 max, gymnasium's Box(-inf, inf) infinities
            finite = (low.abs() < UNBOUNDED) & (high.abs() < UNBOUNDED)
            span = torch.where(finite, high - low, torch.ones_like(low)).clamp_min(1e-8)
            center = torch.where(finite, (high + low) / 2, torch.zeros_like(low))
            self.register_buffer("finite", finite, persistent=False)
            self.register_buffer("center", center.float(), persistent=False)
            self.register_buffer("half_span", (span / 2).float(), persistent=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``[*B, *shape]`` -> ``[*B, out_features]`` floats."""
        x = x.reshape(*x.shape[: x.ndim - self.event_dims], -1).float()
        if not self.scaled:
            return x
        scaled = (x - self.center) / self.half_span
        return torch.where(self.finite, scaled, torch.sign(x) * torch.log1p(x.abs()))


#: How the concatenated branch features are projected to the embedding (decision 14).
EMBEDDING_NORMS = ("layer", "layer_linear", "none")


def _is_code_grid(spec: TensorSpec) -> bool:
    """Whether ``spec`` is an integer ``[H, W, C]`` grid whose bounds say codes, not pixels.

    Its size says nothing: a MiniWorld frame may be smaller than a MiniGrid grid.
    """
    shape = spec.shape
    if len(shape) != 3 or shape[-1] not in (1, 3, 4) or spec.dtype.is_floating_point:
        return False
    try:
        _, high = code_bounds(spec)
    except ValueError:  # no finite bounds: not codes, whose scale the bounds must give
        return False
    return bool(high.max() < PIXEL_HIGH)


def is_conditioned_grid(spec: TensorSpec) -> bool:
    """Whether ``spec`` is a floating-point ``[W, H, C]`` grid with an ``Unbounded`` spec.

    That is what the state dials hand on (:mod:`torchrl_dcrl.envs.dials`): a grid already
    conditioned, any number of channels, which the grid encoder reads as it is.
    """
    return len(spec.shape) == 3 and spec.dtype.is_floating_point and isinstance(spec, Unbounded)


def _branch(key: str, spec: TensorSpec, grid_coding: str) -> nn.Module:
    shape = spec.shape
    if is_conditioned_grid(spec):  # the floats go to the convolutions as they are
        channels = shape[-1]
        return GridEncoder(shape[0], shape[1], [0] * channels, [1] * channels, coding="raw")
    if _is_code_grid(spec):
        return GridEncoder(shape[0], shape[1], *code_bounds(spec), coding=grid_coding)
    if len(shape) == 3 and shape[-1] in (1, 3, 4):
        return ImageEncoder(shape[0], shape[1], shape[2])
    if len(shape) <= 1:
        return VectorEncoder(spec)
    raise ValueError(
        f"no encoder for {key!r} of shape {tuple(shape)}: expected a vector or an image "
        "[H, W, C] with C in (1, 3, 4)"
    )


class ObservationEncoder(nn.Module):
    """Encode several inputs, concatenate, and project to a bounded-scale embedding.

    ``ReLU(LayerNorm(Linear(cat(branch_k(x_k)))))``. Each input gets a branch from its
    (unbatched) spec, which also fixes its conditioning: a :class:`GridEncoder` for small
    integer grids (MiniGrid views and full grids; codes scaled or embedded per channel), an
    :class:`ImageEncoder` for RGB frames (divided by 255), a :class:`VectorEncoder` for
    vectors (a one-hot heading, a POPGym observation, a state vector; scaled from their
    bounds). The layer norm keeps the embedding's scale fixed whatever the inputs, so a tanh
    head behind it (the oracle critic concatenates it with the LSTM's features in [-1, 1])
    starts unsaturated (docs/algorithm.md, decision 14); ``embedding_norm="none"`` drops it.

    Args:
        specs: ``{key: spec}`` in the order the inputs are passed to ``forward``; shapes
            without batch dims.
        out_features: size of the embedding.
        grid_coding: ``"scale"``, ``"embed"`` or ``"raw"`` for integer grids
            (:class:`GridEncoder`).
        embedding_norm: ``"layer"`` (default: Linear, LayerNorm, ReLU), ``"layer_linear"``
            (no ReLU) or ``"none"`` (Linear, ReLU).

    Examples:
        >>> import torch
        >>> from torchrl.data import Bounded, OneHot
        >>> enc = ObservationEncoder({"observation": Bounded(0, 10, (3, 3, 3), dtype=torch.uint8),
        ...                           "direction": OneHot(4)})
        >>> enc(torch.zeros(2, 3, 3, 3), torch.zeros(2, 4)).shape
        torch.Size([2, 64])
    """

    def __init__(
        self,
        specs: Mapping[str, TensorSpec],
        out_features: int = 64,
        *,
        grid_coding: str = "scale",
        embedding_norm: str = "layer",
    ) -> None:
        super().__init__()
        if not specs:
            raise ValueError("ObservationEncoder needs at least one input spec")
        if grid_coding not in GRID_CODINGS:
            raise ValueError(f"grid_coding must be one of {GRID_CODINGS}, got {grid_coding!r}")
        if embedding_norm not in EMBEDDING_NORMS:
            raise ValueError(
                f"embedding_norm must be one of {EMBEDDING_NORMS}, got {embedding_norm!r}"
            )
        self.keys = list(specs)
        self.branches = nn.ModuleList(_branch(k, s, grid_coding) for k, s in specs.items())
        width = sum(b.out_features for b in self.branches)
        layers = [nn.Linear(width, out_features)]
        if embedding_norm != "none":
            layers.append(nn.LayerNorm(out_features))
        if embedding_norm != "layer_linear":
            layers.append(nn.ReLU())
        self.projection = nn.Sequential(*layers)
        self.out_features = out_features
        orthogonal_init(self)

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        """Embed the inputs, in the order of ``specs``."""
        features = [branch(x) for branch, x in zip(self.branches, inputs, strict=True)]
        return self.projection(torch.cat(features, -1))
