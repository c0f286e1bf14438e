"""ppg-srpnet-screen: calibration, rank correlation and the top of the ranking, before a benchmark."""

import json

import numpy as np
import pytest
from conftest import project_checkpoint, run_command
from ppg_experiments.screening import ENSEMBLE_LOWER, ENSEMBLE_MEAN, ensemble_areas, ranks, screen_scores, spearman


def test_ranks_share_ties_and_spearman_sees_order_not_scale():
    assert ranks(np.array([3.0, 1.0, 3.0, 2.0])).tolist() == [2.5, 0.0, 2.5, 1.0]
    a = np.array([1.0, 5.0, 2.0, 9.0, 4.0])
    assert spearman(a, a**3) == pytest.approx(1.0)
    assert spearman(a, -a) == pytest.approx(-1.0)
    assert np.isnan(spearman(a, np.ones_like(a)))


def test_the_top_of_a_perfect_ranking_is_the_best_possible_and_an_inverted_one_the_worst():
    revealed = np.arange(20, dtype=float)  # cm^2
    perfect = screen_scores(2.0 * revealed, revealed, top_fraction=0.1)
    assert (
        perfect["top_pushes"] == 2 and perfect["top_revealed_cm2"] == perfect["best_possible_top_revealed_cm2"] == 18.5
    )
    assert perfect["calibration"] == pytest.approx(0.5) and perfect["spearman"] == pytest.approx(1.0)
    inverted = screen_scores(20.0 - revealed, revealed, top_fraction=0.1)
    assert inverted["top_revealed_cm2"] == 0.5 and inverted["spearman"] == pytest.approx(-1.0)
    quintiles = perfect["quintiles"]
    assert [q["pushes"] for q in quintiles] == [4] * 5
    assert [q["revealed_cm2"] for q in quintiles] == [1.5, 5.5, 9.5, 13.5, 17.5]


def test_the_ensembles_lower_bound_discounts_where_its_members_disagree():
    members = [np.array([10.0, 50.0, 0.0]), np.array([10.0, 10.0, 0.0])]
    areas = ensemble_areas(members, pessimism=1.0)
    assert areas[ENSEMBLE_MEAN].tolist() == [10.0, 30.0, 0.0]
    sd = np.std([50.0, 10.0], ddof=1)
    assert areas[ENSEMBLE_LOWER] == pytest.approx([10.0, 30.0 - sd, 0.0])  # never below 0


@pytest.mark.slow
def test_the_screen_command_scores_checkpoints_and_their_ensemble_on_the_val_split(labelled_vines, tmp_path):
    checkpoints = [project_checkpoint("vines_fast"), project_checkpoint("vines")]
    done = run_command(
        "ppg-srpnet-screen",
        f"--checkpoints=[{', '.join(map(str, checkpoints))}]",
        f"--dataset.root={labelled_vines}",
        "--dataset.repo_id=local/vines_all",
        f"--output={tmp_path / 'screen.json'}",
        f"--figure={tmp_path / 'screen.png'}",
    )
    assert done.returncode == 0, done.stderr[-2000:]
    result = json.loads((tmp_path / "screen.json").read_text())
    assert set(result["models"]) == {*map(str, checkpoints), ENSEMBLE_MEAN, ENSEMBLE_LOWER}
    revealed = {m["revealed_cm2"] for m in result["models"].values()}
    assert len(revealed) == 1  # one split, one label, whatever the model
    pushes = result["models"][ENSEMBLE_MEAN]["pushes"]
    assert pushes >= 1 and result["split"] == "val"
    assert (tmp_path / "screen.png").stat().st_size > 5_000
    assert "calibration" in done.stdout and ENSEMBLE_LOWER in done.stdout
    # user errors: a line naming the problem, no traceback
    wrong = run_command("ppg-srpnet-screen", f"--dataset.root={labelled_vines}", "--top_fraction=0")
    assert wrong.returncode != 0 and "Traceback" not in wrong.stderr and "top_fraction" in wrong.stderr
    mixed = [project_checkpoint("vines"), project_checkpoint("dracaena_fast")]  # two plants
    wrong = run_command(
        "ppg-srpnet-screen", f"--checkpoints=[{', '.join(map(str, mixed))}]", f"--dataset.root={labelled_vines}"
    )
    assert wrong.returncode != 0 and "Traceback" not in wrong.stderr and "one plant" in wrong.stderr
