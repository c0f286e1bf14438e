"""Which SRPNet checkpoints ppg-benchmark plans with: the plants' defaults (standard, or fast where
bfloat16 is slow) and the ones a run names instead."""

from __future__ import annotations

import json
from pathlib import Path

from lerobot_policy_srpnet.configuration_srpnet import SRPNET

from ppg_lerobot.precision import AUTO, bf16_is_fast, precision_name, resolve_precision

SRPNET_NO_IMAGE = "srpnet_no_image"  # the benchmark's name for the plant's image-blind SRPNet

NETWORKS = ("auto", "standard", "fast")


def fast_networks(choice: str) -> bool:
    """Whether ``--networks`` asks for the fast checkpoints on this machine."""
    if choice not in NETWORKS:
        raise ValueError(f"networks must be one of {list(NETWORKS)}, got {choice!r}")
    return choice == "fast" or (choice == "auto" and not bf16_is_fast("cpu"))


def checkpoint_paths(directories: list[str]) -> dict[tuple[str, str], Path]:
    """(plant, srpnet | srpnet_no_image) -> checkpoint: the plants' defaults, replaced by ``directories``."""
    paths: dict[tuple[str, str], Path] = {}
    for directory in directories:
        config_file = Path(directory) / "config.json"
        if not config_file.is_file():
            raise FileNotFoundError(f"{directory} is no SRPNet checkpoint: it has no config.json")
        config = json.loads(config_file.read_text())
        image_blind = not config.get("use_rgb", True) and not config.get("use_height", True)
        paths[(config["plant"], SRPNET_NO_IMAGE if image_blind else SRPNET)] = Path(directory)
    return paths


def planning_precision(checkpoints: set[Path], precision: str | None) -> str:
    """What the SRPNets at ``checkpoints`` plan in on this CPU: ``precision`` where given, else each one's
    own, resolved here (auto: bfloat16 where the CPU runs it natively); "mixed" where they differ."""
    names = set()
    for checkpoint in checkpoints:
        own = json.loads((checkpoint / "config.json").read_text()).get("precision", AUTO)
        names.add(precision_name(resolve_precision(precision or own, "cpu")))
    return names.pop() if len(names) == 1 else ("mixed" if names else "none")
