"""Training-time augmentation of SRPNet crops (the authors': each with p = 0.5, train split only)."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from .model import Crops, mirror_actions


@dataclass(frozen=True)
class Augmentation:
    flip: bool = True  # mirror crops, masks and the push together (theta -> pi - theta)
    color_jitter: float = 0.5  # brightness, contrast, saturation and hue strength on RGB; 0 = off
    probability: float = 0.5

    def __call__(self, crops: Crops, generator: torch.Generator | None = None) -> Crops:
        if self.flip:
            chosen = torch.rand(len(crops.actions), generator=generator) < self.probability
            crops = flip_crops(crops, chosen)
        if self.color_jitter:
            chosen = torch.rand(len(crops.actions), generator=generator) < self.probability
            crops = jitter_colours(crops, chosen, self.color_jitter, generator)
        return crops


def flip_crops(crops: Crops, chosen: torch.Tensor) -> Crops:
    """Mirror the chosen crops left-right, with their labels and pushes."""
    if not chosen.any():
        return crops
    fields = {}
    for name, value in crops.__dict__.items():
        if value is None:
            fields[name] = None
        elif name == "actions":
            fields[name] = torch.where(chosen.to(value.device)[:, None], mirror_actions(value), value)
        else:
            where = chosen.to(value.device).view(-1, *([1] * (value.ndim - 1)))
            fields[name] = torch.where(where, value.flip(-1), value)
    return Crops(**fields)


def jitter_colours(crops: Crops, chosen: torch.Tensor, strength: float, generator: torch.Generator | None) -> Crops:
    """ColorJitter(strength, strength, strength, hue) of the chosen crops' RGB only, each crop with its own
    factors: brightness, contrast and saturation as torchvision blends them, and the hue rotated in YIQ
    space, a linear stand-in for torchvision's HSV round trip that is batched and far faster on a CPU."""
    if not chosen.any():
        return crops
    n = len(chosen)

    def factors(low: float, high: float) -> torch.Tensor:
        return (low + (high - low) * torch.rand(n, generator=generator)).view(n, 1, 1, 1)

    rgb = crops.rgb.float()
    brightness, contrast, saturation = (factors(max(0.0, 1 - strength), 1 + strength) for _ in range(3))
    hue = factors(-min(strength, 0.5), min(strength, 0.5)) * 2 * torch.pi
    out = (rgb * brightness).clamp(0, 1)
    mean = _gray(out).mean((-2, -1), keepdim=True)
    out = (contrast * out + (1 - contrast) * mean).clamp(0, 1)
    out = (saturation * out + (1 - saturation) * _gray(out)).clamp(0, 1)
    yiq = torch.einsum("ij,bjhw->bihw", _RGB_TO_YIQ, out)
    cos, sin = torch.cos(hue), torch.sin(hue)
    i, q = yiq[:, 1:2] * cos - yiq[:, 2:3] * sin, yiq[:, 1:2] * sin + yiq[:, 2:3] * cos
    out = torch.einsum("ij,bjhw->bihw", _YIQ_TO_RGB, torch.cat([yiq[:, :1], i, q], 1)).clamp(0, 1)
    return Crops(**{**crops.__dict__, "rgb": torch.where(chosen.view(n, 1, 1, 1), out, rgb)})


def _gray(rgb: torch.Tensor) -> torch.Tensor:
    return (0.299 * rgb[:, 0:1] + 0.587 * rgb[:, 1:2] + 0.114 * rgb[:, 2:3]).expand_as(rgb)


_RGB_TO_YIQ = torch.tensor([[0.299, 0.587, 0.114], [0.596, -0.274, -0.322], [0.211, -0.523, 0.312]])
_YIQ_TO_RGB = torch.linalg.inv(_RGB_TO_YIQ)
