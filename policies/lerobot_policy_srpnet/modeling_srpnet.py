"""SRPNet as a LeRobot policy: training on labelled interaction logs (``forward``) and loading, saving and
sharing like any LeRobot policy. The network and its inputs live in ``ppg_lerobot.model``."""

from __future__ import annotations

import logging
from pathlib import Path

import cv2
import numpy as np
import torch
from lerobot.policies.pretrained import PreTrainedPolicy

from ppg_lerobot.actions import Push
from ppg_lerobot.augmentation import Augmentation
from ppg_lerobot.baselines import baseline_chooser
from ppg_lerobot.features import HEIGHT_DROP, MAP_DEPTH_KEY, MAP_RGB_KEY, REVEALED
from ppg_lerobot.geometry import NO_DEPTH_BELOW_M, MapImages
from ppg_lerobot.integrity import verify_checksums
from ppg_lerobot.label_storage import batch_labels, has_labels
from ppg_lerobot.model import Crops, RevealPredictor, crop_at_pushes, crop_origin, median_blur
from ppg_lerobot.planner import (
    PPG,
    MapState,
    NetworkModel,
    PushChooser,
    RevealedSpace,
    RevealModel,
    crops_of_planes,
)

from .configuration_srpnet import DEPTH_UNITS, SRPNET, SRPNetConfig
from .model_card import model_card

logger = logging.getLogger(__name__)


