"""SRPNet: a UNet that predicts where a push will reveal space, from a map crop centred at the push start.

Pure torch, no LeRobot: the policy package adapts it. The crop is cut from the workspace map at the
push start (``crop_at_pushes``), the push is encoded as a vector (``ActionEncoder``), and the network
predicts per-pixel "revealed" logits (plus, for the Dracaena, the height decrease) over the crop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from torch.nn.utils.fusion import fuse_conv_bn_weights

from .actions import ActionSpace
from .geometry import WorkspaceMap

MAX_PUSH_LENGTH = 0.15  # m; the end point is normalised by it


@dataclass(frozen=True)
class HeightScaling:
    """Height channel: clip(h, minimum, minimum + span) mapped to [0, 1], invalid pixels 0."""

    minimum: float
    span: float
    median_blur: int = 0  # odd kernel size of a median over the whole map before cropping; 0 = none


@dataclass
class Crops:
    """A batch of map crops and, when training or evaluating, their labels.

    rgb (B, 3, S, S) in [0, 1]; height (B, 1, S, S) in metres with 0 where ``depth_valid`` is false;
    actions (B, 5) pushes; revealed / valid (B, S, S) bool; height_drop (B, S, S) metres.
    """

    rgb: torch.Tensor
    height: torch.Tensor
    depth_valid: torch.Tensor
    actions: torch.Tensor
    revealed: torch.Tensor | None = None
    valid: torch.Tensor | None = None
    height_drop: torch.Tensor | None = None

    def select(self, index) -> Crops:
        return Crops(**{k: None if v is None else v[index] for k, v in self.__dict__.items()})

    def to(self, device) -> Crops:
        return Crops(**{k: None if v is None else v.to(device) for k, v in self.__dict__.items()})

    @staticmethod
    def concatenate(parts: list[Crops]) -> Crops:
        """One batch of several, in order."""
        fields = parts[0].__dict__.keys()
        return Crops(
            **{k: None if getattr(parts[0], k) is None else torch.cat([getattr(p, k) for p in parts]) for k in fields}
        )

    def labelled(self, revealed: torch.Tensor, valid: torch.Tensor, height_drop: torch.Tensor | None) -> Crops:
        """These crops with their labels, cut at the same pushes: a pixel counts in the loss only where both
        the label and the crop's depth are valid."""
        return Crops(
            self.rgb, self.height, self.depth_valid, self.actions, revealed, valid & self.depth_valid, height_drop
        )


