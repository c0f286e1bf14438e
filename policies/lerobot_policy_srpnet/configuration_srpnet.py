"""SRPNet's LeRobot config: model, inputs, the ablation switches of the paper's Table 1, and training."""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field

import torch
from lerobot.configs import NormalizationMode, PreTrainedConfig
from lerobot.configs.types import FeatureType
from lerobot.optim import AdamConfig

from ppg_lerobot.actions import ACTION_NAMES
from ppg_lerobot.baselines import baseline_names
from ppg_lerobot.features import LABEL_KEYS, MAP_DEPTH_KEY, MAP_RGB_KEY, PUSH_LOAD
from ppg_lerobot.force_model import ForceModel, default_force_model_path
from ppg_lerobot.labels import check_rule, get_rule
from ppg_lerobot.model import ModelInputs, check_crop_fits
from ppg_lerobot.online_learning import LossSettings, OnlineLearning
from ppg_lerobot.planner import ForceBudget, RevisitDiscount
from ppg_lerobot.plants import PlantSetup, get_plant, known_plants
from ppg_lerobot.precision import AUTO, check_precision, resolve_precision
from ppg_lerobot.scorers import check_scoring
from ppg_lerobot.search import PLANNERS, CEMSettings

DEPTH_UNITS = {"mm": 1e-3, "m": 1.0}


def check_depth_unit(unit: str) -> None:
    if unit not in DEPTH_UNITS:
        raise ValueError(f"depth_unit must be one of {sorted(DEPTH_UNITS)}, got {unit!r}")


PAPER_REVEAL_THRESHOLD = 0.5


@dataclass(frozen=True)
class NetworkPreset:
    """A network size: what --policy.preset fills in for the fields left unset."""

    widths: tuple[int, ...]
    network_size: int
    action_channels: int
    optimizer_lr: float


NETWORK_PRESETS = {
    # the authors': Adam at 1e-5 for 100 epochs on a GPU
    "paper": NetworkPreset((64, 64, 128, 256, 512), network_size=200, action_channels=128, optimizer_lr=1e-5),
    # the project's checkpoints: a quarter of the widths at half the resolution, trained briefly at 1e-3
    "cpu": NetworkPreset((16, 16, 32, 64, 128), network_size=100, action_channels=128, optimizer_lr=1e-3),
    # the cpu widths at the paper's resolution (4x the FLOPs): the vines checkpoint's (pretrained/README.md)
    "cpu_200px": NetworkPreset((16, 16, 32, 64, 128), network_size=200, action_channels=128, optimizer_lr=1e-3),
}
# Fields that change how a trained SRPNet plans, where it runs or how it is shared, never what training
# makes of it: a training state stays the run's whatever they are (training_signature)
NON_TRAINING_FIELDS = frozenset(
    {
        "trust_remote_code", "device", "use_amp", "use_peft", "push_to_hub", "repo_id", "private", "tags", "license",
        "pretrained_path", "pretrained_revision", "compile_model", "val_ap_freq", "reveal_threshold",
        "method", "planner", "scoring", "revisit_discount", "revisit_radius_m", "revisit_from_trial",
        "predicted_area_scale", "online_steps", "online_lr", "force_budget_n", "force_model_path",
        "cem_iterations", "cem_samples", "cem_elite_fraction", "planner_seed", "planner_batch_size",
        "target_rect", "target_mask",
    }
)  # fmt: skip
logger = logging.getLogger(__name__)
SRPNET = "srpnet"  # the method that plans with this network; the others are ppg_lerobot.baselines'