class SRPNetPolicy(PreTrainedPolicy):
    config_class = SRPNetConfig
    name = "srpnet"

    def __init__(self, config: SRPNetConfig, **kwargs):
        super().__init__(config)
        config.validate_features()
        dataset_meta = kwargs.get("dataset_meta")
        if dataset_meta is not None:
            check_labelled(dataset_meta.features, config)
            verify_checksums(dataset_meta.root)  # lerobot-train: damage that decodes would train silently
        self.config = config
        self.model = RevealPredictor(
            config.setup.action_space,
            config.model_inputs,
            tuple(config.widths),
            config.predicts_height_drop,
            config.action_channels,
        )
        self.model.channels_last = config.dtype == "bfloat16"  # oneDNN's bf16 kernels want channels_last
        if config.compile_model:
            self.model.net.compile()  # in place: the state dict (and so checkpoints) keeps its keys
        self.augmentation = Augmentation(config.flip_augmentation, config.color_jitter)
        if torch.distributed.is_available() and torch.distributed.is_initialized():  # accelerate launch
            logger.info(
                "SRPNet trains in process %d of %d (%s)",
                torch.distributed.get_rank(),
                torch.distributed.get_world_size(),
                torch.distributed.get_backend(),
            )
        self.chooser = self.push_chooser()
        self.reset()

    @classmethod
    def from_pretrained(cls, pretrained_name_or_path, *args, **kwargs):
        try:
            return super().from_pretrained(pretrained_name_or_path, *args, **kwargs)
        except RuntimeError as err:  # torch's state-dict mismatch
            if "size mismatch" not in str(err) and "Missing key" not in str(err) and "Unexpected key" not in str(err):
                raise
            raise ValueError(
                f"The SRPNet weights at {pretrained_name_or_path} do not fit its config.json (was config.json edited, "
                f"or copied from another run?): {str(err).splitlines()[1].strip() if len(str(err).splitlines()) > 1 else err}"
            ) from err

    def generate_model_card(self, dataset_repo_id, model_type, license, tags, cfg=None, dataset_meta=None):
        """SRPNet's own card for ``lerobot-train --policy.push_to_hub=true`` (LeRobot's generic one would
        describe no inputs, outputs or use)."""
        training = None
        if cfg is not None:
            processes = torch.distributed.get_world_size() if torch.distributed.is_initialized() else 1
            training = {"steps": cfg.steps, "batch_size": cfg.batch_size, "processes": processes}
        card = model_card(self, None, self.config.repo_id, tags or [], dataset_repo_id, training)
        if license:
            card.data.license = license
        return card

    def get_optim_params(self) -> dict:
        return self.parameters()

    def reset(self):
        """A new trial: C_t starts again from the next observation, and the planner's random stream too."""
        self.revealed_space = RevealedSpace(self.config.setup, self.config.rule, target_mask(self.config))
        self.chooser.reset(np.random.default_rng(self.config.planner_seed))

    def crops(self, batch: dict[str, torch.Tensor]) -> Crops:
        """Cut the crops around each push from a batch of full workspace maps (and labels, when present)."""
        return crops_from_batch(batch, self.config)

    def forward(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict]:
        if not has_labels(batch):
            raise KeyError(f"The batch has no labels ({REVEALED}): train on a dataset labelled by ppg-label")
        return self.loss_on_crops(self.crops(batch))

    def loss_on_crops(self, crops: Crops, generator: torch.Generator | None = None) -> tuple[torch.Tensor, dict]:
        if self.training:
            crops = self.augmentation(crops, generator)
        with self.autocast():
            out = self.model(crops)
        losses = self.model.loss(out, crops, self.config.huber_delta, self.config.height_loss_weight)
        return losses["loss"], {k: v.item() for k, v in losses.items() if k != "loss"}

    def autocast(self) -> torch.autocast:
        """The network's forward in ``config.dtype``: bfloat16 autocast (weights and loss stay float32), or
        float32. lerobot-train's own autocast (from the same field) then changes nothing."""
        device = next(self.parameters()).device.type
        return torch.autocast(device, dtype=torch.bfloat16, enabled=self.config.dtype == "bfloat16")

    @torch.no_grad()
    def predict_revealed(self, crops: Crops) -> torch.Tensor:
        """(B, crop, crop) probability that each crop pixel is revealed by its push."""
        with self.autocast():
            out = self.model(crops)
        return self.model.revealed_probability(out)

    @torch.no_grad()
    def predicted_reveal(self, maps: MapImages, push: Push) -> np.ndarray:
        """The probability that ``push`` reveals each pixel of the workspace map (0 outside its crop), as
        the planner's model sees the maps."""
        config, wmap = self.config, self.config.setup.workspace_map
        state = MapState.from_maps(maps, config.model_inputs.height_scaling.median_blur)
        actions = torch.as_tensor(push.to_array(), dtype=torch.float32)[None]
        crops = crops_of_planes(wmap, state.planes(), actions, config.crop_size)
        was_training = self.training
        probability = self.eval().predict_revealed(crops)
        self.train(was_training)
        rows, cols = crop_origin(wmap, actions[:, 0], actions[:, 1], config.crop_size)
        full = np.zeros(wmap.shape, dtype=np.float32)
        r, c = int(rows[0]), int(cols[0])
        full[r : r + config.crop_size, c : c + config.crop_size] = probability[0].float().numpy()
        return full

    def reveal_model(self) -> NetworkModel:
        """The network as the planner uses it (see ``ppg_lerobot.planner.NetworkModel``; plans in eval mode)."""
        config = self.config
        return NetworkModel(
            config.setup,
            self.model,
            config.reveal_threshold,
            config.torch_dtype,
            config.planner_batch_size,
            config.scoring,
        )

    def push_chooser(self, method: str | None = None, reveal_model: RevealModel | None = None) -> PushChooser:
        """What picks the pushes in ``select_action``: PPG with this network (or with ``reveal_model`` built
        from it), or one of the baselines."""
        method = method or self.config.method
        setup, config = self.config.setup, self.config
        planner = {"planner": config.planner, "cem_settings": config.cem_settings, "revisit": config.revisit}
        if method != SRPNET:
            return baseline_chooser(method, setup, **planner)
        image_blind = not (config.use_rgb or config.use_height)
        label = "PPG w/ SRPNet" + (" (no image)" if image_blind else "")
        blur = config.model_inputs.height_scaling.median_blur
        return PPG(label, setup, reveal_model or self.reveal_model(), blur, **planner)

    def predict_action_chunk(self, batch: dict[str, torch.Tensor], **kwargs) -> torch.Tensor:
        return self.select_action(batch, **kwargs)[:, None]

    @torch.no_grad()
    def select_action(self, batch: dict[str, torch.Tensor], **kwargs) -> torch.Tensor:
        """One step of Algorithm 1: grow C_t by what the last push revealed (this observation against the
        previous one, by the label rule), then pick the grid push predicted to reveal the most new space
        (or the baseline's next push, with ``method`` set to one)."""
        self.eval()
        maps = observation_maps(batch, self.config)
        self.revealed_space.observe(maps)
        push = self.chooser.choose(maps, self.revealed_space.revealed)
        plan = self.chooser.last_plan
        planned = (
            ""
            if plan is None
            else f": {plan.score:.0f} new revealed px predicted ({self.config.planner}, {plan.evaluated} pushes scored)"
        )
        logger.info(
            "%s plans push %s%s, %d px revealed so far",
            self.chooser.name,
            np.round(push.to_array(), 3).tolist(),
            planned,
            int(self.revealed_space.revealed.sum()),
        )
        return torch.as_tensor(push.to_array(), dtype=torch.float32)[None]


def target_mask(config: SRPNetConfig) -> np.ndarray | None:
    """The targeted-revealing region on the workspace map, from a rectangle or a mask file."""
    wmap = config.setup.workspace_map
    if config.target_rect is not None:
        return wmap.rect_mask(*config.target_rect)
    if config.target_mask is None:
        return None
    path = Path(config.target_mask)
    if not path.is_file():
        raise FileNotFoundError(f"No target mask file at {path}")
    mask = np.load(path) if path.suffix == ".npy" else cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if mask is None or mask.shape[:2] != wmap.shape:
        found = None if mask is None else mask.shape
        raise ValueError(f"The target mask {path} must be a {wmap.shape} workspace-map image, got {found}")
    return np.asarray(mask).astype(bool)


