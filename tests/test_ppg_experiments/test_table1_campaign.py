"""Table 1's campaign: early stopping on val AP, the plateau rule, and ppg-table1-campaign training only the
cells whose result file is missing (on a tiny labelled vines dataset, as the paper-size one is laid out)."""

import dataclasses
import json
from dataclasses import replace

import pytest
import torch
from conftest import PROJECT, TINY_SRPNET, dataset_config, run_command
from lerobot_policy_srpnet import SRPNetPolicy
from lerobot_policy_srpnet.labelled_crops import expand, load_crops
from ppg_experiments.experiment import DatasetArgs, LabelledDataset
from ppg_experiments.table1_campaign import (
    CampaignConfig,
    Cell,
    claim,
    expected_minutes,
    is_done,
    may_start,
    planned_cells,
    precision_flags,
    run_campaign,
)

from ppg_lerobot.precision import AUTO, PRECISIONS, resolve_precision
from ppg_lerobot.training import TrainSettings, plateaued, train


def test_a_run_plateaued_when_its_best_came_before_the_last_quarter_of_its_validations():
    history = [{"step": s} for s in (200, 400, 600, 800)]
    assert plateaued(history, 400) and plateaued(history, 600)  # index 2 of 4: before the last quarter
    assert not plateaued(history, 800)  # still improving at the end
    assert not plateaued(history, 300)  # not one of its validations


def test_a_session_budget_starts_only_the_cells_expected_to_end_within_it(tmp_path):
    def commit(name, rule, preset, minutes):
        cell = {"rule": rule, "variant": "full", "seed": 0, "preset": preset}
        (tmp_path / f"{name}.json").write_text(json.dumps({"campaign": {"cell": cell, "wall_seconds": 60 * minutes}}))

    commit("a", "vines_all", "cpu_200px", 40.0)
    commit("b", "vines_all", "cpu_200px", 50.0)
    commit("c", "vines_all", "cpu", 10.0)  # another network: not a twin
    vines, dracaena = Cell("vines_all", "no_image", 1, "cpu_200px"), Cell("dracaena", "full", 0, "cpu")
    assert expected_minutes(vines, tmp_path) == 50.0 and expected_minutes(dracaena, tmp_path) is None
    budget = CampaignConfig(rules=["vines_all", "dracaena"], end_within_min=120)
    assert may_start(vines, 70.0, budget, tmp_path) and not may_start(vines, 70.1, budget, tmp_path)
    assert may_start(dracaena, 119.0, budget, tmp_path)  # no committed twin: started while time is left
    assert not may_start(dracaena, 121.0, budget, tmp_path)
    stop = CampaignConfig(rules=["vines_all"], stop_after_min=60)
    assert may_start(vines, 59.0, stop, tmp_path) and not may_start(vines, 61.0, stop, tmp_path)
    with pytest.raises(ValueError, match="end_within_min >= 0"):
        CampaignConfig(rules=["vines_all"], end_within_min=-1)


def test_a_cell_trained_in_another_precision_is_not_done(tmp_path):
    cfg = CampaignConfig(rules=["dracaena"])
    cell = Cell("dracaena", "full", 0, "cpu")

    def commit(model: dict, dtype: str) -> bool:
        summary = {"settings": {**cfg.cell_settings(cell), "model": model}, "results": {"full": {"dtype": dtype}}}
        (tmp_path / f"{cell.name}.json").write_text(json.dumps(summary))
        return is_done(cell, tmp_path, cfg)

    assert commit({"preset": "cpu"}, "float32")  # as the committed cells were recorded
    assert not is_done(cell, tmp_path, CampaignConfig(rules=["dracaena"], precision="bfloat16"))
    assert commit({"preset": "cpu", "precision": "float32"}, "float32")  # trained with the flag
    assert not commit({"preset": "cpu"}, "bfloat16")  # auto on an AMX machine: a column would mix them
    assert not commit({"preset": "cpu_200px"}, "float32")
    for name, dtype in PRECISIONS.items():  # the flag only where this machine's auto picks otherwise
        flags = precision_flags(CampaignConfig(rules=["dracaena"], precision=name))
        assert flags == ([] if resolve_precision(AUTO, "cpu") == dtype else [f"--model.precision={name}"])
    with pytest.raises(ValueError, match="--precision one of"):
        CampaignConfig(rules=["dracaena"], precision="auto")


