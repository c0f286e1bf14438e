"""Table 1's campaign: early stopping on val AP, the plateau rule, and ppg-table1-campaign training only the
cells whose result file is missing (on a tiny labelled vines dataset, as the paper-size one is laid out)."""

import json

import pytest
from conftest import PROJECT, TINY_SRPNET, dataset_config, run_command
from lerobot_policy_srpnet import SRPNetPolicy
from lerobot_policy_srpnet.labelled_crops import expand, load_crops
from ppg_experiments.experiment import DatasetArgs, LabelledDataset

from ppg_lerobot.training import TrainSettings, plateaued, train


def test_a_run_plateaued_when_its_best_came_before_the_last_quarter_of_its_validations():
    history = [{"step": s} for s in (200, 400, 600, 800)]
    assert plateaued(history, 400) and plateaued(history, 600)  # index 2 of 4: before the last quarter
    assert not plateaued(history, 800)  # still improving at the end
    assert not plateaued(history, 300)  # not one of its validations


def test_early_stopping_ends_a_run_after_patience_validations_without_a_better_val_ap(labelled_vines):
    config = dataset_config(labelled_vines)
    episodes = LabelledDataset.open(DatasetArgs("x", str(labelled_vines))).episodes
    crops = {s: load_crops("local/vines_all", labelled_vines, config, e, num_workers=0) for s, e in episodes.items()}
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
        assert f"{name}: val AP" in out
    assert "3 of 3 cells done; 0 to train" in campaign(tmp_path)  # nothing trained again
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