def observation_maps(batch: dict[str, torch.Tensor], config: SRPNetConfig) -> MapImages:
    """One observation's workspace maps, as the planner and the label rule take them."""
    for key in (MAP_RGB_KEY, MAP_DEPTH_KEY):
        if key not in batch:
            raise KeyError(f"SRPNet plans from the workspace maps; the observation has no {key!r}")
    rgb, depth = batch[MAP_RGB_KEY], batch[MAP_DEPTH_KEY]
    if rgb.ndim == 3:
        rgb, depth = rgb[None], depth[None]
    if len(rgb) != 1:
        raise ValueError(
            f"SRPNet plans one trial at a time; got a batch of {len(rgb)} observations "
            "(run lerobot-eval with --eval.batch_size=1)"
        )
    rgb = rgb.float() / 255 if not rgb.is_floating_point() else rgb.float()
    height, valid = map_height(
        depth.reshape(1, 1, *depth.shape[-2:]), config.depth_unit, config.setup.workspace_map.depth_plane
    )
    return MapImages(
        rgb=(rgb[0].permute(1, 2, 0).cpu().numpy() * 255).round().astype(np.uint8),
        height=height[0, 0].cpu().numpy(),
        valid=valid[0].cpu().numpy(),
    )


def check_labelled(features: dict, config: SRPNetConfig) -> None:
    """Raise a ValueError naming the missing label streams of a dataset SRPNet is to train on."""
    needed = [REVEALED] + ([HEIGHT_DROP] if config.predicts_height_drop else [])
    missing = [k for k in needed if k not in features]
    if missing:
        raise ValueError(
            f"The dataset lacks the label streams {missing}; SRPNet trains on datasets labelled by ppg-label "
            "(a height-decrease head needs a rule that regresses it, such as the Dracaena's)"
        )


def map_height(depth: torch.Tensor, depth_unit: str, depth_plane: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Map depth (B, 1, H, W) in ``depth_unit`` -> height above the surface (m) and where it is valid."""
    depth_m = depth.float() * DEPTH_UNITS[depth_unit]
    if not torch.isfinite(depth_m).all():
        raise ValueError(f"{MAP_DEPTH_KEY} contains non-finite values")
    valid = depth_m >= NO_DEPTH_BELOW_M
    if not valid.any() and (depth_m > 0).any():  # metres read as mm: every reading under the cut-off
        raise ValueError(
            f"{MAP_DEPTH_KEY} has readings but none reaches {NO_DEPTH_BELOW_M} m read as {depth_unit!r}: is the "
            "depth in metres (a robot's observation, not a decoded dataset)? Pass --policy.depth_unit=m"
        )
    if valid.any() and depth_m[valid].max() > 2 * depth_plane:
        raise ValueError(
            f"{MAP_DEPTH_KEY} reaches {float(depth_m[valid].max()):.1f} m from a plane {depth_plane} m above the "
            f"surface: is the depth really in {depth_unit!r}? Set --policy.depth_unit to match "
            "--dataset.depth_output_unit"
        )
    return torch.where(valid, depth_plane - depth_m, 0.0), valid[:, 0]


def crops_from_batch(batch: dict[str, torch.Tensor], config: SRPNetConfig) -> Crops:
    """Crop each stream at the pushes first, then convert it: a batch of full maps is large, its crops
    are a quarter of it."""
    for key in (MAP_RGB_KEY, MAP_DEPTH_KEY, "action"):
        if key not in batch:
            raise KeyError(f"SRPNet needs {key!r} in its batch (a ppg workspace map and the push)")
    wmap, size = config.setup.workspace_map, config.crop_size
    actions = batch["action"].float()

    def crop(maps: torch.Tensor) -> torch.Tensor:
        return crop_at_pushes(wmap, maps, actions, size)

    blur = config.model_inputs.height_scaling.median_blur
    depth = batch[MAP_DEPTH_KEY]
    if blur:  # the median sees the whole map, as at planning time
        height, depth_valid = map_height(depth, config.depth_unit, wmap.depth_plane)
        height, depth_valid = crop(median_blur(height, blur)), crop(depth_valid[:, None])[:, 0]
    else:
        height, depth_valid = map_height(crop(depth), config.depth_unit, wmap.depth_plane)
    rgb = crop(batch[MAP_RGB_KEY])
    rgb = rgb.float() / 255 if not rgb.is_floating_point() else rgb.float()
    crops = Crops(rgb=rgb, height=height, depth_valid=depth_valid, actions=actions)
    if has_labels(batch):
        labels = batch_labels(batch, DEPTH_UNITS[config.depth_unit])
        crops.revealed = crop(labels.revealed[:, None])[:, 0]
        crops.valid = crop(labels.valid[:, None])[:, 0] & depth_valid
        if labels.height_drop is not None:
            crops.height_drop = crop(labels.height_drop[:, None])[:, 0]
    return crops
