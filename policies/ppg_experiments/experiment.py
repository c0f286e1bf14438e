"""What the AP and ablation commands share: a labelled dataset, a policy config fitted to it, its splits."""

import json
from dataclasses import dataclass, field
from pathlib import Path

from lerobot.configs.types import FeatureType
from lerobot.utils.feature_utils import dataset_to_policy_features
from lerobot_policy_srpnet.configuration_srpnet import SRPNetConfig
from ppg_datasets.reading import LABELS_FILE

from ppg_lerobot.integrity import verify_checksums

AP_FILE = "ap.json"  # beside a checkpoint: the AP it reached, and on which data


@dataclass
class DatasetArgs:
    repo_id: str = ""
    root: str = ""


@dataclass
class ModelArgs:
    """Overrides of SRPNetConfig's model: its size (e.g. a narrow network for a CPU) and how it runs
    (``precision``: bfloat16 | float32 | auto; ``compile_model``); None keeps the default."""

    preset: str | None = None  # paper | cpu | cpu_200px, as --policy.preset
    crop_size: int | None = None
    network_size: int | None = None
    widths: list[int] | None = None
    action_channels: int | None = None
    precision: str | None = None
    compile_model: bool | None = None

    def overrides(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if v is not None}


@dataclass
class LabelledDataset:
    repo_id: str
    root: Path
    features: dict
    rule: str
    episodes: dict[str, list[int]] = field(default_factory=dict)

    @classmethod
    def open(cls, args: DatasetArgs) -> "LabelledDataset":
        from lerobot_policy_srpnet.labelled_crops import episodes_by_split

        if not args.root:
            raise ValueError("Give the labelled dataset with --dataset.root (and --dataset.repo_id)")
        root = Path(args.root)
        verify_checksums(root)  # before anything is read: damage that decodes would score silently wrong
        episodes = episodes_by_split(root)
        info = json.loads((root / "meta" / "info.json").read_text())
        labels = root / LABELS_FILE
        if not labels.is_file():
            raise ValueError(f"{root} has no {LABELS_FILE}: it is not a dataset labelled by ppg-label")
        rule = json.loads(labels.read_text())["rule"]
        return cls(args.repo_id or root.name, root, info["features"], rule, episodes)

    def policy_config(self, **overrides) -> SRPNetConfig:
        features = dataset_to_policy_features(self.features)
        config = SRPNetConfig(device="cpu", **overrides)
        config.output_features = {k: f for k, f in features.items() if f.type is FeatureType.ACTION}
        config.input_features = {k: f for k, f in features.items() if k not in config.output_features}
        config.validate_features()
        return config


def save_checkpoint(policy, directory: Path) -> None:
    """A complete LeRobot checkpoint, as lerobot-train writes it: config, weights and both processors, so
    that ``--policy.path`` loads it in lerobot-train, -eval and -rollout."""
    from lerobot_policy_srpnet.processor_srpnet import make_srpnet_pre_post_processors

    policy.save_pretrained(directory)
    for processor in make_srpnet_pre_post_processors(policy.config):
        processor.save_pretrained(directory)
