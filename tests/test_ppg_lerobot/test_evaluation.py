"""The statistics the experiments report: average precision, the F1-best threshold."""

import pytest

from ppg_lerobot.evaluation import average_precision, best_f1_threshold, scores_at_threshold


def test_average_precision_matches_a_hand_computed_case():
    # ranked: 0.9 T, 0.8 F, 0.7 T, 0.6 F -> AP = 0.5 * 1 + 0.5 * 2/3
    assert average_precision([0.6, 0.9, 0.7, 0.8], [0, 1, 1, 0]) == pytest.approx(0.5 + 0.5 * 2 / 3)
    # tied scores are one threshold: {0.5: T, F} then 0.1: T -> 0.5 * 0.5 + 0.5 * 2/3
    assert average_precision([0.5, 0.5, 0.1], [1, 0, 1]) == pytest.approx(0.25 + 1 / 3)
    assert average_precision([0.1, 0.2, 0.9], [0, 0, 1]) == 1.0
    with pytest.raises(ValueError, match="without a single positive"):
        average_precision([0.3, 0.4], [0, 0])


def test_scores_at_a_fixed_threshold_count_what_reaches_it():
    scores, labels = [0.9, 0.4, 0.3, 0.1], [True, True, False, False]
    at = scores_at_threshold(scores, labels, 0.5)
    assert at["precision"] == pytest.approx(1.0) and at["recall"] == pytest.approx(0.5)
    assert at["f1"] == pytest.approx(2 / 3) and at["predicted_share"] == pytest.approx(0.25)
    assert at["max_score"] == pytest.approx(0.9)
    never = scores_at_threshold([0.3, 0.2], [True, False], 0.5)  # a model that never reaches 0.5
    assert never["f1"] == 0.0 and never["predicted_share"] == 0.0 and never["max_score"] == pytest.approx(0.3)


def test_the_f1_threshold_separates_a_clean_ranking():
    threshold, f1 = best_f1_threshold([0.9, 0.3, 0.2, 0.1], [True, True, False, False])
    assert threshold == pytest.approx(0.3) and f1 == pytest.approx(1.0)
    threshold, f1 = best_f1_threshold([0.9, 0.8, 0.1], [True, False, True])
    assert f1 == pytest.approx(max(2 * 0.5 * 0.5 / 1.0, 2 * (2 / 3) * 1 / (2 / 3 + 1)))