def crop_origin(wmap: WorkspaceMap, x, y, size: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Top-left (row, col) of the size x size crops centred at workspace points (x, y)."""
    x = torch.as_tensor(x, dtype=torch.float64)
    y = torch.as_tensor(y, dtype=torch.float64)
    # pixel centres are integers, so a point's pixel-edge coordinate is its centre coordinate + 0.5
    col = (x - wmap.x_min) / wmap.resolution
    row = (wmap.y_max - y) / wmap.resolution
    return torch.round(row - size / 2).long(), torch.round(col - size / 2).long()


def _leaves_map(rows: torch.Tensor, cols: torch.Tensor, size: int, shape: tuple[int, int]) -> torch.Tensor:
    return (rows < 0) | (cols < 0) | (rows + size > shape[0]) | (cols + size > shape[1])


def check_crop_fits(wmap: WorkspaceMap, space: ActionSpace, size: int) -> None:
    """Raise ValueError when a crop of ``size`` around some push start of ``space`` leaves the map."""
    r = space.region
    rows, cols = crop_origin(wmap, torch.tensor([r.x_min, r.x_max]), torch.tensor([r.y_max, r.y_min]), size)
    if _leaves_map(rows, cols, size, wmap.shape).any():
        raise ValueError(
            f"A {size} x {size} px crop around a push start at the edge of the action region "
            f"x in [{r.x_min}, {r.x_max}], y in [{r.y_min}, {r.y_max}] m leaves the {wmap.rows} x {wmap.cols} "
            f"workspace map at {wmap.resolution * 1000:g} mm/px; choose a smaller crop_size"
        )


def crop_at_pushes(wmap: WorkspaceMap, maps: torch.Tensor, actions: torch.Tensor, size: int) -> torch.Tensor:
    """Cut (B, C, size, size) crops of (B, C, H, W) maps centred at each push's start."""
    rows, cols = crop_origin(wmap, actions[:, 0].cpu(), actions[:, 1].cpu(), size)
    bad = _leaves_map(rows, cols, size, tuple(maps.shape[-2:]))
    if bad.any():
        i = int(bad.nonzero()[0])
        raise ValueError(
            f"The {size} px crop around push start ({float(actions[i, 0]):.3f}, {float(actions[i, 1]):.3f}) m "
            f"leaves the {tuple(maps.shape[-2:])} map"
        )
    return torch.stack(
        [m[..., r : r + size, c : c + size] for m, r, c in zip(maps, rows.tolist(), cols.tolist(), strict=True)]
    )


def crops_of_one_map(
    wmap: WorkspaceMap,
    planes: torch.Tensor,
    actions: torch.Tensor,
    size: int,
    step: int = 1,
    channels_last: bool = False,
) -> torch.Tensor:
    """(B, C, size // step, size // step) crops of one (C, H, W) map, centred at each push's start (every
    ``step``-th pixel): as ``crop_at_pushes``, bounds checked, but gathered from a view of all the map's
    windows; with ``channels_last``, gathered as (B, n, n, C), which is channels_last memory where ``planes``
    is stored channel-last (as ``RevealPredictor.planning_map`` is), so no copy converts them later."""
    rows, cols = crop_origin(wmap, actions[:, 0].cpu(), actions[:, 1].cpu(), size)
    if _leaves_map(rows, cols, size, tuple(planes.shape[-2:])).any():
        crop_at_pushes(wmap, planes[None].expand(len(actions), -1, -1, -1), actions, size)  # raises, naming the push
    windows = planes.unfold(1, size, 1).unfold(2, size, 1)[..., ::step, ::step]  # (C, H', W', n, n), a view
    if channels_last:  # gathered as (B, n, n, C)
        return windows.permute(1, 2, 3, 4, 0)[rows, cols].permute(0, 3, 1, 2)
    return windows[:, rows, cols].transpose(0, 1)


class ActionEncoder:
    """The push as the network sees it: one-hot angle, one-hot insertion height (when there are several)
    and the end point relative to the start, [(d cos t + 0.15) / 0.3, (d sin t + 0.15) / 0.3]."""

    def __init__(self, space: ActionSpace):
        self.angles = torch.tensor(space.angles, dtype=torch.float32)
        self.z_levels = torch.tensor(space.z_levels, dtype=torch.float32)

    @property
    def size(self) -> int:
        return len(self.angles) + (len(self.z_levels) if len(self.z_levels) > 1 else 0) + 2

    def __call__(self, actions: torch.Tensor) -> torch.Tensor:
        actions = actions.float()
        theta, length = actions[:, 3], actions[:, 4].clamp(min=0.0)
        diff = torch.remainder(theta[:, None] - self.angles.to(actions.device)[None] + math.pi, 2 * math.pi)
        parts = [F.one_hot((diff - math.pi).abs().argmin(1), len(self.angles)).float()]
        if len(self.z_levels) > 1:
            z_index = (actions[:, 2:3] - self.z_levels.to(actions.device)[None]).abs().argmin(1)
            parts.append(F.one_hot(z_index, len(self.z_levels)).float())
        end = torch.stack([length * torch.cos(theta), length * torch.sin(theta)], 1)
        parts.append((end + MAX_PUSH_LENGTH) / (2 * MAX_PUSH_LENGTH))
        return torch.cat(parts, 1)


def mirror_actions(actions: torch.Tensor) -> torch.Tensor:
    """The pushes of horizontally mirrored crops: theta -> pi - theta (wrapped to [0, 2 pi)), x about the
    start, so only the direction changes; z and length are unchanged."""
    mirrored = actions.clone()
    mirrored[:, 3] = torch.remainder(math.pi - actions[:, 3], 2 * math.pi)
    return mirrored


def median_blur(height: torch.Tensor, kernel: int) -> torch.Tensor:
    """5 x 5 (``kernel``) median of each (B, 1, H, W) height map, as the authors blur the Dracaena's heights
    before cropping. OpenCV on the CPU: it is input preparation, with no gradient."""
    if not kernel:
        return height
    blurred = [cv2.medianBlur(np.ascontiguousarray(h[0].float().cpu().numpy()), kernel) for h in height]
    return torch.from_numpy(np.stack(blurred)[:, None]).to(height.device)


def _folded(block: nn.Sequential) -> tuple[torch.Tensor, torch.Tensor]:
    """The weight and bias of conv + batch norm (running statistics) as one convolution."""
    conv, norm = block[0], block[1]
    weight, bias = fuse_conv_bn_weights(
        conv.weight, conv.bias, norm.running_mean, norm.running_var, norm.eps, norm.weight, norm.bias
    )
    return weight.detach(), bias.detach()


def _conv(c_in: int, c_out: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(c_in, c_out, 3, padding=1), nn.BatchNorm2d(c_out), nn.ReLU(inplace=True))


class SRPNet(nn.Module):
    """UNet: a 3x3 conv + BN + ReLU per level with 2x max-pooling (encoder), an action branch of
    transposed convolutions concatenated at the bottleneck, and transposed-conv up-sampling with skip
    connections (decoder). Outputs 2 "revealed" logits per pixel, plus one height-decrease channel
    when ``height_head``. Without RGB and height the encoder sees a constant channel, so the prediction
    depends on the push alone (the paper's "no image" model)."""

    def __init__(
        self,
        input_size: int,
        widths: tuple[int, ...],
        in_channels: int,
        action_size: int,
        action_channels: int = 128,
        height_head: bool = False,
    ):
        super().__init__()
        self.encoder = nn.ModuleList(
            _conv(c_in, c_out) for c_in, c_out in zip((in_channels, *widths[:-1]), widths, strict=True)
        )
        bottleneck_size = input_size
        for _ in widths[1:]:
            bottleneck_size //= 2
        if bottleneck_size < 1:
            raise ValueError(f"{len(widths)} levels halve a {input_size} px input below 1 px; use fewer levels")
        self.action_branch = None
        if action_size:
            layers = [nn.Linear(action_size, 64), nn.ReLU(inplace=True), nn.Unflatten(1, (64, 1, 1))]
            for i in range(max(1, math.ceil(math.log2(bottleneck_size)))):  # 1 x 1 doubled past the bottleneck
                layers += [nn.ConvTranspose2d(64 if i == 0 else action_channels, action_channels, 2, 2), nn.ReLU(True)]
            self.action_branch = nn.Sequential(*layers)
        c = widths[-1] + (action_channels if action_size else 0)
        self.up, self.decoder = nn.ModuleList(), nn.ModuleList()
        for skip in reversed(widths[:-1]):
            self.up.append(nn.ConvTranspose2d(c, skip, 2, stride=2))
            self.decoder.append(_conv(2 * skip, skip))
            c = skip
        self.head = nn.Conv2d(c, 2 + height_head, 1)

    def encode(self, image: torch.Tensor) -> list[torch.Tensor]:
        """The encoder's output of every level, the bottleneck last; it does not depend on the push."""
        levels = []
        x = image
        for i, block in enumerate(self.encoder):
            x = block(F.max_pool2d(x, 2) if i else x)
            levels.append(x)
        return levels

    def decode(self, levels: list[torch.Tensor], action: torch.Tensor | None) -> torch.Tensor:
        x = levels[-1]
        if self.action_branch is not None:
            x = torch.cat([x, self.action_branch(action)[..., : x.shape[-2], : x.shape[-1]]], 1)
        for up, block, skip in zip(self.up, self.decoder, reversed(levels[:-1]), strict=True):
            x = block(torch.cat([up(x, output_size=skip.shape[-2:]), skip], 1))
        return self.head(x)

    def forward(self, image: torch.Tensor, action: torch.Tensor | None) -> torch.Tensor:
        return self.decode(self.encode(image), action)


@dataclass(frozen=True)
class ModelInputs:
    """Which inputs SRPNet sees and at what size; one flag per ablation of the paper's Table 1."""

    crop_size: int  # map pixels cut around the push start
    network_size: int  # the crop is resized to this before the UNet (equal: full resolution)
    height_scaling: HeightScaling
    use_rgb: bool = True
    use_height: bool = True
    use_action: bool = True

    @property
    def channels(self) -> int:
        return 3 * self.use_rgb + self.use_height or 1


class RevealPredictor(nn.Module):
    """SRPNet with its input encoding: map crops and pushes in, per-pixel logits over the crop out."""

    def __init__(
        self,
        space: ActionSpace,
        inputs: ModelInputs,
        widths: tuple[int, ...],
        height_head: bool,
        action_channels: int = 128,
    ):
        super().__init__()
        if inputs.crop_size % inputs.network_size:
            raise ValueError(f"crop_size {inputs.crop_size} must be a multiple of network_size {inputs.network_size}")
        self.inputs = inputs
        self.height_head = height_head
        self.channels_last = False  # run the convolutions on channels_last activations (oneDNN's bf16 layout)
        self.encode_action = ActionEncoder(space)
        action_size = self.encode_action.size if inputs.use_action else 0
        self.net = SRPNet(
            inputs.network_size, tuple(widths), inputs.channels, action_size, action_channels, height_head=height_head
        )

    def image(self, crops: Crops) -> torch.Tensor:
        factor = self.inputs.crop_size // self.inputs.network_size
        image = self._channels(crops.rgb, crops.height, crops.depth_valid)
        return F.avg_pool2d(image, factor) if factor > 1 else image

    def _channels(self, rgb: torch.Tensor, height: torch.Tensor, depth_valid: torch.Tensor) -> torch.Tensor:
        """The network's input channels at map resolution: RGB and the scaled height, or a constant."""
        parts = []
        if self.inputs.use_rgb:
            parts.append(rgb.float())
        if self.inputs.use_height:
            scaling = self.inputs.height_scaling
            scaled = ((height.float() - scaling.minimum) / scaling.span).clamp(0.0, 1.0)
            parts.append(torch.where(depth_valid[:, None], scaled, 0.0))
        if not parts:
            parts.append(torch.ones_like(height, dtype=torch.float32))
        return torch.cat(parts, 1)

    def forward(self, crops: Crops) -> torch.Tensor:
        """(B, 2 [+1], crop, crop): revealed logits (and height decrease) at crop resolution, float32."""
        image = self.image(crops)
        if self.channels_last:  # activations only: the weights (and so optimizer states, checkpoints) stay NCHW
            image = image.contiguous(memory_format=torch.channels_last)
        return self._at_crop_size(self.net(image, self._action(crops.actions)).float())

    # Planning: many pushes on one observation. Exact rewrites of ``forward`` (up to float rounding).

    def planning_map(self, rgb: torch.Tensor, height: torch.Tensor, depth_valid: torch.Tensor) -> torch.Tensor:
        """(C, H', W'): the input channels of a whole map (rgb (3, H, W), height (1, H, W)), averaged over
        the pooling window at every offset, so that any crop's pooled image is a strided slice of it. Stored
        channel-last (H', W', C), so that ``images_at`` gathers channels_last crops in one copy."""
        image = self._channels(rgb[None], height[None], depth_valid[None])
        factor = self.inputs.crop_size // self.inputs.network_size
        pooled = (F.avg_pool2d(image, factor, stride=1) if factor > 1 else image)[0]
        return pooled.permute(1, 2, 0).contiguous().permute(2, 0, 1)

    def images_at(self, wmap: WorkspaceMap, planning_map: torch.Tensor, starts: torch.Tensor) -> torch.Tensor:
        """(B, C, n, n), channels_last: the pooled images of the crops around push starts (B, 2)."""
        step = self.inputs.crop_size // self.inputs.network_size
        return crops_of_one_map(wmap, planning_map, starts, self.inputs.crop_size, step, channels_last=True)

    @property
    def image_blind(self) -> bool:
        """Without RGB and height every crop is the same constant image (the paper's "no image" model)."""
        return not (self.inputs.use_rgb or self.inputs.use_height)

    def _action(self, actions: torch.Tensor) -> torch.Tensor | None:
        return self.encode_action(actions) if self.inputs.use_action else None

    def _at_crop_size(self, out: torch.Tensor) -> torch.Tensor:
        if self.inputs.network_size != self.inputs.crop_size:
            out = F.interpolate(out, size=(self.inputs.crop_size,) * 2, mode="bilinear", align_corners=False)
        return out

    @staticmethod
    def revealed_probability(out: torch.Tensor) -> torch.Tensor:
        return out[:, :2].softmax(1)[:, 1]

    def loss(self, out: torch.Tensor, crops: Crops, huber_delta: float, height_weight: float) -> dict:
        """Per-pixel cross-entropy over valid pixels (sum / number of valid pixels), plus the Huber loss of
        the height decrease over the same pixels when the model has that head."""
        valid = crops.valid.float()
        n_valid = valid.sum().clamp(min=1.0)
        ce = F.cross_entropy(out[:, :2], crops.revealed.long(), reduction="none")
        losses = {"ce": (ce * valid).sum() / n_valid}
        if self.height_head:
            if crops.height_drop is None:
                raise ValueError("The model has a height-decrease head but the batch has no height_drop label")
            huber = F.huber_loss(out[:, 2], crops.height_drop.float(), delta=huber_delta, reduction="none")
            losses["height"] = (huber * valid).sum() / n_valid
        losses["loss"] = losses["ce"] + height_weight * losses.get("height", 0.0)
        return losses