def test_a_cell_another_campaign_is_training_is_left_to_it(tmp_path, capsys):
    cfg = CampaignConfig(
        rules=["vines_all"],
        seeds=1,
        other_seeds=0,
        verify_datasets=False,
        results_dir=str(tmp_path / "results"),
        work_dir=str(tmp_path / "work"),
    )
    held = [claim(cell, cfg) for cell in planned_cells(cfg)]  # as a campaign in another process holds them
    assert all(held) and claim(planned_cells(cfg)[0], cfg) is None
    assert run_campaign(cfg) == planned_cells(cfg)  # none trained, none lost
    assert capsys.readouterr().out.count("another campaign is training it; left to that one") == 3
    held[0].close()  # that campaign ended (or died: the kernel drops its locks)
    lock = claim(planned_cells(cfg)[0], cfg)
    assert lock is not None
    lock.close()


def vines_crops(labelled_vines):
    config = dataset_config(labelled_vines)
    episodes = LabelledDataset.open(DatasetArgs("x", str(labelled_vines))).episodes
    crops = {s: load_crops("local/vines_all", labelled_vines, config, e, num_workers=0) for s, e in episodes.items()}
    return config, crops


def test_early_stopping_ends_a_run_after_patience_validations_without_a_better_val_ap(labelled_vines):
    config, crops = vines_crops(labelled_vines)
    settings = TrainSettings(steps=40, batch_size=2, eval_every=2, patience=2)
    result = train(SRPNetPolicy(config), crops["train"], crops["val"], settings, expand)
    aps = [h["val_ap"] for h in result.history]
    assert result.steps_run == result.history[-1]["step"] and result.best_val_ap == max(aps)
    if result.stopped_early:  # the last `patience` validations were no better than the best before them
        assert result.steps_run < 40 and max(aps[-2:]) <= max(aps[:-2])
        assert result.best_step == result.history[len(aps) - 3]["step"]
    else:  # it ran to the cap, never two validations in a row without a better one
        assert result.steps_run == 40
    best_so_far = [max(aps[: i + 1]) for i in range(len(aps))]
    stalls = [i for i in range(2, len(aps)) if best_so_far[i] == best_so_far[i - 2]]
    assert stalls == [len(aps) - 1] if result.stopped_early else set(stalls) <= {len(aps) - 1}  # the cap


def test_a_run_stopped_mid_way_goes_on_from_its_last_validation_as_if_never_stopped(labelled_vines, tmp_path):
    config, crops = vines_crops(labelled_vines)
    settings = TrainSettings(steps=6, batch_size=2, eval_every=2, seed=3)

    def policy(init_seed: int = 0):
        torch.manual_seed(init_seed)
        return SRPNetPolicy(config)

    straight_policy = policy()
    straight = train(straight_policy, crops["train"], crops["val"], settings, expand)
    state = tmp_path / "state.pt"
    killed, steps = policy(), []
    real_loss = killed.loss_on_crops

    def loss_until_killed_in_step_5(*args):
        steps.append(len(steps) + 1)
        if len(steps) == 5:
            raise KeyboardInterrupt  # as a kill: after step 4's validation wrote the state
        return real_loss(*args)

    killed.loss_on_crops = loss_until_killed_in_step_5
    with pytest.raises(KeyboardInterrupt):
        train(killed, crops["train"], crops["val"], settings, expand, state_path=state)
    resumed_policy = policy(init_seed=99)  # other weights: the saved ones must replace them
    resumed = train(resumed_policy, crops["train"], crops["val"], settings, expand, state_path=state)
    assert resumed.history == straight.history and len(resumed.history) == 3
    assert (resumed.best_step, resumed.best_val_ap, resumed.steps_run) == (
        straight.best_step,
        straight.best_val_ap,
        straight.steps_run,
    )
    weights = straight_policy.state_dict()
    assert all(torch.equal(v, weights[k]) for k, v in resumed_policy.state_dict().items())
    again = train(policy(), crops["train"], crops["val"], settings, expand, state_path=state)  # finished: no steps
    assert again.history == straight.history and again.wall_seconds == resumed.wall_seconds
    other = train(policy(), crops["train"], crops["val"], replace(settings, steps=2), expand, state_path=state)
    assert len(other.history) == 1  # other settings: started afresh
    train(policy(), crops["train"], crops["val"], settings, expand, state_path=state)  # finished, as straight
    torch.manual_seed(0)
    no_flips = SRPNetPolicy(replace(config, flip_augmentation=False))
    assert len(train(no_flips, crops["train"], crops["val"], settings, expand, state_path=state).history) == 3
    assert not torch.equal(next(iter(no_flips.state_dict().values())), next(iter(weights.values())))  # afresh


