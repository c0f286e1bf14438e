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
from ppg_lerobot.features import REVEALED
from ppg_lerobot.geometry import MapImages
from ppg_lerobot.integrity import verify_checksums
from ppg_lerobot.label_storage import has_labels
from ppg_lerobot.model import Crops, RevealPredictor, crop_origin
from ppg_lerobot.online_learning import TrialLearner
from ppg_lerobot.planner import PPG, PushChooser
from ppg_lerobot.revealed_space import RevealedSpace
from ppg_lerobot.scorers import MapState, NetworkScorer, RevealScorer, crops_of_planes

from .batch_inputs import check_labelled, crops_from_batch, observation_maps
from .configuration_srpnet import SRPNET, SRPNetConfig
from .labelled_crops import ValidationAP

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
            # lerobot-train: every file there at its size; ppg-check-dataset reads every byte first
            verify_checksums(dataset_meta.root, full=False)
        self.config = config
        self.model = RevealPredictor(
            config.setup.action_space,
            config.model_inputs,
            tuple(config.widths),
            config.predicts_height_drop,
            config.action_channels,
        )
        self.model.channels_last = config.compute_dtype == torch.bfloat16  # oneDNN's bf16 kernels want it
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
        self.validation = ValidationAP.for_dataset(dataset_meta, config.val_ap_freq)  # under lerobot-train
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
        loss, metrics = self.loss_on_crops(self.crops(batch))
        if self.training and self.validation is not None:
            self.validation.after_step(self)
        return loss, metrics

    def loss_on_crops(self, crops: Crops, generator: torch.Generator | None = None) -> tuple[torch.Tensor, dict]:
        if self.training:
            crops = self.augmentation(crops, generator)
        with self.autocast():
            out = self.model(crops)
        losses = self.model.loss(out, crops, self.config.huber_delta, self.config.height_loss_weight)
        return losses["loss"], {k: v.item() for k, v in losses.items() if k != "loss"}

    def autocast(self) -> torch.autocast:
        """The network's forward in the config's precision, resolved on this machine: bfloat16 autocast
        (weights and loss stay float32), or float32."""
        device = next(self.parameters()).device.type
        return torch.autocast(device, dtype=torch.bfloat16, enabled=self.config.compute_dtype == torch.bfloat16)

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

    def reveal_model(self) -> NetworkScorer:
        """The network as the planner uses it (see ``ppg_lerobot.scorers.NetworkScorer``; plans in eval mode)."""
        config = self.config
        return NetworkScorer(
            config.setup,
            self.model,
            config.reveal_threshold,
            config.compute_dtype,
            config.planner_batch_size,
            config.scoring,
        )

    def push_chooser(self, method: str | None = None, reveal_model: RevealScorer | None = None) -> PushChooser:
        """What picks the pushes in ``select_action``: PPG with this network (or with ``reveal_model`` built
        from it), or one of the baselines."""
        method = method or self.config.method
        setup, config = self.config.setup, self.config
        planner = {"planner": config.planner, "cem_settings": config.cem_settings, "revisit": config.revisit}
        if method != SRPNET:
            return baseline_chooser(method, setup, **planner)
        image_blind = not (config.use_rgb or config.use_height)
        label = "PPG w/ SRPNet" + (" (no image)" if image_blind else "")
        label += ", revisits learned from the trial" if config.revisit_from_trial else ""
        blur = config.model_inputs.height_scaling.median_blur
        model = reveal_model or self.reveal_model()
        label += f", force budget {config.force_budget_n:g} N" if config.force_budget_n is not None else ""
        learning = config.online_learning
        learner = None
        if learning.enabled:
            steps = f"{learning.steps} step" + ("s" if learning.steps > 1 else "")
            label += f", learning online ({steps} a push at lr {learning.lr:g})"
            learner = TrialLearner(self.model, setup, config.rule, learning, blur, config.loss_settings)
        return PPG(
            label,
            setup,
            model,
            blur,
            **planner,
            predicted_scale=config.predicted_area_scale,
            force_budget=config.force_budget,
            learner=learner,
        )

    def predict_action_chunk(self, batch: dict[str, torch.Tensor], **kwargs) -> torch.Tensor:
        """Refused: SRPNet plans one push at a time from the trial's state (C_t grows with every
        observation), so a chunk of pushes planned ahead does not exist, and planning one would change that
        state. LeRobot's chunked runners (RTC, the remote policy server) need it; sync inference does not."""
        raise NotImplementedError(
            "SRPNet plans one push at a time from the space revealed so far: use select_action "
            "(lerobot-eval, or lerobot-rollout with the default --inference.type=sync), not a chunked runner"
        )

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
