"""``ppg-publish-policy``: share an SRPNet checkpoint on the Hub with a model card carrying its AP.

    ppg-publish-policy --policy_path=outputs/ablation/vines_all/full --repo_id=me/srpnet_vines_all

The AP figures come from ``ap.json`` beside the checkpoint (written by ``ppg-srpnet-ablation`` and by
``ppg-srpnet-ap --output=<checkpoint>/ap.json``).
"""

import json
import logging
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from tempfile import TemporaryDirectory

import draccus
from huggingface_hub import HfApi

from ppg_lerobot.cli import user_errors_exit_cleanly

from .average_precision import load_policy
from .experiment import AP_FILE
from .model_card import model_card

logger = logging.getLogger(__name__)

PROCESSOR_FILES = ("policy_preprocessor*", "policy_postprocessor*")


def publish(policy_path: Path, repo_id: str, private: bool = False, tags: list[str] = ()) -> str:
    """Upload the checkpoint at ``policy_path`` (weights, config, processors, AP) with its model card."""
    policy_path = Path(policy_path)
    policy = load_policy(policy_path)
    ap_path = policy_path / AP_FILE
    ap = json.loads(ap_path.read_text()) if ap_path.is_file() else None
    if ap is None:
        logger.warning("No %s beside %s: the model card will carry no AP", AP_FILE, policy_path)
    api = HfApi()
    repo_id = api.create_repo(repo_id=repo_id, private=private, exist_ok=True).repo_id
    with TemporaryDirectory() as tmp:
        folder = Path(tmp) / "model"
        policy.save_pretrained(folder)
        for pattern in (*PROCESSOR_FILES, AP_FILE):
            for path in policy_path.glob(pattern):
                shutil.copy2(path, folder / path.name)
        model_card(policy, ap, repo_id, tags).save(folder / "README.md")
        api.upload_folder(repo_id=repo_id, repo_type="model", folder_path=folder, commit_message="Upload SRPNet policy")
    logger.info("Published %s to the Hub as %s", policy_path, repo_id)
    return repo_id


@dataclass
class PublishPolicyConfig:
    policy_path: str = ""
    repo_id: str = ""
    private: bool = False
    tags: list[str] = field(default_factory=list)


@user_errors_exit_cleanly
@draccus.wrap()
def main(cfg: PublishPolicyConfig) -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s", force=True)  # LeRobot configures logging on import
    if not cfg.policy_path or not cfg.repo_id:
        raise SystemExit("Give --policy_path=<checkpoint directory> and --repo_id=<user/name>")
    publish(Path(cfg.policy_path), cfg.repo_id, cfg.private, cfg.tags)


if __name__ == "__main__":
    main()
