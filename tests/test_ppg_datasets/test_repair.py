"""ppg-repair-recording: a recording lerobot-record was killed in loads again with its finished episodes."""

import hashlib
import io
import json
import os
import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from lerobot.datasets import LeRobotDataset
from ppg_datasets.parquet_recovery import ParquetRecoveryError, _CutShort, read_page, recover_row_groups
from ppg_datasets.reading import DatasetReadError, open_dataset
from ppg_datasets.repair import RepairConfig, repair_recording

DATA_FILE = Path("data/chunk-000/file-000.parquet")
EPISODES_FILE = Path("meta/episodes/chunk-000/file-000.parquet")
VIDEO_MEAN_TOLERANCE = 0.02  # colour in [0, 1], depth in m: the videos are lossy, LeRobot read the frames


def footerless(data: bytes) -> bytes:
    """A parquet file's bytes as a killed writer leaves them: no footer, its length or closing magic."""
    footer_length = int.from_bytes(data[-8:-4], "little")
    return data[: -8 - footer_length]


def row_group_start(metadata: pq.FileMetaData, index: int) -> int:
    group = metadata.row_group(index)
    return min(
        c.dictionary_page_offset if c.has_dictionary_page else c.data_page_offset
        for c in (group.column(k) for k in range(group.num_columns))
    )


def three_row_groups() -> tuple[bytes, list[pa.Table]]:
    """A parquet file of three row groups with every kind of column LeRobot writes (fixed-size lists,
    ints, floats, strings, image structs) and a boolean and a variable list, in small pages so that its
    column chunks span several pages and the unique strings overflow their dictionary. The last column is
    flat, as LeRobot's are (task_index; meta/episodes/file_index): that is where a row group ends."""
    rng = np.random.default_rng(0)
    tables = []
    for group in range(3):
        rows = 150 + 10 * group
        tables.append(
            pa.table(
                {
                    "action": pa.array(
                        rng.normal(size=(rows, 3)).astype(np.float32).tolist(), pa.list_(pa.float32(), 3)
                    ),
                    "index": pa.array(np.arange(rows) + 1000 * group, pa.int64()),
                    "flag": pa.array(rng.random(rows) > 0.5),
                    "task": pa.array([f"task {group}-{i}" for i in range(rows)]),
                    "image": pa.array(
                        [{"bytes": rng.bytes(40), "path": f"frame-{i:06d}.png"} for i in range(rows)],
                        pa.struct([("bytes", pa.binary()), ("path", pa.string())]),
                    ),
                    "counts": pa.array([list(range(i % 4)) for i in range(rows)], pa.list_(pa.int64())),
                    "task_index": pa.array(np.full(rows, group), pa.int64()),  # flat and last, as in LeRobot's
                }
            )
        )
    sink = io.BytesIO()
    options = {
        "compression": "snappy",
        "use_dictionary": True,
        "data_page_size": 512,
        "dictionary_pagesize_limit": 1024,
    }
    with pq.ParquetWriter(sink, tables[0].schema, **options) as writer:
        for table in tables:
            writer.write_table(table)
    return sink.getvalue(), tables


@pytest.mark.parametrize("cut_into_last", [None, 1, 3, 200, -1], ids=["footer", "1B", "3B", "200B", "all-but-1B"])
def test_every_complete_row_group_of_a_footerless_file_comes_back(tmp_path, cut_into_last):
    data, tables = three_row_groups()
    metadata = pq.ParquetFile(io.BytesIO(data)).metadata
    encodings = metadata.row_group(0).column(3).encodings
    assert "PLAIN" in encodings and "RLE_DICTIONARY" in encodings  # the strings overflowed their dictionary
    body = footerless(data)
    last = row_group_start(metadata, 2)
    kept = body if cut_into_last is None else body[: last + cut_into_last if cut_into_last > 0 else cut_into_last]
    path = tmp_path / "killed.parquet"
    path.write_bytes(kept)
    recovered = recover_row_groups(path, tables[0].schema)
    expected = tables if cut_into_last is None else tables[:2]
    assert len(recovered.row_groups) == len(expected)
    assert all(got.equals(want) for got, want in zip(recovered.row_groups, expected, strict=True))
    assert recovered.cut_bytes == (0 if cut_into_last is None else len(kept) - last)
    print(
        f"cut {len(body) - len(kept)} of {len(body)} bytes: {len(expected)} row groups, {recovered.cut_bytes} B dropped"
    )


