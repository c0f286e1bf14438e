"""SRPNet's model card, with its AP: what ``ppg-publish-policy`` uploads. (``lerobot-train
--policy.push_to_hub=true`` uploads LeRobot's own card, which since LeRobot 0.7 lists the inputs, outputs,
training and dataset.)"""

from __future__ import annotations

from huggingface_hub import ModelCard, ModelCardData

from ppg_lerobot.paper import CITATION, PAPER, PROJECT_URL


def model_card(
    policy,
    ap: dict | None,
    repo_id: str,
    extra_tags: list[str] = (),
) -> ModelCard:
    """The card of ``policy``; ``ap``: its ``ap.json`` (none: not evaluated yet)."""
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
    dataset = (ap or {}).get("dataset")
    lines += ["", "## Average precision", ""]
    if ap:
        lines += [
            "The paper's protocol: AP over all valid pixels of a split, checkpoint chosen on validation AP.",
            "",
            "| label rule | dataset | val AP | test AP | trained and evaluated in |",
            "|---|---|---|---|---|",
            f"| `{ap['rule']}` | `{ap['dataset']}` | {100 * ap['val_ap']:.1f} | {100 * ap['test_ap']:.1f} "
            f"| {ap.get('dtype', 'float32')} |",
        ]
    else:
        lines.append(
            "Not evaluated yet: `ppg-srpnet-ap --policy_path=<training output dir> --dataset.root=<labelled dataset>` "
            "scores every checkpoint on val and reports the test AP of the best."
        )
    lines += [
        "",
        "## Use",
        "",
        "```bash",
        f"ppg-srpnet-ap --policy_path={repo_id} --dataset.root=<labelled dataset>",
        f"lerobot-train --policy.path={repo_id} --dataset.root=<labelled dataset> --dataset.repo_id=<id>  # fine-tune",
        f"lerobot-eval --env.type=ppg_sim --env.sim.plant={config.plant} --policy.path={repo_id} --policy.depth_unit=m "
        "--eval.batch_size=1",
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
        datasets=[dataset] if dataset else None,
    )
    return ModelCard(f"---\n{data.to_yaml()}\n---\n\n" + "\n".join(lines) + "\n")