def campaign(tmp_path, *flags):
    flags = [
        "--rules=[vines_all]",
        f"--data_root={tmp_path / 'data'}",
        f"--results_dir={tmp_path / 'results'}",
        f"--work_dir={tmp_path / 'work'}",
        "--verify_datasets=false",  # the tiny dataset is not the paper plan's
        "--seeds=1",
        "--other_seeds=0",
        "--train.steps=4",
        "--train.batch_size=2",
        "--train.eval_every=2",
        "--train.patience=1",
        *[f"--model.{k}={json.dumps(v)}" for k, v in TINY_SRPNET.items()],
        "--jobs=2",
        *flags,
    ]
    result = run_command("ppg-table1-campaign", *flags)
    assert result.returncode == 0, result.stdout + result.stderr
    return result.stdout


@pytest.mark.slow
def test_the_campaign_trains_each_missing_cell_once_and_writes_its_result_whole(labelled_vines, tmp_path):
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "vines_paper_vines_all").symlink_to(labelled_vines)  # where regeneration puts it
    out = campaign(tmp_path)
    assert "0 of 3 cells done; 3 to train" in out
    cells = {p.stem: json.loads(p.read_text()) for p in (tmp_path / "results").glob("*.json")}
    assert set(cells) == {f"vines_all_cpu_200px_{v}_seed{s}" for v in ("full", "no_action", "no_image") for s in (0,)}
    for name, summary in cells.items():
        variant = name.removeprefix("vines_all_cpu_200px_").rsplit("_seed", 1)[0]
        result = summary["results"][variant]
        assert list(summary["results"]) == [variant] and summary["settings"]["train"]["seed"] == int(name[-1])
        assert summary["settings"]["train"]["patience"] == 1 and summary["settings"]["model"]["preset"] == "cpu_200px"
        assert result["steps_run"] in (2, 4) and result["stopped_early"] == (result["steps_run"] == 2)
        assert isinstance(result["plateaued"], bool) and summary["campaign"]["wall_seconds"] > 0
        assert (
            summary["campaign"]["sessions"] == 1
            and (tmp_path / "work" / name / f"{variant}.training_state.pt").is_file()
        )
        assert f"{name}: val AP" in out
    assert "3 of 3 cells done; 0 to train" in campaign(tmp_path)  # nothing trained again
    # a budget shorter than the committed cells took starts none, and says so
    (tmp_path / "results" / "vines_all_cpu_200px_full_seed0.json").rename(tmp_path / "full_seed0.json")
    out = campaign(tmp_path, "--end_within_min=0.0001")
    assert "training" not in out and "1 cells left for the next run" in out
    out = campaign(tmp_path, "--dry_run=true")  # where the missing cell stands: its state from the first run
    assert "vines_all_cpu_200px_full_seed0: missing; its training state is at step" in out
    (tmp_path / "full_seed0.json").rename(tmp_path / "results" / "vines_all_cpu_200px_full_seed0.json")
    # a cell whose file went missing, one left half-written by a kill, and one trained otherwise: redone
    (tmp_path / "results" / "vines_all_cpu_200px_full_seed0.json").rename(tmp_path / "results" / ".x.partial")
    other = tmp_path / "results" / "vines_all_cpu_200px_no_image_seed0.json"
    summary = json.loads(other.read_text())
    summary["settings"]["train"]["steps"] = 2000
    other.write_text(json.dumps(summary))
    out = campaign(tmp_path)
    assert "1 of 3 cells done; 2 to train" in out
    assert "vines_all_cpu_200px_full_seed0: val AP" in out and "vines_all_cpu_200px_no_image_seed0: val AP" in out
    assert json.loads(other.read_text())["settings"]["train"]["steps"] == 4
    log = (tmp_path / "work" / "vines_all_cpu_200px_full_seed0.log").read_text()
    assert log.count("\n=== ") == 2  # both runs' logs kept, one after the other
    # Table 1 from those cells, into a page's generated block, and checked against them
    page = tmp_path / "training.md"
    page.write_text("# T\n\n<!-- table1-campaign: begin -->\nold\n<!-- table1-campaign: end -->\n")
    script = ["python", str(PROJECT / "scripts" / "ablation_table.py"), "--campaign"]
    cells = [str(p) for p in sorted((tmp_path / "results").glob("*.json"))]
    assert run_command(*script, *cells, f"--page={page}", "--check").returncode == 1  # out of date
    assert run_command(*script, *cells, f"--page={page}").returncode == 0
    assert run_command(*script, *cells, f"--page={page}", "--check").returncode == 0
    written = page.read_text()
    assert "old" not in written and "| vines_all (cpu_200px) | paper |" in written
    assert "| SRPNet (full) |" in written and "| 46.3 |" in written  # ours beside the paper's
    assert all(f"| vines_all_cpu_200px_{v}_seed0 |" in written for v in ("full", "no_action", "no_image"))