def test_at_any_cut_the_row_groups_before_it_come_back(tmp_path):
    data, tables = three_row_groups()
    metadata = pq.ParquetFile(io.BytesIO(data)).metadata
    body = footerless(data)
    starts = [row_group_start(metadata, i) for i in range(3)] + [len(body)]
    path = tmp_path / "killed.parquet"
    for cut in range(len(body), 4, -173):
        path.write_bytes(body[:cut])
        complete = sum(1 for end in starts[1:] if end <= cut)
        recovered = recover_row_groups(path, tables[0].schema)
        assert [t.num_rows for t in recovered.row_groups] == [t.num_rows for t in tables[:complete]], cut
        assert recovered.cut_bytes == cut - starts[complete], cut


def test_bytes_that_are_not_parquet_are_refused_and_garbage_never_crashes(tmp_path):
    path = tmp_path / "noise.parquet"
    path.write_bytes(np.random.default_rng(1).bytes(3000))
    with pytest.raises(ParquetRecoveryError, match="magic bytes"):
        recover_row_groups(path, pa.schema([("index", pa.int64())]))
    path.write_bytes(b"PAR1" + np.random.default_rng(2).bytes(3000))
    assert recover_row_groups(path, pa.schema([("index", pa.int64())])).row_groups == []
    rng = np.random.default_rng(3)
    for _ in range(3000):  # fastparquet's reader segfaults on garbage; the header check keeps it away
        noise = rng.bytes(int(rng.integers(1, 300)))
        with pytest.raises(_CutShort):
            read_page(noise, 0, len(noise))


def tree_digest(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() for p in root.rglob("*") if p.is_file()
    }


def killed_copy(source: Path, target: Path, cut_last_episode: bool = False) -> Path:
    """``source`` as lerobot-record leaves it when killed in the episode after its last: the data parquet
    without its footer (and with the last row group cut when asked), no meta/episodes, and the first
    frame of the episode in progress staged under images/."""
    shutil.copytree(source, target)
    data = (source / DATA_FILE).read_bytes()
    body = footerless(data)
    if cut_last_episode:
        metadata = pq.ParquetFile(source / DATA_FILE).metadata
        body = body[: row_group_start(metadata, metadata.num_row_groups - 1) + 100]
    (target / DATA_FILE).write_bytes(body)
    shutil.rmtree(target / "meta" / "episodes")
    episodes = json.loads((source / "meta" / "info.json").read_text())["total_episodes"]
    staged = target / "images" / "observation.images.map_rgb" / f"episode-{episodes:06d}"
    staged.mkdir(parents=True)
    shutil.copy(next((source / "videos").rglob("*.mp4")), staged / "frame-000000.png")  # any bytes will do
    return target


def test_open_dataset_names_the_repair_for_a_killed_recording(recorded_vines, tmp_path):
    root = killed_copy(recorded_vines, tmp_path / "killed")
    with pytest.raises(DatasetReadError, match=f"looks killed mid-write .*; run ppg-repair-recording --root={root}"):
        open_dataset("local/x", root)


def test_a_killed_recording_is_rebuilt_as_lerobot_wrote_it(recorded_vines, tmp_path):
    root = killed_copy(recorded_vines, tmp_path / "killed")
    damaged = tree_digest(root)
    report = repair_recording(RepairConfig(root=str(root)))
    assert (report["episodes"], report["frames"], report["dropped"]) == (3, 9, [])
    assert report["stats_json"] == "kept" and report["info_json"] == "kept"
    assert (
        report["moved_out"] == ["images/observation.images.map_rgb/episode-000003"] and not (root / "images").exists()
    )
    assert pq.read_table(root / DATA_FILE).equals(pq.read_table(recorded_vines / DATA_FILE))
    assert pq.ParquetFile(root / DATA_FILE).num_row_groups == 3  # one per episode, as LeRobot writes them
    for name in ("meta/info.json", "meta/stats.json"):
        assert (root / name).read_bytes() == (recorded_vines / name).read_bytes()
    rebuilt, original = (pq.read_table(r / EPISODES_FILE) for r in (root, recorded_vines))
    assert rebuilt.schema.equals(original.schema)
    video_keys = [k for k, ft in LeRobotDataset("local/x", root=root).meta.features.items() if ft["dtype"] == "video"]
    for column in original.column_names:
        if not any(column.startswith(f"stats/{k}/") for k in video_keys):
            assert rebuilt.column(column).equals(original.column(column)), column  # recomputed the same
        elif column.endswith("/mean"):
            difference = np.abs(np.asarray(rebuilt[column].to_pylist()) - np.asarray(original[column].to_pylist()))
            assert difference.max() < VIDEO_MEAN_TOLERANCE, column
    kept_aside = Path(report["originals_moved_to"])  # the damaged file and the staged frame, as they were
    assert kept_aside == tmp_path / "killed.damaged"
    for name in (str(DATA_FILE), "images/observation.images.map_rgb/episode-000003/frame-000000.png"):
        assert hashlib.sha256((kept_aside / name).read_bytes()).hexdigest() == damaged[name]
    assert json.loads((kept_aside / "repair.json").read_text())["episodes"] == 3


