"""What a dataset stores about its plant keeps its meaning: fixed codes, and recordings made before the
codes existed still load and label as what they were."""

import json
import shutil
from pathlib import Path

import pytest
from ppg_datasets.hub import describe
from ppg_datasets.label import LabelConfig, label_dataset

from ppg_lerobot.plants import get_plant, plant_with_code

LEGACY = Path(__file__).resolve().parents[1] / "data" / "legacy_dracaena_grown"


def test_the_code_table_is_the_order_older_recordings_stored():
    # Before the codes, datasets stored list positions: plants (vines, dracaena), and the variants in
    # their declaration order. The codes must equal those positions forever.
    assert {name: get_plant(name).code for name in ("vines", "dracaena")} == {"vines": 0, "dracaena": 1}
    assert get_plant("vines").variant_codes == {"base": 0, "sparse": 1, "separated": 2}
    assert get_plant("dracaena").variant_codes == {"base": 0, "grown": 1}
    assert plant_with_code(1).name == "dracaena"


@pytest.mark.slow
def test_a_recording_from_before_the_codes_labels_as_the_plant_it_was(tmp_path):
    source = tmp_path / "legacy"
    shutil.copytree(LEGACY, source)  # the committed copy is only read
    summary = label_dataset(LabelConfig("local/legacy", str(source), str(tmp_path / "labelled")))
    assert summary["plant"] == "dracaena" and summary["rule"] == "dracaena" and summary["pushes"] == 3
    labelled = json.loads((tmp_path / "labelled" / "meta" / "info.json").read_text())
    assert "observation.height_drop" in labelled["features"]  # the Dracaena rule's regression target
    card, tags = describe(source, "local/legacy")
    assert "dracaena (grown)" in card and "dracaena" in tags
