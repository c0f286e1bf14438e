"""ppg-regenerate-datasets on its tiny plan: the stock lerobot-record ends an episode per trial; a second run
verifies and keeps what is sound and rebuilds a damaged dataset with what was made from it, identical to the
manifest of the first run."""

import json
import os
import signal
import subprocess

import pytest
from conftest import BIN, run_command
from ppg_datasets.dataset_plans import RECIPE_FILE
from ppg_datasets.manifest import Z_TOLERANCE, compare, summary_lines
from ppg_datasets.regenerate import RegenerateConfig, Regeneration

from ppg_lerobot.integrity import CHECKSUMS_FILE, write_checksums


def regenerate(home, manifest, *flags):
    result = run_command(
        "ppg-regenerate-datasets",
        "--plan=tiny",
        "--plants=[vines]",
        f"--manifest={manifest}",
        *flags,
        HF_LEROBOT_HOME=str(home),
    )
    assert result.returncode == 0, result.stderr[-3000:]
    return result.stderr


@pytest.mark.slow
def test_a_regeneration_records_every_trial_then_keeps_sound_datasets_and_rebuilds_a_damaged_one(tmp_path):
    home, manifest = tmp_path / "lerobot_home", tmp_path / "tiny.json"
    regenerate(home, manifest, "--write_manifest=true")
    datasets = json.loads(manifest.read_text())["datasets"]
    assert set(datasets) == {"vines_tiny_1000", "vines_tiny_2000", "vines_tiny", "vines_tiny_vines_all"}
    for chunk in ("vines_tiny_1000", "vines_tiny_2000"):  # 2 trials of 2 pushes, one episode each
        facts = datasets[chunk]
        assert (facts["episodes"], facts["trials"], facts["trials_ended"], facts["pushes"]) == (2, 2, 2, 4)
        assert facts["frames"] == 6  # no idle frames: each trial's pushes and its end-of-trial frame
    assert datasets["vines_tiny"]["pushes"] == datasets["vines_tiny_vines_all"]["pushes"] == 8
    root = home / "ppg_lerobot"
    assert (root / "vines_tiny_vines_all" / "meta" / "info.json").is_file()  # where LeRobot looks by default

    stored = json.loads((root / "vines_tiny_1000" / RECIPE_FILE).read_text())
    assert datasets["vines_tiny_1000"]["recipe"] == stored and (stored["first_seed"], stored["camera_px"]) == (1000, 64)
    damaged = root / "vines_tiny" / "data" / "chunk-000" / "file-000.parquet"  # the merge of the chunks
    data = bytearray(damaged.read_bytes())
    data[len(data) // 2] ^= 1
    damaged.write_bytes(data)
    (root / "vines_tiny_2000" / RECIPE_FILE).unlink()  # made before recipes were kept
    write_checksums(root / "vines_tiny_2000")
    second = regenerate(home, manifest)
    assert "vines_tiny_1000: there and verified, kept (" in second
    assert "vines_tiny_2000: there and verified, kept; its recipe recorded" in second
    assert json.loads((root / "vines_tiny_2000" / RECIPE_FILE).read_text()) == datasets["vines_tiny_2000"]["recipe"]
    assert "vines_tiny: damaged" in second  # and what was made from it, though it verifies:
    assert "vines_tiny_vines_all: made from a dataset rebuilt in this run; making it" in second
    assert "counts differ" not in second and "4 counts equal; recipe equal; mean_revealed_cm2 equal" in second
    assert second.count("files identical") == 4, second[-2000:]  # the same seeds here: the same data

    stale = root / "vines_tiny_1000"  # as if made when the plan had a larger camera: sound, but stale
    (stale / RECIPE_FILE).write_text(json.dumps({**stored, "camera_px": 128}))
    write_checksums(stale)
    regeneration = Regeneration(RegenerateConfig(plan="tiny", plants=["vines"]), root, BIN)
    why = regeneration.is_sound(regeneration.jobs["vines_tiny_1000"])
    assert why == "made by another recipe: {'camera_px': (128, 64)} (found, asked)"


def test_a_regeneration_fails_on_counts_or_statistics_off_the_manifest_and_passes_noise():
    files = {"data/chunk-000/file-000.parquet": "parquet:ab"}
    statistics = {"mean_revealed_cm2": 20.0, "sd_trial_mean_revealed_cm2": 12.0, "sd_revealed_cm2": 30.0}
    expected = {"pushes": 400, "trials": 40, "statistics": statistics, "files": files}
    allowed = Z_TOLERANCE * (2 * 12.0**2 / 40) ** 0.5  # 8.0 cm2 between two means of 40 trials
    near = {**expected, "statistics": {**statistics, "mean_revealed_cm2": 20.0 + 0.9 * allowed}, "files": {}}
    findings = {f.what: f for f in compare("d", expected, near)}
    assert findings["mean_revealed_cm2"].verdict == "within tolerance"
    assert findings["files"].verdict == "not identical" and all(f.ok for f in findings.values())
    assert not {f.what: f for f in compare("d", expected, near, same_machine=True)}["files"].ok
    far = {**near, "statistics": {**near["statistics"], "mean_revealed_cm2": 20.0 + 1.1 * allowed}, "trials": 39}
    bad = [f for f in compare("d", expected, far) if not f.ok]
    assert [f.what for f in bad] == ["trials", "mean_revealed_cm2"]
    assert summary_lines(bad)[0].startswith("d: counts differ: trials 39 against 40; mean_revealed_cm2 differs")
    missing = {**near, "statistics": {}}
    assert [f.what for f in compare("d", expected, missing) if not f.ok] == ["mean_revealed_cm2"]


@pytest.mark.slow
def test_a_stopped_regeneration_stops_its_recordings_and_leaves_nothing_that_passes_for_finished(tmp_path):
    home = tmp_path / "lerobot_home"
    command = [
        str(BIN / "ppg-regenerate-datasets"),
        "--plan=tiny",
        "--plants=[dracaena]",
        f"--manifest={tmp_path / 'm.json'}",
    ]
    process = subprocess.Popen(
        command, stderr=subprocess.PIPE, text=True, env={**os.environ, "HF_LEROBOT_HOME": str(home)}
    )
    for line in process.stderr:  # stop it mid-recording, as a job scheduler would
        if "dracaena_tiny_6000: trial 1 of 2" in line:
            process.send_signal(signal.SIGTERM)
            break
    rest = process.stderr.read()
    assert process.wait(timeout=120) == 130 and "Stopped. The datasets finished so far are kept" in rest
    chunk = home / "ppg_lerobot" / "dracaena_tiny_6000"
    recordings = subprocess.run(["pgrep", "-f", "--", f"--dataset.root={chunk}"], capture_output=True, text=True)
    assert recordings.returncode == 1, recordings  # no process matched: its lerobot-record is stopped with it
    assert not (chunk / CHECKSUMS_FILE).exists()  # so the next run makes the chunk again