def test_an_episode_whose_data_the_kill_cut_is_dropped_everywhere(recorded_vines, tmp_path):
    root = killed_copy(recorded_vines, tmp_path / "killed", cut_last_episode=True)
    report = repair_recording(RepairConfig(root=str(root)))
    assert (report["episodes"], report["frames"]) == (2, 6)
    assert report["dropped"] == [
        f"{DATA_FILE}: 100 bytes of a row group the kill cut short",
        "meta/info.json counted 3 episodes, complete on disk: 2",
    ]
    assert report["info_json"] == "rewritten with the kept episodes"
    assert report["stats_json"] == "recomputed from the kept episodes"
    assert set(report["unused_video_seconds"].values()) == {3.0}  # the dropped episode's frames stay in the videos
    assert sorted(report["moved_out"]) == ["images/observation.images.map_rgb/episode-000003"]
    info = json.loads((root / "meta" / "info.json").read_text())
    assert (info["total_episodes"], info["total_frames"], info["splits"]) == (2, 6, {"train": "0:2"})
    stats = json.loads((root / "meta" / "stats.json").read_text())
    assert stats["index"]["count"] == [6] and stats["index"]["max"] == [5]
    dataset = LeRobotDataset("local/x", root=root)
    assert (dataset.num_episodes, len(dataset)) == (2, 6)
    original = LeRobotDataset("local/x", root=recorded_vines)
    for i in (0, 5):
        assert np.array_equal(dataset[i]["observation.state"], original[i]["observation.state"])


def test_a_dry_run_changes_nothing(recorded_vines, tmp_path):
    root = killed_copy(recorded_vines, tmp_path / "killed")
    before = tree_digest(root)
    report = repair_recording(RepairConfig(root=str(root), dry_run=True))
    assert report["dry_run"] and report["episodes"] == 3
    assert tree_digest(root) == before and not (tmp_path / "killed.damaged").exists()


def test_a_whole_recording_has_nothing_to_repair(recorded_vines):
    before = tree_digest(recorded_vines)
    with pytest.raises(ValueError, match=r"Nothing to repair: every parquet file of .* has its footer"):
        repair_recording(RepairConfig(root=str(recorded_vines)))
    assert tree_digest(recorded_vines) == before


def test_a_missing_root_is_named(tmp_path):
    with pytest.raises(FileNotFoundError, match=f"No recording at {tmp_path / 'nowhere'}"):
        repair_recording(RepairConfig(root=str(tmp_path / "nowhere")))


def test_a_recording_still_being_written_is_left_alone(recorded_vines, tmp_path):
    root = killed_copy(recorded_vines, tmp_path / "killed")
    before = tree_digest(root)
    with (
        (root / DATA_FILE).open("ab"),
        pytest.raises(ValueError, match=f"still being written \\(process {os.getpid()}"),
    ):
        repair_recording(RepairConfig(root=str(root)))
    assert tree_digest(root) == before


def test_frames_staged_for_an_unsaved_episode_are_moved_out_of_a_whole_recording(recorded_vines, tmp_path):
    """A kill in an episode's first seconds, before LeRobot opened any file of its session."""
    root = tmp_path / "whole"
    shutil.copytree(recorded_vines, root)
    staged = root / "images" / "observation.images.map_rgb" / "episode-000003"
    staged.mkdir(parents=True)
    (staged / "frame-000000.png").write_bytes(b"staged")
    report = repair_recording(RepairConfig(root=str(root)))
    assert (report["episodes"], report["moved_out"]) == (3, ["images/observation.images.map_rgb/episode-000003"])
    assert not (root / "images").exists()
    assert (tmp_path / "whole.damaged" / "images/observation.images.map_rgb/episode-000003/frame-000000.png").is_file()
