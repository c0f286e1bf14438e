"""Dataset cards and Hub publishing for raw interaction logs and labelled datasets.

ppg-publish-dataset --repo_id=me/ppg_vines_all --root=data/ppg_vines_all [--private=true]
"""

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

import draccus
import numpy as np

from ppg_lerobot.cli import user_errors_exit_cleanly
from ppg_lerobot.features import ACTION_KEY, SCENE_SEED, SCENE_VARIANT, STATE
from ppg_lerobot.paper import CITATION, PAPER, PROJECT_URL

from .reading import LABELS_FILE, open_dataset
from .schema import check_interaction_log, scenes_of
from .splits import SPLITS

logger = logging.getLogger(__name__)


def describe(root: Path, repo_id: str = "local/dataset") -> tuple[str, list[str]]:
    """Markdown for the card (what was recorded, how it was labelled, split sizes, label statistics) and
    the tags that go with it."""
    dataset = open_dataset(repo_id, root)
    log = check_interaction_log(dataset.meta.features, f"dataset at {root}")
    columns = dataset.hf_dataset.with_format("numpy")
    states, actions = np.asarray(columns[STATE]), np.asarray(columns[ACTION_KEY])
    variants: dict[str, set[str]] = {}
    for plant, variant in scenes_of(log, states):
        variants.setdefault(plant.name, set()).add(variant)
    plants = sorted(variants)
    scenes = len({(log.value(s, SCENE_VARIANT), log.value(s, SCENE_SEED)) for s in states})
    pushes = int(np.sum(actions[:, 4] >= 0))
    streams = [
        k.removeprefix("observation.images.") for k in dataset.meta.features if k.startswith("observation.images.")
    ]
    lines = [
        "Interaction logs of pushes that move plant foliage aside to reveal the space behind it "
        f"([Push Past Green]({PROJECT_URL}), {PAPER}), made with ppg-lerobot.",
        "",
        f"- **Robot:** `{dataset.meta.robot_type}`; **plant:** "
        + ", ".join(f"{p} ({', '.join(sorted(variants[p]))})" for p in plants)
        + f"; {scenes} scene(s)",
        f"- **Episodes:** {dataset.num_episodes}; **frames:** {len(columns)}; **pushes:** {pushes}",
        f"- **Streams:** {', '.join(streams)} (`map_*` is the workspace map; `map_depth` is height below a "
        "virtual plane 1 m above the surface, 0 = invalid)",
        "- **Action:** one push `(x, y, z, theta, length)` in the workspace frame; a negative length ends a trial",
    ]
    tags = ["ppg-lerobot", "push-past-green", *plants]
    labels_path = root / LABELS_FILE
    if labels_path.is_file():
        labels = json.loads(labels_path.read_text())
        stats = labels["statistics"]
        sizes = {name: len(labels["split_trials"][name]) for name in SPLITS}
        splits = dataset.meta.info.splits
        lines += [
            "",
            "## Labels",
            "",
            f"- **Rule:** `{labels['rule']}` (the paper's Table 1), from `{labels['source_repo_id']}`; every frame "
            "is one executed push with its label image `observation.revealed` on the workspace map (red: revealed, "
            "green: valid)",
            f"- **Split (by trial, one episode each, seed {labels['split_seed']}):** "
            + ", ".join(f"{name} {sizes[name]} episodes (`{splits.get(name, '-')}`)" for name in SPLITS),
            f"- **Mean revealed per push:** {stats['mean_revealed_cm2']} cm^2 in the region of interest "
            f"({stats['mean_revealed_px']} px); {stats['pushes_revealing_nothing']} of {labels['pushes']} pushes reveal nothing",
            "",
            "| push angle (deg) | pushes | mean revealed cm^2 |",
            "|---|---|---|",
            *(f"| {a} | {s['pushes']} | {s['mean_revealed_cm2']} |" for a, s in stats["by_angle_deg"].items()),
        ]
        tags += ["labelled", labels["rule"]]
    else:
        tags.append("raw-interaction-log")
    return "\n".join(lines), tags


def publish(
    repo_id: str, root: Path, private: bool = False, tags: list[str] | None = None, license: str = "apache-2.0"
) -> None:
    """Upload a raw or labelled dataset with its card (LeRobot's push_to_hub, our description)."""
    root = Path(root)
    description, card_tags = describe(root, repo_id)
    dataset = open_dataset(repo_id, root)
    dataset.push_to_hub(
        tags=[*card_tags, *(tags or [])],
        license=license,
        private=private,
        dataset_description=description,
        url=PROJECT_URL,
        paper=PAPER,
        citation_bibtex=CITATION,
    )
    logger.info("Published %s to the Hub as %s", root, repo_id)


@dataclass
class PublishConfig:
    repo_id: str = ""
    root: str = ""
    private: bool = False
    tags: list[str] = field(default_factory=list)
    license: str = "apache-2.0"


@user_errors_exit_cleanly
@draccus.wrap()
def main(cfg: PublishConfig) -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    if not cfg.repo_id or not cfg.root:
        raise ValueError("--repo_id and --root are required")
    publish(cfg.repo_id, Path(cfg.root), cfg.private, cfg.tags, cfg.license)


if __name__ == "__main__":
    main()
