"""Publishing datasets: the network boundary (HfApi, card upload, card validation) is stubbed."""

from pathlib import Path

import pytest
from ppg_datasets.hub import describe, publish
from ppg_datasets.label import LabelConfig, label_dataset


class RecordingHfApi:
    calls: list  # one recorder per test, reset by the fixture

    def __init__(self, *args, **kwargs):
        pass

    def __getattr__(self, name):
        def record(*args, **kwargs):
            RecordingHfApi.calls.append((name, kwargs))

        return record


@pytest.fixture
def hub(monkeypatch):
    import huggingface_hub.repocard as repocard
    import lerobot.datasets.lerobot_dataset as lerobot_dataset

    RecordingHfApi.calls = []
    cards = []
    monkeypatch.setattr(lerobot_dataset, "HfApi", RecordingHfApi)

    def upload_file(path_or_fileobj, **kwargs):
        cards.append(Path(path_or_fileobj).read_text())  # a temporary README.md, gone after the call
        return "https://stub"

    monkeypatch.setattr(repocard, "upload_file", upload_file)
    monkeypatch.setattr(repocard.RepoCard, "validate", lambda self, repo_type=None: None)
    return RecordingHfApi.calls, cards


def uploaded_card(cards) -> str:
    (card,) = cards
    return card


def test_publishing_a_labelled_dataset_uploads_its_folder_and_a_card(recorded_vines, tmp_path, hub):
    calls, cards = hub
    target = tmp_path / "labelled"
    label_dataset(LabelConfig("local/ppg_sim_test", str(recorded_vines), str(target)))
    publish("me/ppg_vines_all", target, private=True, tags=["simulation"])
    uploads = [kw for name, kw in calls if name == "upload_folder"]
    assert uploads and uploads[0]["folder_path"] == target and uploads[0]["repo_id"] == "me/ppg_vines_all"
    assert (
        "create_repo",
        {"repo_id": "me/ppg_vines_all", "private": True, "repo_type": "dataset", "exist_ok": True},
    ) in calls
    card = uploaded_card(cards)
    for tag in ("LeRobot", "ppg-lerobot", "push-past-green", "vines", "labelled", "vines_all", "simulation"):
        assert f"- {tag}" in card
    assert "**Rule:** `vines_all`" in card and "train 1 episodes (`0:1`)" in card
    assert "| push angle (deg) | pushes | mean revealed cm^2 |" in card


def test_publishing_a_raw_log_describes_what_was_recorded(recorded_vines, hub):
    calls, cards = hub
    publish("me/ppg_vines_raw", recorded_vines)
    card = uploaded_card(cards)
    assert "- raw-interaction-log" in card and "**pushes:** 6" in card and "**Episodes:** 3" in card
    assert [kw["folder_path"] for name, kw in calls if name == "upload_folder"] == [recorded_vines]


def test_cards_refuse_foreign_datasets(tmp_path):
    with pytest.raises(FileNotFoundError):
        describe(tmp_path)