def test_the_training_docs_table_1_is_the_committed_cells():
    script = PROJECT / "scripts" / "ablation_table.py"
    result = run_command("python", str(script), "--campaign", f"--page={PROJECT / 'docs' / 'training.md'}", "--check")
    assert result.returncode == 0, result.stdout + result.stderr


def test_a_training_state_survives_planning_options_and_is_never_overwritten(labelled_vines, tmp_path):
    from lerobot_policy_srpnet.configuration_srpnet import NON_TRAINING_FIELDS

    # every config field is either training's or not: a new field must say which, or states stop resuming
    training = {
        "action_channels", "color_jitter", "crop_size", "depth_unit", "dtype", "flip_augmentation", "height_head",
        "height_loss_weight", "huber_delta", "input_features", "label_rule", "n_obs_steps", "network_size",
        "normalization_mapping", "optimizer_lr", "optimizer_weight_decay", "output_features", "plant",
        "precision", "preset", "use_action", "use_height", "use_rgb", "widths",
    }  # fmt: skip
    config, crops = vines_crops(labelled_vines)
    names = {f.name for f in dataclasses.fields(config)}
    assert names - NON_TRAINING_FIELDS == training and NON_TRAINING_FIELDS <= names
    settings = TrainSettings(steps=4, batch_size=2, eval_every=2, seed=3)
    state = tmp_path / "state.pt"
    first = train(SRPNetPolicy(config), crops["train"], crops["val"], settings, expand, state_path=state)
    # options of planning (and a planning option that did not exist when the state was saved) leave it the run's
    planned_otherwise = replace(config, scoring="expected", online_steps=3, revisit_discount=0.5)
    again = train(SRPNetPolicy(planned_otherwise), crops["train"], crops["val"], settings, expand, state_path=state)
    assert again.history == first.history and again.wall_seconds == first.wall_seconds  # taken up, not retrained
    saved = torch.load(state, weights_only=True)
    saved["model"] = repr(config)  # a state saved before the signature named the whole config
    torch.save(saved, state)
    legacy = train(SRPNetPolicy(config), crops["train"], crops["val"], settings, expand, state_path=state)
    assert legacy.wall_seconds == first.wall_seconds
    # another network starts afresh, and the state it did not take up is set aside, whole
    torch.manual_seed(0)
    no_rgb = train(
        SRPNetPolicy(replace(config, use_rgb=False)), crops["train"], crops["val"], settings, expand, state_path=state
    )
    (kept,) = tmp_path.glob("state.superseded-*.pt")
    assert torch.load(kept, weights_only=True)["run"]["step"] == first.steps_run and no_rgb.history != first.history
    # and other settings too, within the same second: each set-aside state keeps its own name
    other = train(
        SRPNetPolicy(config), crops["train"], crops["val"], replace(settings, steps=2), expand, state_path=state
    )
    assert len(other.history) == 1 and len(list(tmp_path.glob("state.superseded-*.pt"))) == 2
