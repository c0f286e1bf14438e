import numpy as np
import pytest

from ppg_lerobot.geometry import MapImages
from ppg_lerobot.labels import reveal, revealed_height_drop
from ppg_lerobot.plants.vines import BLUE_BOARD, revealed_board


def maps(rgb, height=None, valid=None):
    shape = rgb.shape[:2]
    return MapImages(
        rgb=rgb,
        height=np.zeros(shape, np.float32) if height is None else height,
        valid=np.ones(shape, bool) if valid is None else valid,
    )


BLUE = (40, 80, 200)
GREEN = (40, 160, 50)


def test_board_colour_is_read_as_rgb():
    rgb = np.array([[BLUE, GREEN, BLUE[::-1]]], dtype=np.uint8)
    # blue is board, green is not, and the same pixel read as BGR (a reddish orange) is not either
    assert BLUE_BOARD.mask(rgb).tolist() == [[True, False, False]]


def test_vines_all_reveals_board_that_appears_and_skips_invalid_pixels():
    before = maps(np.array([[GREEN, GREEN, BLUE, GREEN]], np.uint8))
    after = maps(np.array([[BLUE, GREEN, BLUE, BLUE]], np.uint8), valid=np.array([[True, True, True, False]]))
    label = revealed_board(before, after)
    assert label.revealed.tolist() == [[True, False, False, False]]
    assert label.valid.tolist() == [[True, True, True, False]]


def test_vines_5cm_is_a_height_drop_above_threshold():
    rgb = np.zeros((1, 3, 3), np.uint8)
    before = maps(rgb, height=np.array([[0.10, 0.10, 0.10]], np.float32))
    after = maps(rgb, height=np.array([[0.04, 0.06, 0.20]], np.float32))
    assert revealed_height_drop(before, after).revealed.tolist() == [[True, False, False]]


def test_unknown_rule_and_mismatched_maps_are_named():
    a = maps(np.zeros((2, 2, 3), np.uint8))
    with pytest.raises(ValueError, match="Unknown label rule 'vines_1cm'"):
        reveal("vines_1cm", a, a, None)
    with pytest.raises(ValueError, match="Map shapes differ"):
        revealed_board(a, maps(np.zeros((3, 2, 3), np.uint8)))


@pytest.mark.parametrize(
    ("yaw_deg", "shift_m", "search"),
    [(1.5, (0.005, -0.004), "local"), (25.0, (0.01, 0.0), "global")],  # a push's wobble; beyond any
)
def test_the_plant_alignment_recovers_a_rigid_motion_locally_or_globally(dracaena_sim, yaw_deg, shift_m, search):
    from dataclasses import replace

    from ppg_lerobot.registration import DEFAULT_REGISTRATION, plant_points, register, rigid_error
    from ppg_lerobot.sim.scene import rotation_zyx

    before = plant_points(dracaena_sim.observe().maps, dracaena_sim.setup.workspace_map, 0.03)
    truth = np.eye(4)
    truth[:3, :3] = rotation_zyx(np.radians(yaw_deg), 0.0, 0.0)
    truth[:3, 3] = [*shift_m, 0.0]
    after = before @ truth[:3, :3].T + truth[:3, 3]
    found = register(before, after)
    assert found.search == search
    t_err, r_err = rigid_error(found.transform, truth, np.array([0.0, 0.0, 0.3]))
    assert t_err < 1e-3 and r_err < 0.1
    always_global = register(before, after, replace(DEFAULT_REGISTRATION, local_first=False))
    assert always_global.search == "global"
    assert np.allclose(always_global.transform, truth, atol=2e-3)
