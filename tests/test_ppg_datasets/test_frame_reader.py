"""frame_reader reads a run of frames as LeRobot reads them one by one, across episodes."""

import torch
from ppg_datasets.frame_reader import read_frames
from ppg_datasets.reading import open_dataset


def test_frames_read_together_are_those_lerobot_reads_one_at_a_time(recorded_vines, recorded_dracaena):
    for root in (recorded_vines, recorded_dracaena):
        source = open_dataset("local/ppg_sim_test", root)
        indices = [0, 1, 2, *range(4, len(source))]  # runs within and across episodes, with a gap
        assert len({int(source[i]["episode_index"]) for i in indices}) == source.num_episodes
        for one, together in zip((source[i] for i in indices), read_frames(source, indices), strict=True):
            assert one.keys() == together.keys()
            for key, value in one.items():
                if isinstance(value, torch.Tensor):
                    assert value.dtype == together[key].dtype and torch.equal(value, together[key]), key
                else:
                    assert value == together[key], key
