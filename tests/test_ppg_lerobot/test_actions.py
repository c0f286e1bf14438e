import math

import numpy as np
import pytest

from ppg_lerobot.actions import ACTION_NAMES, Push, Rect, push_waypoints, sample_grid_pushes, wrap_angle
from ppg_lerobot.plants.dracaena import DRACAENA
from ppg_lerobot.plants.vines import VINES


def test_vines_grid_is_the_papers():
    space = VINES.action_space
    assert len(space.grid_x) == 20 and len(space.grid_y) == 20
    assert np.allclose(space.grid_x[:2], [-0.19, -0.17])
    grid = space.grid()
    assert grid.shape == (400 * 7, 5)
    assert np.allclose(sorted(set(np.round(grid[:, 3], 6))), np.round([k * math.pi / 6 for k in range(7)], 6))
    assert np.all(grid[:, 4] <= 0.15 + 1e-12)
    # a start 1 cm from the right edge pushing right can only go 1 cm
    row = grid[(np.isclose(grid[:, 0], 0.19)) & np.isclose(grid[:, 3], 0.0)]
    assert np.allclose(row[:, 4], 0.01)
    assert all(space.is_feasible(Push.from_array(g)) for g in grid[::37])


def test_dracaena_grid_excludes_the_stem():
    space = DRACAENA.action_space
    assert (len(space.grid_x), len(space.grid_y)) == (29, 27)
    starts = space.grid_starts()
    assert len(starts) == 783 - 25  # 5 x 5 cell centres lie strictly inside the 12 cm stem rectangle
    assert not space.excluded.contains(starts[:, 0], starts[:, 1], -1e-9).any()
    assert space.grid().shape == (len(starts) * 8 * 3, 5)
    assert np.allclose(space.z_levels, [0.225, 0.275, 0.325])


@pytest.mark.parametrize(
    "push, expected",
    [
        (Push(0.5, 0.0, 0.012, 0.0, 0.15), Push(0.2, 0.0, 0.012, 0.0, 0.0)),  # start clipped, no room left
        (Push(0.0, -0.3, 0.3, math.pi / 2, 0.5), Push(0.0, -0.2, 0.012, math.pi / 2, 0.15)),
        (Push(0.0, 0.0, 0.012, -0.1, 0.1), Push(0.0, 0.0, 0.012, 0.0, 0.1)),  # never push downwards
        (Push(0.0, 0.0, 0.012, 4.5, 0.1), Push(0.0, 0.0, 0.012, math.pi, 0.1)),
        (Push(0.0, 0.0, 0.012, 1.0, -0.2), Push(0.0, 0.0, 0.012, 1.0, 0.0)),
    ],
)
def test_vines_clipping(push, expected):
    clipped = VINES.action_space.clip(push)
    assert np.allclose(clipped.to_array(), expected.to_array())
    assert VINES.action_space.is_feasible(clipped)


def test_clipping_moves_starts_out_of_the_excluded_rectangle():
    space = DRACAENA.action_space
    clipped = space.clip(Push(0.05, 0.01, 0.1, 3 * math.pi, 0.15))
    assert not space.excluded.contains(clipped.x, clipped.y, -1e-9)
    assert (clipped.x, clipped.y) == (0.06, 0.01)
    assert clipped.z == pytest.approx(0.225) and clipped.theta == pytest.approx(math.pi)
    assert space.violations(Push(0.0, 0.0, 0.3, 0.0, 0.1))[0].startswith("start (0.000, 0.000) m is inside")


def test_violations_name_the_problem():
    problems = VINES.action_space.violations(Push(0.3, 0.0, 0.05, -1.0, 0.2))
    assert any("outside the reachable region" in p for p in problems)
    assert any("insertion z" in p for p in problems)
    assert any("angle" in p for p in problems)


def test_bad_action_dicts_are_named():
    good = Push(0.0, 0.0, 0.012, 0.0, 0.1).to_action()
    with pytest.raises(ValueError, match=r"missing keys.*push_theta\.pos"):
        Push.from_action({k: v for k, v in good.items() if k != "push_theta.pos"})
    with pytest.raises(ValueError, match=r"not finite: push_x\.pos"):
        Push.from_action({**good, "push_x.pos": float("nan")})
    with pytest.raises(ValueError, match=r"push_length\.pos.*not a number"):
        Push.from_action({**good, "push_length.pos": "far"})
    assert Push.from_action(good) == Push(0.0, 0.0, 0.012, 0.0, 0.1)
    assert list(good) == list(ACTION_NAMES)


def test_end_of_trial_is_a_negative_length():
    end = Push.end_of_trial()
    assert end.is_end_of_trial and not Push(0, 0, 0, 0, 0).is_end_of_trial


def test_waypoints_are_the_four_of_the_paper():
    w = push_waypoints(Push(0.0, 0.1, 0.012, math.pi / 2, 0.05), clearance_z=0.15)
    assert np.allclose(w, [[0, 0.1, 0.15], [0, 0.1, 0.012], [0, 0.15, 0.012], [0, 0.15, 0.15]])


def test_rect_distance_and_wrap():
    r = Rect(-1, 1, -1, 1)
    assert r.distance_along(0.5, 0.0, 0.0) == pytest.approx(0.5)
    assert r.distance_along(0.0, 0.0, math.pi / 4) == pytest.approx(math.sqrt(2))
    assert wrap_angle(-math.pi / 2) == pytest.approx(3 * math.pi / 2)
    with pytest.raises(ValueError):
        Rect(1, 0, 0, 1)


def test_sampling_is_seeded_and_restrictable():
    space = VINES.action_space
    a = sample_grid_pushes(space, np.random.default_rng(1), 50, angles=(0.0, math.pi))
    b = sample_grid_pushes(space, np.random.default_rng(1), 50, angles=(0.0, math.pi))
    assert a == b
    assert {round(p.theta, 6) for p in a} <= {0.0, round(math.pi, 6)}
    with pytest.raises(ValueError, match="not among the plant's push angles"):
        sample_grid_pushes(space, np.random.default_rng(1), 1, angles=(0.3,))


def test_the_stem_exclusion_is_configurable():
    from ppg_lerobot.plants import plant_setup

    wide = plant_setup("dracaena", [-0.1, 0.1, -0.08, 0.08]).action_space
    assert len(wide.grid_starts()) == 783 - 9 * 7
    assert plant_setup("dracaena", []).action_space.excluded is None
    assert plant_setup("dracaena").action_space.excluded == DRACAENA.action_space.excluded
    with pytest.raises(ValueError, match="x_min, x_max, y_min, y_max"):
        plant_setup("dracaena", [0.1, 0.2])
