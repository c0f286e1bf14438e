"""SRPNet's decoder rewritten for planning: many pushes scored on one observation, fast on a CPU's matrix
units, and exact up to float rounding.

Three rewrites of ``SRPNet.decode`` (each one a linear identity, so fp32 scores equal a forward pass per
push up to rounding; tested):

- every up-sampling (2 x 2 stride-2 transposed conv) and the up-path half of the 3 x 3 convolution after it
  compose into one 4 x 4 stride-2 transposed conv: 2.3x fewer FLOPs at the largest level;
- what does not depend on the push (the skip half of each convolution, the up-sampling bias seen through
  the 3 x 3 zero padding, batch norm folded in) is a per-crop map, computed once per crop;
- the push-dependent rest (add the per-crop map, ReLU, the 1 x 1 head, bilinear resize, threshold, count)
  is one fused pass per level (``planning_kernels``, on a CPU, in float32 and in bfloat16).

Weights and activations are in ``dtype`` (bfloat16 on CPUs with AVX-512 BF16 / AMX, and on CUDA) and
channels_last, converted once when the decoder is built, never inside the per-push loop.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from .model import SRPNet, _folded

CHANNELS_LAST = torch.channels_last


def compose_up_and_conv(up_weight: torch.Tensor, conv_weight: torch.Tensor) -> torch.Tensor:
    """The 4 x 4 stride-2 (padding 1) transposed-conv kernel equal to a 2 x 2 stride-2 transposed conv
    (``up_weight`` (C_in, C_mid, 2, 2), no bias) followed by a 3 x 3 conv with zero padding 1
    (``conv_weight`` (C_out, C_mid, 3, 3), no bias): the response to a unit impulse at each input channel."""
    c_in = up_weight.shape[0]
    impulse = torch.zeros(c_in, c_in, 3, 3, dtype=torch.float64, device=up_weight.device)
    impulse[torch.arange(c_in), torch.arange(c_in), 1, 1] = 1.0
    up = F.conv_transpose2d(impulse, up_weight.double(), stride=2)  # (C_in, C_mid, 6, 6)
    return F.conv2d(up, conv_weight.double(), padding=1)[:, :, 1:5, 1:5]  # (C_in, C_out, 4, 4)


def max_pool_nonnegative(x: torch.Tensor) -> torch.Tensor:
    """2 x 2 max-pooling (floor) of non-negative (post-ReLU) channels_last x, on its bit patterns: IEEE
    floats >= 0 order as their bits read as integers do, and an integer maximum is 3x faster here than
    ``F.max_pool2d`` on bfloat16. Exact."""
    b, c, h, w = x.shape
    bits = x.permute(0, 2, 3, 1).view(torch.int16 if x.element_size() == 2 else torch.int32)
    pairs = bits[:, : h // 2 * 2, : w // 2 * 2].reshape(b, h // 2, 2, w // 2, 2 * c)
    rows = torch.maximum(pairs[:, :, 0], pairs[:, :, 1])
    return torch.maximum(rows[..., :c], rows[..., c:]).view(x.dtype).permute(0, 3, 1, 2)


def phase_kernel(kernel: torch.Tensor) -> torch.Tensor:
    """A 4 x 4 stride-2 (padding 1) transposed-conv kernel (C_in, C_out, 4, 4) as the 3 x 3 (padding 1)
    convolution (4 C_out, C_in, 3, 3) that computes its output in phase form: channel (2 r + s) * C_out + c
    at input pixel (m, n) is output channel c at (2 m + r, 2 n + s). A regular convolution runs about 3x
    faster than a transposed one here, and the fused passes read the phases where they are."""
    c_in, c_out = kernel.shape[:2]
    phases = torch.zeros(4 * c_out, c_in, 3, 3, dtype=kernel.dtype, device=kernel.device)
    for r in (0, 1):
        for s in (0, 1):
            block = phases[(2 * r + s) * c_out : (2 * r + s + 1) * c_out]
            for dr in (-1, 0, 1):
                for ds in (-1, 0, 1):
                    kr, ks = r + 1 - 2 * dr, s + 1 - 2 * ds  # out[2m + r] takes in[m + dr] through tap kr
                    if 0 <= kr <= 3 and 0 <= ks <= 3:
                        block[:, :, dr + 1, ds + 1] = kernel[:, :, kr, ks].T
    return phases


def _phase_up(x: torch.Tensor, phases: torch.Tensor, size: int) -> torch.Tensor:
    """The composed up-sampling of x (B, C_in, m, m) to ``size`` px, in phase form (B, 4 C, m', m')."""
    if size > 2 * x.shape[-1]:  # an odd size: one more output row and column, reached through zero padding
        x = F.pad(x, (0, 1, 0, 1))
    return F.conv2d(x, phases, padding=1)


def shuffle(phased: torch.Tensor, size: int) -> torch.Tensor:
    """Phase form (B, 4 C, m, m) -> (B, C, size, size) channels_last."""
    b, c4, m, _ = phased.shape
    c = c4 // 4
    full = phased.reshape(b, 2, 2, c, m, m).permute(0, 3, 4, 1, 5, 2).reshape(b, c, 2 * m, 2 * m)
    return full[..., :size, :size].contiguous(memory_format=CHANNELS_LAST)


def _add_relu(
    y: torch.Tensor, crop_map: torch.Tensor, crop_of: torch.Tensor, bias_map: torch.Tensor, size: int
) -> torch.Tensor:
    return torch.relu_(shuffle(y, size).add_(crop_map[crop_of]).add_(bias_map))


def _head_margin(
    y: torch.Tensor,
    crop_map: torch.Tensor,
    crop_of: torch.Tensor,
    bias_map: torch.Tensor,
    head: torch.Tensor,
    head_bias: float,
) -> torch.Tensor:
    """The last level's ReLU and the 1 x 1 head's logit margin: (B, 1, n, n) float32; ``y`` in phase form."""
    y = _add_relu(y, crop_map, crop_of, bias_map, crop_map.shape[-1]).float()
    return (y * head[None, :, None, None]).sum(1, keepdim=True) + head_bias


def _count(
    y: torch.Tensor,
    crop_map: torch.Tensor,
    crop_of: torch.Tensor,
    bias_map: torch.Tensor,
    head: torch.Tensor,
    head_bias: float,
    counted: torch.Tensor,
    margin: float | None,
) -> torch.Tensor:
    """The last level: ReLU, the head's logit margin, bilinear resize to the crop, then ``score_margins``
    (what ``planning_kernels.count_revealed`` fuses)."""
    logit_margin = _head_margin(y, crop_map, crop_of, bias_map, head, head_bias)
    if logit_margin.shape[-1] != counted.shape[-1]:
        logit_margin = F.interpolate(logit_margin, size=counted.shape[-2:], mode="bilinear", align_corners=False)
    return score_margins(logit_margin[:, 0], counted, margin)


def score_margins(logit_margin: torch.Tensor, counted: torch.Tensor, margin: float | None) -> torch.Tensor:
    """(B,) float32 score of (B, S, S) logit margins over the ``counted`` pixels: how many reach
    ``margin`` (the paper's thresholded count), or with ``margin=None`` the sum of their probabilities
    (the expected revealed pixels)."""
    if margin is None:
        return (torch.sigmoid(logit_margin.float()) * counted).sum((1, 2))
    return ((logit_margin >= margin) & counted).sum((1, 2), dtype=torch.int32).float()


class PlanningDecoder:
    """An eval-mode ``SRPNet``'s decoder prepared for planning in ``dtype`` on ``device``: composed
    kernels, folded batch norm, channels_last. Build it after the weights are final (it copies them)."""

    def __init__(self, net: SRPNet, dtype: torch.dtype, device: torch.device | str = "cpu"):
        if net.training:
            raise RuntimeError("PlanningDecoder folds batch norm's running statistics: call .eval() first")
        self.dtype, self.device = dtype, torch.device(device)
        fused = self.device.type == "cpu" and dtype in (torch.float32, torch.bfloat16)
        if fused:
            from . import planning_kernels  # numba: compiled on first use, loaded only when planning needs it

            self.add_relu, self.count_revealed = planning_kernels.add_relu, planning_kernels.count_revealed
        else:
            self.add_relu, self.count_revealed = _add_relu, _count
        with torch.no_grad():
            self.encoder = [self._cast(*_folded(block)) for block in net.encoder]
            self.bottleneck_channels = net.encoder[-1][0].out_channels
            self.action_branch = net.action_branch
            self.levels = []
            for i, (up, block) in enumerate(zip(net.up, net.decoder, strict=True)):
                weight, bias = _folded(block)
                c_up = up.out_channels
                own, skip = weight[:, :c_up], weight[:, c_up:]
                kernel = compose_up_and_conv(up.weight, own)
                self.levels.append(
                    {
                        "phases": self._kernel(phase_kernel(kernel)),
                        # level 0 splits its input into the bottleneck (per crop) and the action branch (per push)
                        "bottleneck": self._kernel(phase_kernel(kernel[: self.bottleneck_channels]))
                        if i == 0
                        else None,
                        "branch": self._kernel(phase_kernel(kernel[self.bottleneck_channels :])) if i == 0 else None,
                        "skip": self._kernel(skip),
                        "up_bias": up.bias.detach(),
                        "own": own.detach(),
                        "bias": bias.detach(),
                    }
                )
            weight, bias = net.head.weight[:, :, 0, 0], net.head.bias
            self.head = (weight[1] - weight[0]).float().to(self.device)
            self.head_bias = float(bias[1] - bias[0])
        self._bias_maps: dict[tuple[int, int], torch.Tensor] = {}
        self._branches: dict[bytes, torch.Tensor] = {}

    def _kernel(self, w: torch.Tensor) -> torch.Tensor:
        return w.to(self.device, self.dtype).contiguous(memory_format=CHANNELS_LAST)

    def _cast(self, weight: torch.Tensor, bias: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self._kernel(weight), bias.to(self.device, self.dtype)

    def to_input(self, images: torch.Tensor) -> torch.Tensor:
        return images.to(self.device, self.dtype).contiguous(memory_format=CHANNELS_LAST)

    def encode(self, images: torch.Tensor) -> list[torch.Tensor]:
        """The encoder's levels of each crop (``SRPNet.encode``), in the planning dtype and layout."""
        x, levels = self.to_input(images), []
        for i, (weight, bias) in enumerate(self.encoder):
            x = self._conv_relu(max_pool_nonnegative(x) if i else x, weight, bias)
            levels.append(x)
        return levels

    def _conv_relu(self, x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
        """relu(conv3x3(x)): on a CPU as one oneDNN call with the ReLU fused, else two."""
        if self.device.type == "cpu":
            return torch.ops.mkldnn._convolution_pointwise(x, weight, bias, [1, 1], [1, 1], [1, 1], 1, "relu", [], "")
        return torch.relu(F.conv2d(x, weight, bias, padding=1))

    def _branch_phases(self, codes: torch.Tensor, size: int) -> torch.Tensor:
        """The action branch's up-path term of each encoded push (rows of ``codes``), in phase form; each
        distinct push is computed once per decoder (planning steps see the same few hundred again)."""
        keys = [row.tobytes() for row in codes.cpu().numpy()]
        missing = list({key: i for i, key in enumerate(keys) if key not in self._branches}.values())
        if missing:
            bottleneck = size // 2  # the encoder max-pools with floor
            fresh = self.action_branch(codes[missing].to(self.device, torch.float32))[..., :bottleneck, :bottleneck]
            fresh = _phase_up(self.to_input(fresh), self.levels[0]["branch"], size)
            self._branches.update(zip((keys[i] for i in missing), fresh, strict=True))
        # stacked as (H, W, C) rows, so that the batch is channels_last without a second copy
        return torch.stack([self._branches[key].permute(1, 2, 0) for key in keys]).permute(0, 3, 1, 2)

    def _bias_map(self, i: int, size: int) -> torch.Tensor:
        """What level i's up-sampling bias and the 3 x 3 zero padding add: (1, C, size, size), fixed."""
        key = (i, size)
        if key not in self._bias_maps:
            level = self.levels[i]
            ones = level["up_bias"].float()[None, :, None, None].expand(1, -1, size, size)
            plane = F.conv2d(ones, level["own"].float(), level["bias"].float(), padding=1)
            self._bias_maps[key] = plane.to(self.device, self.dtype).contiguous(memory_format=CHANNELS_LAST)
        return self._bias_maps[key]

    def crop_maps(self, levels: list[torch.Tensor]) -> list[torch.Tensor]:
        """Per crop and decoder level, what depends on the crop but not on the push: (n, C, H, W) each.
        The fixed bias maps (``_bias_map``) are added in the per-push passes, not here."""
        skips = list(reversed(levels[:-1]))
        maps = []
        for i, (level, skip) in enumerate(zip(self.levels, skips, strict=True)):
            crop_map = F.conv2d(skip, level["skip"], None, padding=1)
            if i == 0:
                crop_map = crop_map + shuffle(
                    _phase_up(levels[-1], level["bottleneck"], skip.shape[-1]), skip.shape[-1]
                )
            maps.append(crop_map)
        return maps

    def _last_level(
        self, crop_maps: list[torch.Tensor], crop_of: torch.Tensor, actions: torch.Tensor | None
    ) -> torch.Tensor:
        """Push i on crop ``crop_of[i]`` up to the last level's up-path term (before its crop map and ReLU),
        in phase form."""
        first = crop_maps[0]
        crop_of = crop_of.to(self.device)
        if self.action_branch is not None:
            y = self._branch_phases(actions, first.shape[-1])
        else:
            m = (first.shape[-1] + 1) // 2
            shape = (len(crop_of), 4 * first.shape[1], m, m)
            y = torch.zeros(shape, dtype=self.dtype, device=self.device).contiguous(memory_format=CHANNELS_LAST)
        for i in range(1, len(self.levels)):
            size = crop_maps[i - 1].shape[-1]
            y = self.add_relu(y, crop_maps[i - 1], crop_of, self._bias_map(i - 1, size), size)
            y = _phase_up(y, self.levels[i]["phases"], crop_maps[i].shape[-1])
        return y

    def count(
        self,
        crop_maps: list[torch.Tensor],
        crop_of: torch.Tensor,
        actions: torch.Tensor | None,
        counted: torch.Tensor,
        margin: float | None,
    ) -> torch.Tensor:
        """(B,) score of push i on crop ``crop_of[i]`` over the pixels of ``counted`` (B, crop, crop):
        those predicted revealed (logit margin >= ``margin``), or with ``margin=None`` the sum of their
        probabilities. ``actions`` are the encoded pushes (None without them)."""
        y = self._last_level(crop_maps, crop_of, actions)
        bias_map = self._bias_map(len(self.levels) - 1, crop_maps[-1].shape[-1])
        crop_of, counted = crop_of.to(self.device), counted.to(self.device)
        return self.count_revealed(y, crop_maps[-1], crop_of, bias_map, self.head, self.head_bias, counted, margin)

    def logit_margins(
        self, crop_maps: list[torch.Tensor], crop_of: torch.Tensor, actions: torch.Tensor | None
    ) -> torch.Tensor:
        """(B, 1, n, n) float32 logit(revealed) - logit(not) at network resolution."""
        y = self._last_level(crop_maps, crop_of, actions)
        bias_map = self._bias_map(len(self.levels) - 1, crop_maps[-1].shape[-1])
        return _head_margin(y, crop_maps[-1], crop_of.to(self.device), bias_map, self.head, self.head_bias)