@PreTrainedConfig.register_subclass("srpnet")
@dataclass
class SRPNetConfig(PreTrainedConfig):
    # Plant (a registered one: vines | dracaena); None infers it from the workspace map's shape.
    plant: str | None = None
    crop_size: int = 200  # map pixels around the push start (vines 2 mm/px, Dracaena 3 mm/px)
    # Network size: paper (widths 64..512 at 200 px, lr 1e-5) | cpu (16..128 at 100 px, lr 1e-3) | cpu_200px
    # (16..128 at 200 px, lr 1e-3); network_size, widths, action_channels and optimizer_lr, when given,
    # override it
    preset: str = "paper"
    network_size: int | None = None  # the crop is average-pooled to this size before the UNet
    widths: list[int] | None = None  # encoder levels
    action_channels: int | None = None  # channels of the action branch at the bottleneck
    height_head: bool | None = None  # predict the height decrease too; None: where the label rule gives one

    # Ablation switches, one per row of the paper's Table 1 (all on = the full model).
    use_action: bool = True
    use_rgb: bool = True
    use_height: bool = True
    flip_augmentation: bool = True
    color_jitter: float = 0.5  # ColorJitter strength on RGB; 0 turns it off

    # LeRobot's parameter storage dtype: SRPNet's weights stay float32, so only None (float32) fits. A string
    # here is LeRobot 0.6's precision setting, from an old config.json or --policy.dtype, and is migrated.
    dtype: str | None = None
    # Precision of training and planning: bfloat16 | float32 | auto (bfloat16 where the device running the
    # code runs it natively: AVX-512 BF16 / AMX, CUDA). Resolved where it runs, never stored resolved.
    # Training autocasts to bfloat16 and keeps the weights in float32; planning casts a copy of them.
    precision: str = AUTO
    compile_model: bool = False  # torch.compile the UNet for training (as LeRobot's pi0): about a minute to
    # compile on a CPU, then faster steps (scripts/speed_training.py measures how much)

    # Every val_ap_freq training steps (counted from the start of this process), the paper's AP on the
    # dataset's val split (ppg-label's splits), logged to the console and to lerobot-train's Trackio run
    # (eval/val_ap); 0 turns it off.
    val_ap_freq: int = 500
    huber_delta: float = 0.1
    height_loss_weight: float = 1.0
    # The unit of the map depth the preprocessor receives: mm from a dataset (LeRobot decodes to mm unless
    # --dataset.depth_output_unit=m), m from the robots and the env (lerobot-rollout, lerobot-eval)
    depth_unit: str = "mm"
    reveal_threshold: float = PAPER_REVEAL_THRESHOLD  # a pixel counts as revealed at this probability
    # (ppg-srpnet-ablation and ppg-srpnet-ap --calibrated_output set it to the F1-best one on val)

    # Planning (select_action): the push that reveals the most new space (Algorithm 1).
    # What chooses the pushes: srpnet (PPG with this network) or a baseline of the paper: spaghetti (PPG
    # with the hand-crafted model), tiling, random (horizontal / tangential); baselines ignore the weights.
    method: str = "srpnet"
    planner: str = "cem"  # cem (3 x 300 samples, top 20 percent) | exhaustive (every grid push)
    # A push's score over the new space in its crop: count (the paper: pixels whose probability reaches
    # reveal_threshold) | expected (the sum of the probabilities: the expected new area, no threshold)
    scoring: str = "count"
    # Scores of pushes starting within revisit_radius_m of an earlier push of the trial, times
    # revisit_discount (foliage swings back there; 1: the paper's planner). A checkpoint stores the one
    # chosen for it on validation seeds, as it does its reveal_threshold.
    revisit_discount: float = 1.0
    revisit_radius_m: float = 0.05
    # Learn that discount from the trial instead: near earlier pushes, scores times what those pushes
    # revealed over what this network predicted for them, at most 1 (revisit_discount is then unused)
    revisit_from_trial: bool = False
    # The planner's predicted new area is the network's times this: what the pushes it chose revealed per
    # predicted pixel on validation seeds (1: uncalibrated). It changes no choice alone; the discount
    # learned from the trial compares what pushes revealed with these calibrated predictions
    predicted_area_scale: float = 1.0
    # Learning during the trial: after each push, online_steps Adam steps at online_lr on the trial's pushes
    # so far, each labelled by the observation after it as ppg-label labels a recording (0: off, the
    # paper's planner); reset() restores the checkpoint's weights for the next trial
    online_steps: int = 0
    online_lr: float = 1e-4
    # Gentle pushing: pushes the plant's force model (ppg_lerobot.force_model, fitted on simulated pushes
    # by scripts/fit_force_model.py) predicts to press harder than force_budget_n newtons are not chosen
    # while any other is left (None: no budget, the paper's planner); force_model_path: another model
    force_budget_n: float | None = None
    force_model_path: str | None = None
    cem_iterations: int = 3
    cem_samples: int = 300
    cem_elite_fraction: float = 0.2
    planner_seed: int = 0
    planner_batch_size: int = 32  # pushes per decoder pass (of 16, 32, 64: 32 fastest in bfloat16 on an AMX Xeon)
    label_rule: str | None = None  # how C_t grows after each push; None: the plant's rule
    target_rect: list[float] | None = None  # targeted revealing: [x_min, x_max, y_min, y_max] in metres
    target_mask: str | None = None  # or a workspace-map mask file (.npy, or an image: nonzero = target)

    # The authors: Adam, weight decay 1e-8, batch 64, 100 epochs on a GPU; lr from the preset
    optimizer_lr: float | None = None
    optimizer_weight_decay: float = 1e-8

    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {  # SRPNet scales its own inputs (RGB in [0, 1], heights clipped)
            "VISUAL": NormalizationMode.IDENTITY,
            "STATE": NormalizationMode.IDENTITY,
            "ACTION": NormalizationMode.IDENTITY,
        }
    )
    push_to_hub: bool = False

    def __post_init__(self):
        self._migrate_legacy_dtype()
        super().__post_init__()
        if self.preset not in NETWORK_PRESETS:
            raise ValueError(f"preset must be one of {sorted(NETWORK_PRESETS)}, got {self.preset!r}")
        preset = NETWORK_PRESETS[self.preset]
        self.widths = list(preset.widths) if self.widths is None else self.widths
        for name in ("network_size", "action_channels", "optimizer_lr"):
            if getattr(self, name) is None:
                setattr(self, name, getattr(preset, name))
        if self.plant is not None:
            get_plant(self.plant)  # an unknown plant fails here, naming the known ones
        check_precision(self.precision)
        check_depth_unit(self.depth_unit)
        if self.crop_size <= 0 or self.network_size <= 0 or self.crop_size % self.network_size:
            raise ValueError(
                f"crop_size ({self.crop_size}) must be a positive multiple of network_size ({self.network_size})"
            )
        if not self.widths or min(self.widths) <= 0:
            raise ValueError(f"widths must be positive channel counts, got {self.widths}")
        methods = (SRPNET, *baseline_names())
        if self.method not in methods:
            raise ValueError(f"method must be one of {methods}, got {self.method!r}")
        if self.planner not in PLANNERS:
            raise ValueError(f"planner must be one of {PLANNERS}, got {self.planner!r}")
        if self.target_rect is not None and len(self.target_rect) != 4:
            raise ValueError(f"target_rect needs [x_min, x_max, y_min, y_max] in metres, got {self.target_rect}")
        if self.target_rect is not None and self.target_mask is not None:
            raise ValueError("Give target_rect or target_mask, not both")
        if not 0.0 < self.reveal_threshold < 1.0:
            raise ValueError(f"reveal_threshold must lie in (0, 1), got {self.reveal_threshold}")
        check_scoring(self.scoring)
        _ = self.revisit  # a bad discount or radius fails here
        _ = self.online_learning  # so do bad online learning settings
        if self.predicted_area_scale <= 0:
            raise ValueError(
                f"predicted_area_scale must be positive (1: the network's own predictions), got {self.predicted_area_scale}"
            )
        if self.force_budget_n is not None and self.force_budget_n <= 0:
            raise ValueError(f"force_budget_n must be positive (newtons; None: no budget), got {self.force_budget_n}")
        if self.force_budget_n is not None and (self.plant is not None or self.force_model_path):
            _ = self.force_budget  # no force model for the plant fails here
        if self.val_ap_freq < 0:
            raise ValueError(f"val_ap_freq must be a number of training steps (0: off), got {self.val_ap_freq}")
        if not 0.0 <= self.color_jitter <= 1.0:
            raise ValueError(f"color_jitter must lie in [0, 1], got {self.color_jitter}")

    def training_signature(self) -> str:
        """What of this config shapes training (the network, its inputs, augmentation, loss, optimizer): a
        training state is taken up by a config with the same signature (ppg_lerobot.training)."""
        names = sorted(f.name for f in dataclasses.fields(self) if f.name not in NON_TRAINING_FIELDS)
        return repr({name: getattr(self, name) for name in names})

    @property
    def setup(self) -> PlantSetup:
        if self.plant is None:
            raise ValueError("SRPNetConfig.plant is unset and no workspace map feature names it")
        return get_plant(self.plant).setup

    def _migrate_legacy_dtype(self) -> None:
        """LeRobot 0.7 made ``dtype`` the parameter storage type (a torch.dtype); SRPNet's precision moved
        to ``precision``. 0.6.1 configs stored the training machine's resolved answer there, never the
        request, so a stored bfloat16 or float32 says nothing of what the user asked: it becomes auto."""
        if self.dtype is None:
            return
        legacy = self.dtype if isinstance(self.dtype, str) else str(self.dtype).removeprefix("torch.")
        self.dtype = None  # weights stay float32
        if legacy == AUTO:
            return
        check_precision(legacy)
        logger.warning(
            "SRPNet: dtype=%r is LeRobot 0.6's precision setting, now --policy.precision; it is read as "
            "precision=%s, since 0.6.1 stored the training machine's answer there, not the request. Pass "
            "--policy.precision=%s to force it.",
            legacy,
            self.precision,
            legacy,
        )

    @property
    def compute_dtype(self) -> torch.dtype:
        """The precision, resolved on this machine for this config's device."""
        return resolve_precision(self.precision, self.device)

    @property
    def predicts_height_drop(self) -> bool:
        if self.height_head is not None:
            return self.height_head
        return self.plant is not None and get_rule(self.rule).regresses_height_drop

    @property
    def model_inputs(self) -> ModelInputs:
        return ModelInputs(
            self.crop_size,
            self.network_size,
            self.setup.plant.height_scaling,
            self.use_rgb,
            self.use_height,
            self.use_action,
        )

    @property
    def rule(self) -> str:
        rule = self.label_rule or self.setup.label_rule
        check_rule(rule, self.setup)
        return rule

    @property
    def cem_settings(self) -> CEMSettings:
        return CEMSettings(self.cem_iterations, self.cem_samples, self.cem_elite_fraction)

    @property
    def force_budget(self) -> ForceBudget | None:
        if self.force_budget_n is None:
            return None
        if self.plant is None and not self.force_model_path:
            raise ValueError(
                "force_budget_n needs the plant's force model: set --policy.plant or --policy.force_model_path"
            )
        path = self.force_model_path or default_force_model_path(self.plant)
        return ForceBudget(ForceModel.load(path), self.force_budget_n)

    @property
    def revisit(self) -> RevisitDiscount:
        return RevisitDiscount(self.revisit_discount, self.revisit_radius_m, self.revisit_from_trial)

    @property
    def online_learning(self) -> OnlineLearning:
        return OnlineLearning(self.online_steps, self.online_lr)

    @property
    def loss_settings(self) -> LossSettings:
        return LossSettings(self.huber_delta, self.height_loss_weight)

    @property
    def observation_delta_indices(self) -> None:
        return None

    @property
    def action_delta_indices(self) -> None:
        return None

    @property
    def reward_delta_indices(self) -> None:
        return None

    def get_optimizer_preset(self) -> AdamConfig:
        return AdamConfig(lr=self.optimizer_lr, weight_decay=self.optimizer_weight_decay)

    def get_scheduler_preset(self) -> None:
        return None

    def validate_features(self) -> None:
        """Check the workspace maps and the push are there, drop the labels from the inputs (they are
        targets, and LeRobot's normaliser cannot take bool masks), and infer and check the plant."""
        for key in (*LABEL_KEYS, PUSH_LOAD):  # known only after the push: never an input
            self.input_features.pop(key, None)
        missing = [k for k in (MAP_RGB_KEY, MAP_DEPTH_KEY) if k not in self.input_features]
        if missing:
            raise ValueError(f"SRPNet needs the workspace map streams {missing} among its input features")
        shape = tuple(self.input_features[MAP_RGB_KEY].shape[-2:])
        known = known_plants()
        plants = [name for name, plant in known.items() if plant.setup.workspace_map.shape == shape]
        if not plants:
            maps = {name: plant.setup.workspace_map.shape for name, plant in known.items()}
            raise ValueError(f"No plant has a {shape} workspace map (known: {maps})")
        if self.plant is None:
            self.plant = plants[0]
        elif self.plant not in plants:
            raise ValueError(f"The policy is for {self.plant} but the maps are {shape}, those of {plants[0]}")
        check_crop_fits(self.setup.workspace_map, self.setup.action_space, self.crop_size)
        action = self.output_features.get("action")
        if action is None or action.type is not FeatureType.ACTION or tuple(action.shape) != (len(ACTION_NAMES),):
            raise ValueError(f"SRPNet's action is the push {list(ACTION_NAMES)}, got {action}")
