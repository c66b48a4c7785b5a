"""Observation and state encoders, chosen from the env's specs."""

from __future__ import annotations

import math
from collections.abc import Mapping

import torch
from torch import nn
from torchrl.data import TensorSpec

__all__ = ["GridEncoder", "ImageEncoder", "ObservationEncoder", "orthogonal_init"]

#: Images whose sides are all at most this are MiniGrid-style grids of integer codes; larger
#: ones are RGB frames (MiniWorld renders 60x80).
MAX_GRID_SIDE = 32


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


class GridEncoder(nn.Module):
    """The MiniGrid CNN of DCRL's authors: three 2x2 convolutions (16/32/64) with ReLU.

    Input ``[*B, W, H, 3]`` cells of integer codes (object, color, state). Grids with both
    sides >= 7 use the rl-starter-files layout (a 2x2 max-pool after the first convolution);
    smaller ones (a 3x3 view, KeyCorridorS3R1's 7x3 grid) would shrink to nothing, so the pool
    is dropped and the first convolution pads by one.

    Examples:
        >>> import torch
        >>> GridEncoder(3, 3)(torch.zeros(5, 3, 3, 3, dtype=torch.uint8)).shape
        torch.Size([5, 256])
    """

    def __init__(self, width: int, height: int, channels: int = 3) -> None:
        super().__init__()
        if min(width, height) >= 7:
            self.conv = nn.Sequential(
                nn.Conv2d(channels, 16, 2),
                nn.ReLU(),
                nn.MaxPool2d(2),
                nn.Conv2d(16, 32, 2),
                nn.ReLU(),
                nn.Conv2d(32, 64, 2),
                nn.ReLU(),
            )
        else:
            self.conv = nn.Sequential(
                nn.Conv2d(channels, 16, 2, padding=1),
                nn.ReLU(),
                nn.Conv2d(16, 32, 2),
                nn.ReLU(),
                nn.Conv2d(32, 64, 2),
                nn.ReLU(),
            )
        with torch.no_grad():
            self.out_features = self.conv(torch.zeros(1, channels, width, height)).numel()

    def forward(self, grid: torch.Tensor) -> torch.Tensor:
        """Encode ``[*B, W, H, C]`` integer grids to ``[*B, out_features]``."""
        x, batch = _flatten_batch(grid, 3)
        x = self.conv(x.permute(0, 3, 1, 2).float())
        return x.reshape(*batch, -1)


class ImageEncoder(nn.Module):
    """A small CNN for RGB frames ``[*B, H, W, 3]`` uint8 (MiniWorld's first-person view).

    Examples:
        >>> import torch
        >>> ImageEncoder(60, 80)(torch.zeros(2, 60, 80, 3, dtype=torch.uint8)).shape
        torch.Size([2, 2240])
    """

    def __init__(self, height: int, width: int, channels: int = 3) -> None:
        super().__init__()
        self.conv = nn.Sequential(
            nn.Conv2d(channels, 32, 5, stride=2),
            nn.ReLU(),
            nn.Conv2d(32, 32, 5, stride=2),
            nn.ReLU(),
            nn.Conv2d(32, 64, 4, stride=2),
            nn.ReLU(),
        )
        with torch.no_grad():
            self.out_features = self.conv(torch.zeros(1, channels, height, width)).numel()

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        """Encode ``[*B, H, W, C]`` frames to ``[*B, out_features]``."""
        x, batch = _flatten_batch(image, 3)
        x = self.conv(x.permute(0, 3, 1, 2).float() / 255.0)
        return x.reshape(*batch, -1)


class _Flatten(nn.Module):
    def __init__(self, shape: torch.Size) -> None:
        super().__init__()
        self.event_dims = len(shape)
        self.out_features = math.prod(shape)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x.reshape(*x.shape[: x.ndim - self.event_dims], -1).float()


def _branch(key: str, spec: TensorSpec) -> nn.Module:
    shape = spec.shape
    if len(shape) == 3 and shape[-1] in (1, 3, 4):
        if max(shape[0], shape[1]) <= MAX_GRID_SIDE:
            return GridEncoder(shape[0], shape[1], shape[2])
        return ImageEncoder(shape[0], shape[1], shape[2])
    if len(shape) <= 1:
        return _Flatten(shape)
    raise ValueError(
        f"no encoder for {key!r} of shape {tuple(shape)}: expected a vector or an image "
        "[H, W, C] with C in (1, 3, 4)"
    )


class ObservationEncoder(nn.Module):
    """Encode several inputs, concatenate, and project: ``ReLU(Linear(cat(branch_k(x_k))))``.

    Each input gets a branch from its (unbatched) spec: a :class:`GridEncoder` for small
    integer grids (MiniGrid views and full grids), an :class:`ImageEncoder` for RGB frames, a
    flatten for vectors (a one-hot direction, a POPGym observation, a state vector).

    Args:
        specs: ``{key: spec}`` in the order the inputs are passed to ``forward``; shapes
            without batch dims.
        out_features: size of the embedding.

    Examples:
        >>> import torch
        >>> from torchrl.data import Bounded, OneHot
        >>> enc = ObservationEncoder({"observation": Bounded(0, 255, (3, 3, 3), dtype=torch.uint8),
        ...                           "direction": OneHot(4)})
        >>> enc(torch.zeros(2, 3, 3, 3), torch.zeros(2, 4)).shape
        torch.Size([2, 64])
    """

    def __init__(self, specs: Mapping[str, TensorSpec], out_features: int = 64) -> None:
        super().__init__()
        if not specs:
            raise ValueError("ObservationEncoder needs at least one input spec")
        self.keys = list(specs)
        self.branches = nn.ModuleList(_branch(k, s) for k, s in specs.items())
        width = sum(b.out_features for b in self.branches)
        self.projection = nn.Sequential(nn.Linear(width, out_features), nn.ReLU())
        self.out_features = out_features
        orthogonal_init(self)

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        """Embed the inputs, in the order of ``specs``."""
        features = [branch(x) for branch, x in zip(self.branches, inputs, strict=True)]
        return self.projection(torch.cat(features, -1))
