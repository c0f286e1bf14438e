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
from huggingface_hub import HfApi, ModelCard, ModelCardData
from ppg_datasets.hub import CITATION, PAPER, PROJECT_URL

from .average_precision import load_policy
from .experiment import AP_FILE
from ppg_lerobot.cli import user_errors_exit_cleanly

logger = logging.getLogger(__name__)

PROCESSOR_FILES = ("policy_preprocessor*", "policy_postprocessor*")


def model_card(policy, ap: dict | None, repo_id: str, extra_tags: list[str] = ()) -> ModelCard:
    config = policy.config
    inputs = [
        name for name, on in (("RGB", config.use_rgb), ("height", config.use_height), ("push", config.use_action)) if on
    ]
    lines = [
        f"# SRPNet for {config.plant}",
        "",
        f"Predicts where a push reveals the space behind plant foliage ([Push Past Green]({PROJECT_URL}), {PAPER}); "
        "made with ppg-lerobot.",
        "",
        f"- **Inputs:** a {config.crop_size} x {config.crop_size} px workspace-map crop at the push start "
        f"({', '.join(inputs) or 'none'}), network at {config.network_size} px, widths {list(config.widths)}",
        "- **Outputs:** per-pixel probability of being revealed"
        + (" and the height decrease" if config.predicts_height_drop else ""),
    ]
    if ap:
        lines += [
            "",
            "## Average precision",
            "",
            "The paper's protocol: AP over all valid pixels of a split, checkpoint chosen on validation AP.",
            "",
            "| label rule | dataset | val AP | test AP | trained and evaluated in |",
            "|---|---|---|---|---|",
            f"| `{ap['rule']}` | `{ap['dataset']}` | {100 * ap['val_ap']:.1f} | {100 * ap['test_ap']:.1f} "
            f"| {ap.get('dtype', 'float32')} |",
        ]
    lines += [
        "",
        "## Use",
        "",
        "```bash",
        f"ppg-srpnet-ap --policy_path={repo_id} --dataset.root=<labelled dataset>",
        f"lerobot-train --policy.path={repo_id} --dataset.root=<labelled dataset> --dataset.repo_id=<id>  # fine-tune",
        "```",
        "",
        "```bibtex",
        CITATION,
        "```",
    ]
    tags = ["robotics", "lerobot", "srpnet", "ppg-lerobot", "push-past-green", config.plant]
    if ap:
        tags.append(ap["rule"])
    tags += [t for t in extra_tags if t not in tags]
    data = ModelCardData(
        license="apache-2.0",
        library_name="lerobot",
        pipeline_tag="robotics",
        tags=tags,
        datasets=[ap["dataset"]] if ap else None,
    )
    return ModelCard(f"---\n{data.to_yaml()}\n---\n\n" + "\n".join(lines) + "\n")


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
