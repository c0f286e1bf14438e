"""The PPG planner: CEM and exhaustive search over the push grid, and the revealed space C_t."""

import json
import subprocess
import sys

import numpy as np
import pytest
import torch
from conftest import PROJECT, tiny_policy

from ppg_lerobot.actions import Push
from ppg_lerobot.baselines import SpaghettiPredictor, tiling_sequence
from ppg_lerobot.force_model import ForceModel, closest_approach, fit_force_model
from ppg_lerobot.geometry import MapImages
from ppg_lerobot.planner import PPG, ForceBudget, RevisitDiscount, TrialPushes
from ppg_lerobot.plants.dracaena import DRACAENA
from ppg_lerobot.plants.vines import VINES
from ppg_lerobot.precision import bf16_is_fast
from ppg_lerobot.revealed_space import RevealedSpace
from ppg_lerobot.scorers import (
    BlendedScorer,
    CropScorer,
    EnsembleScorer,
    MapState,
    NetworkScorer,
    PreparedMap,
    PushScorer,
)
from ppg_lerobot.search import CEMSettings, GridIndex, cem, exhaustive


def distance_score(target: np.ndarray):
    """A synthetic score with one optimum: closeness of (x, y, z, theta) to a target push."""

    def score(pushes: np.ndarray) -> np.ndarray:
        d = np.abs(pushes[:, :2] - target[:2]).sum(1) / 0.02 + np.abs(pushes[:, 2] - target[2]) / 0.05
        d = d + np.abs(np.angle(np.exp(1j * (pushes[:, 3] - target[3])))) / (np.pi / 4)
        return np.round(1000 - 10 * d).astype(np.int64)

    return score


@pytest.mark.parametrize("setup", [VINES, DRACAENA], ids=lambda s: s.name)
def test_cem_finds_the_optimum_of_a_synthetic_score(setup):
    grid = setup.action_space.grid()
    target = grid[len(grid) // 3]
    for seed in range(3):
        result = cem(distance_score(target), setup.action_space, np.random.default_rng(seed), CEMSettings(iterations=5))
        assert np.allclose(result.push, target), (seed, result.push, target)
        assert result.evaluated < len(grid)  # it searched, rather than enumerated


def test_cem_samples_stay_on_the_feasible_grid_and_keep_their_spread():
    space = DRACAENA.action_space
    feasible = {tuple(p) for p in space.grid()}
    seen = []

    def score(pushes):
        seen.extend(map(tuple, pushes))
        return np.zeros(len(pushes), dtype=np.int64)  # flat: elites are arbitrary, spread must not vanish

    cem(score, space, np.random.default_rng(0), CEMSettings(iterations=4, samples=100))
    assert set(seen) <= feasible
    assert not any(space.excluded.contains(x, y, -1e-9) for x, y, *_ in seen)
    assert len(set(seen[-100:])) > 10  # the last iteration still explores


def test_grid_index_round_trips_every_push():
    index = GridIndex(VINES.action_space)
    for push in VINES.action_space.grid()[::97]:
        assert np.array_equal(index.pushes[index.key(push)], push)


def square_predictor(crops):
    """Predicts 'revealed' wherever the crop's red channel is bright: a model that sees the image."""
    return crops.rgb[:, 0].float()


def vines_state(bright_box) -> MapState:
    wmap = VINES.workspace_map
    rgb = torch.zeros(3, *wmap.shape)
    r0, r1, c0, c1 = bright_box
    rgb[0, r0:r1, c0:c1] = 1.0
    return MapState(rgb, torch.zeros(1, *wmap.shape), torch.ones(wmap.shape, dtype=torch.bool))


def test_exhaustive_and_cem_agree_where_one_push_sees_the_most_new_space():
    state = vines_state((150, 170, 250, 270))  # a 20 x 20 px bright patch right of centre
    scorer = PushScorer(VINES, CropScorer(VINES, square_predictor, 200))
    nothing_yet = np.zeros(VINES.workspace_map.shape, dtype=bool)

    def score(pushes):
        return scorer(state, pushes, nothing_yet)

    best = exhaustive(score, VINES.action_space)
    assert best.score == 400 and best.evaluated == len(VINES.action_space.grid())
    found = cem(score, VINES.action_space, np.random.default_rng(0))
    assert found.score == best.score
    # what is already revealed no longer counts
    revealed = nothing_yet.copy()
    revealed[150:170, 250:260] = True
    assert scorer(state, best.push[None], revealed)[0] == 200


def test_the_revisit_discount_moves_the_next_push_away_from_where_the_trial_pushed():
    """One bright patch the model always predicts revealed, and C_t never told: the paper's planner pushes
    at the same start again; with the discount the next push starts beyond the radius, and the score it
    reports is still the model's own prediction."""
    rgb = np.zeros((*VINES.workspace_map.shape, 3), dtype=np.uint8)
    rgb[150:170, 250:270, 0] = 255
    maps = MapImages(rgb, np.zeros(VINES.workspace_map.shape, np.float32), np.ones(VINES.workspace_map.shape, bool))
    nothing_yet = np.zeros(VINES.workspace_map.shape, dtype=bool)

    def two_pushes(revisit):
        ppg = PPG("test", VINES, CropScorer(VINES, square_predictor, 200), planner="exhaustive", revisit=revisit)
        ppg.reset(np.random.default_rng(0))
        first = ppg.choose(maps, nothing_yet).to_array()
        second = ppg.choose(maps, nothing_yet).to_array()
        return first, second, ppg.last_plan.score

    first, second, _ = two_pushes(None)
    assert np.array_equal(first, second)
    radius = 0.05
    first_d, second_d, score = two_pushes(RevisitDiscount(0.5, radius))
    assert np.array_equal(first_d, first) and score == 400
    assert np.linalg.norm(second_d[:2] - first_d[:2]) >= radius
    # a new trial forgets the earlier pushes
    ppg = PPG(
        "test", VINES, CropScorer(VINES, square_predictor, 200), planner="exhaustive", revisit=RevisitDiscount(0.5)
    )
    for _ in range(2):
        ppg.reset(np.random.default_rng(0))
        assert np.array_equal(ppg.choose(maps, nothing_yet).to_array(), first)
    with pytest.raises(ValueError, match="revisit discount factor must lie in"):
        RevisitDiscount(0.0)


def test_a_discount_learned_from_the_trial_is_what_nearby_pushes_revealed_over_their_prediction():
    trial = TrialPushes()
    for start, predicted, revealed in (((0.0, 0.0), 100, 25), ((0.2, 0.0), 100, 150), ((0.0, 0.02), 300, 75)):
        trial.add(np.array([*start, 0.0, 0.0, 0.1]), predicted)
        trial.observe(revealed)
    trial.add(np.array([0.4, 0.0, 0.0, 0.0, 0.1]), 100)  # not observed yet: it teaches nothing
    candidates = np.array([[0.01, 0.0, 0, 0, 0.1], [0.21, 0.0, 0, 0, 0.1], [0.4, 0.0, 0, 0, 0.1], [0.6, 0, 0, 0, 0.1]])
    learned = RevisitDiscount(0.5, 0.05, from_trial=True).weights(candidates, trial)
    # near the first and third pushes: (25 + 75) / (100 + 300); near the second it revealed more: 1
    assert np.allclose(learned, [0.25, 1.0, 1.0, 1.0])
    assert np.allclose(RevisitDiscount(0.5, 0.05).weights(candidates, trial), [0.5, 0.5, 0.5, 1.0])
    assert np.allclose(RevisitDiscount(0.5, 0.05, from_trial=True).weights(candidates, TrialPushes()), 1.0)


def test_a_push_that_revealed_nothing_sends_the_learning_planner_elsewhere():
    """The bright patch the model predicts revealed stays unrevealed: the push there revealed nothing, so
    the next push starts beyond the radius, and the score it reports is still the model's own."""
    rgb = np.zeros((*VINES.workspace_map.shape, 3), dtype=np.uint8)
    rgb[150:170, 250:270, 0] = 255
    maps = MapImages(rgb, np.zeros(VINES.workspace_map.shape, np.float32), np.ones(VINES.workspace_map.shape, bool))
    nothing_yet = np.zeros(VINES.workspace_map.shape, dtype=bool)
    revisit = RevisitDiscount(radius_m=0.05, from_trial=True)
    ppg = PPG("test", VINES, CropScorer(VINES, square_predictor, 200), planner="exhaustive", revisit=revisit)
    ppg.reset(np.random.default_rng(0))
    first = ppg.choose(maps, nothing_yet).to_array()
    some = nothing_yet.copy()
    some[0:10, 0:10] = VINES.roi_mask[0:10, 0:10]  # C_t grows elsewhere, by pixels of the region only
    second = ppg.choose(maps, some).to_array()
    assert ppg.trial.revealed[0] == int(VINES.roi_mask[0:10, 0:10].sum())
    assert np.linalg.norm(second[:2] - first[:2]) >= 0.05 and ppg.last_plan.score == 400
    third = ppg.choose(maps, some).to_array()  # the second revealed nothing either
    assert ppg.trial.revealed[1] == 0 and ppg.trial.predicted == [400, 400, 400]
    assert min(np.linalg.norm(third[:2] - p[:2]) for p in (first, second)) >= 0.05
    ppg.reset(np.random.default_rng(0))
    assert not ppg.trial.starts and np.array_equal(ppg.choose(maps, nothing_yet).to_array(), first)


@pytest.mark.parametrize("scale, stays", [(1.0, False), (0.5, True)])
def test_the_learned_discount_measures_reveals_against_the_calibrated_prediction(scale, stays):
    """The first push is predicted 400 px and reveals 200 elsewhere on the board. Against the model's own
    prediction that is half, and the next push moves away; against a prediction calibrated by 0.5 on
    validation seeds, the push did as well as expected, and the planner pushes there again."""
    rgb = np.zeros((*VINES.workspace_map.shape, 3), dtype=np.uint8)
    rgb[150:170, 250:270, 0] = 255
    maps = MapImages(rgb, np.zeros(VINES.workspace_map.shape, np.float32), np.ones(VINES.workspace_map.shape, bool))
    revisit = RevisitDiscount(radius_m=0.05, from_trial=True)
    ppg = PPG(
        "test",
        VINES,
        CropScorer(VINES, square_predictor, 200),
        planner="exhaustive",
        revisit=revisit,
        predicted_scale=scale,
    )
    ppg.reset(np.random.default_rng(0))
    first = ppg.choose(maps, np.zeros(VINES.workspace_map.shape, dtype=bool)).to_array()
    assert ppg.last_plan.score == 400 * scale
    elsewhere = np.zeros(VINES.workspace_map.shape, dtype=bool)
    rows, cols = np.nonzero(VINES.roi_mask)
    elsewhere[rows[:200], cols[:200]] = True
    second = ppg.choose(maps, elsewhere).to_array()
    assert ppg.trial.revealed[0] == 200
    assert np.array_equal(second, first) == stays
    with pytest.raises(ValueError, match="predicted-area scale must be positive"):
        PPG("test", VINES, CropScorer(VINES, square_predictor, 200), predicted_scale=0)


def stem_force_model(near_n: float, far_n: float) -> ForceModel:
    """The Dracaena pressed with ``near_n`` by paths within 5 cm of the stem, ``far_n`` elsewhere."""
    levels = DRACAENA.action_space.z_levels
    return ForceModel("dracaena", (0.0, 0.0), tuple(levels), (0.0, 0.05), 0.75, ((near_n, far_n),) * len(levels), 0)


class StemSweeper:
    """A model that predicts the most new space for paths nearest the Dracaena's stem."""

    crop_size = 200

    def prepare(self, state):
        return None

    def count(self, prepared, actions, counted):
        near = closest_approach(actions.double().numpy(), (0.0, 0.0))
        return torch.from_numpy(np.maximum(1000.0 - 4000.0 * near, 1.0)).float()


def test_a_force_budget_keeps_the_planner_off_pushes_predicted_to_press_too_hard():
    """The model's best pushes sweep by the stem; under a budget that the force model predicts such paths
    to exceed, PPG picks a push whose path stays 5 cm away and reports that push's own prediction. Where
    every push is over budget, the one predicted to press least is chosen."""
    wmap = DRACAENA.workspace_map
    nothing = np.zeros(wmap.shape, dtype=bool)
    maps = MapImages(np.zeros((*wmap.shape, 3), np.uint8), np.zeros(wmap.shape, np.float32), np.ones(wmap.shape, bool))

    def plan(budget):
        ppg = PPG("test", DRACAENA, StemSweeper(), force_budget=budget)
        ppg.reset(np.random.default_rng(0))
        push = ppg.choose(maps, nothing).to_array()
        return push, ppg.last_plan.score

    free, free_score = plan(None)
    assert closest_approach(free[None], (0.0, 0.0))[0] < 0.02  # the paper's planner goes by the stem
    gentle, score = plan(ForceBudget(stem_force_model(500.0, 2.0), 50.0))
    assert closest_approach(gentle[None], (0.0, 0.0))[0] >= 0.05
    own = PushScorer(DRACAENA, StemSweeper())(MapState.from_maps(maps), gentle[None], nothing)[0]
    assert score == pytest.approx(float(own)) and 0 < score < free_score
    # every push over budget: the one predicted to press least (away from the stem) is taken
    over, _ = plan(ForceBudget(stem_force_model(500.0, 80.0), 50.0))
    assert closest_approach(over[None], (0.0, 0.0))[0] >= 0.05
    with pytest.raises(ValueError, match="force budget must be positive"):
        ForceBudget(stem_force_model(1.0, 1.0), 0.0)


def test_the_force_model_is_a_quantile_per_level_and_distance_from_the_stem(tmp_path):
    rng = np.random.default_rng(0)
    grid = DRACAENA.action_space.grid()
    pushes = grid[rng.integers(len(grid), size=600)]
    near = closest_approach(pushes, (0.0, 0.0)) < 0.06  # on a band edge of the default bands
    low = pushes[:, 2] == DRACAENA.action_space.z_levels[0]
    forces = np.where(near & low, 400.0, 3.0) + rng.random(len(pushes))
    model = fit_force_model(DRACAENA, pushes, forces)
    assert model.anchor == (0.0, 0.0) and model.pushes == 600
    predicted = model.predict(pushes)
    assert np.all(predicted[near & low] > 400) and np.all(predicted[~(near & low)] < 4)
    model.save(tmp_path / "force.json")
    assert ForceModel.load(tmp_path / "force.json") == model
    # a path that passes the stem counts, wherever it starts: from 10 cm left, pushed right through it
    assert closest_approach(np.array([[-0.1, 0.0, 0.225, 0.0, 0.15]]), (0.0, 0.0))[0] == pytest.approx(0.0)
    assert closest_approach(np.array([[-0.1, 0.0, 0.225, np.pi, 0.15]]), (0.0, 0.0))[0] == pytest.approx(0.1)
    # the vines have no stem: one band per level
    vines = fit_force_model(VINES, VINES.action_space.grid()[:50], np.ones(50))
    assert vines.anchor is None and vines.radius_edges_m == (0.0,)
    with pytest.raises(FileNotFoundError, match=r"fit_force_model\.py"):
        ForceModel.load(tmp_path / "none.json")


def test_a_blend_scores_the_weighted_sum_of_its_models():
    state = vines_state((150, 170, 250, 270))
    nothing_yet = np.zeros(VINES.workspace_map.shape, dtype=bool)
    sees = CropScorer(VINES, square_predictor, 200)
    blind = CropScorer(VINES, lambda crops: torch.full(crops.rgb[:, 0].shape, 0.6), 200)  # everywhere, 0.6
    pushes = VINES.action_space.grid()[::50]
    alone = [PushScorer(VINES, model)(state, pushes, nothing_yet) for model in (sees, blind)]
    blended = PushScorer(VINES, BlendedScorer([sees, blind], [0.75, 0.25]))(state, pushes, nothing_yet)
    assert np.allclose(blended, 0.75 * alone[0] + 0.25 * alone[1]) and alone[0].any() and alone[1].any()
    with pytest.raises(ValueError, match="one crop size"):
        BlendedScorer([sees, CropScorer(VINES, square_predictor, 100)], [0.5, 0.5])


def test_an_ensemble_scores_its_members_mean_less_their_disagreement():
    state = vines_state((150, 170, 250, 270))
    nothing_yet = np.zeros(VINES.workspace_map.shape, dtype=bool)
    sees = CropScorer(VINES, square_predictor, 200)
    blind = CropScorer(VINES, lambda crops: torch.full(crops.rgb[:, 0].shape, 0.6), 200)
    pushes = VINES.action_space.grid()[::50]
    a, b = (PushScorer(VINES, model)(state, pushes, nothing_yet) for model in (sees, blind))
    agreed = PushScorer(VINES, EnsembleScorer([sees, sees], pessimism=1.0))(state, pushes, nothing_yet)
    assert np.allclose(agreed, a)  # members that agree: no discount
    mean = PushScorer(VINES, EnsembleScorer([sees, blind], pessimism=0.0))(state, pushes, nothing_yet)
    assert np.allclose(mean, (a + b) / 2)
    lower = PushScorer(VINES, EnsembleScorer([sees, blind], pessimism=1.0))(state, pushes, nothing_yet)
    expected = np.maximum((a + b) / 2 - np.abs(a - b) / np.sqrt(2), 0)  # sd of two values: |a - b| / sqrt 2
    assert np.allclose(lower, expected) and (lower < mean).any() and (a != b).any()
    with pytest.raises(ValueError, match="at least 2"):
        EnsembleScorer([sees])
    with pytest.raises(ValueError, match="one crop size"):
        EnsembleScorer([sees, CropScorer(VINES, square_predictor, 100)])


def maps_with_board(board_cols: slice) -> MapImages:
    rgb = np.zeros((*VINES.workspace_map.shape, 3), dtype=np.uint8)
    rgb[:, :] = (40, 120, 30)  # leaves
    rgb[:, board_cols] = (30, 60, 200)  # the blue board shows through
    return MapImages(rgb, np.zeros(VINES.workspace_map.shape, np.float32), np.ones(VINES.workspace_map.shape, bool))


def test_revealed_space_starts_visible_and_only_grows():
    space = RevealedSpace(VINES, "vines_all")
    assert not space.observe(maps_with_board(slice(0, 100))).any()
    start = space.revealed.copy()
    assert start[:, :100].all() and not start[:, 100:].any()
    new = space.observe(maps_with_board(slice(150, 200)))  # the first gap closed, a second one opened
    assert new[:, 150:200].all() and new.sum() == 400 * 50
    assert (space.revealed >= start).all() and space.revealed[:, :100].all()  # C_t never shrinks
    assert not space.observe(maps_with_board(slice(150, 200))).any()  # nothing new: nothing counted


def test_targeted_revealing_ignores_space_outside_the_target():
    target = np.zeros(VINES.workspace_map.shape, dtype=bool)
    target[:, 300:] = True
    space = RevealedSpace(VINES, "vines_all", target)
    space.observe(maps_with_board(slice(0, 10)))
    assert space.revealed[:, :300].all()  # everything outside the target counts as revealed already
    state = vines_state((150, 170, 150, 170))  # bright patch outside the target
    scorer = PushScorer(VINES, CropScorer(VINES, square_predictor, 200))
    assert exhaustive(lambda p: scorer(state, p, space.revealed), VINES.action_space).score == 0
    state = vines_state((150, 170, 320, 340))  # inside the target
    assert exhaustive(lambda p: scorer(state, p, space.revealed), VINES.action_space).score == 400


def baseline_pushes(setup) -> tuple[list, list]:
    """The tiling pushes and 200 random pushes of a plant, after checking both are feasible and that
    the tiling sequence is shuffled passes over the tiles."""
    space = setup.action_space
    tiles = setup.plant.tiling_pushes(setup)
    assert len(tiles) >= 8 and all(space.is_feasible(p) for p in tiles)
    sequence = tiling_sequence(setup, np.random.default_rng(0))
    cycle = [next(sequence) for _ in range(2 * len(tiles))]
    assert sorted(map(tuple, (p.to_array() for p in cycle[: len(tiles)]))) == sorted(
        map(tuple, (p.to_array() for p in tiles))
    )  # each cycle is one shuffled pass over the tiles
    rng = np.random.default_rng(0)
    randoms = [setup.plant.random_push(setup, rng) for _ in range(200)]
    assert all(space.is_feasible(p) for p in randoms)
    return tiles, randoms


def test_the_vines_baselines_push_horizontally():
    tiles, randoms = baseline_pushes(VINES)
    assert {round(p.theta, 6) for p in tiles + randoms} == {0.0, round(np.pi, 6)}


def test_the_dracaena_baselines_push_tangentially_at_the_lowest_level():
    tiles, randoms = baseline_pushes(DRACAENA)
    for p in tiles + randoms:  # tangential: perpendicular to the radius
        assert abs(np.cos(p.theta - np.arctan2(p.y, p.x))) < 1e-6
    assert all(p.length >= 0.1 - 1e-9 for p in tiles)
    assert {p.z for p in tiles} == {min(DRACAENA.action_space.z_levels)}


def pixel(wmap, x, y) -> tuple[int, int]:
    return tuple(int(round(float(v))) for v in wmap.pixel_of(x, y))


def test_the_hanging_spaghetti_model_clears_above_and_below_the_push():
    from ppg_lerobot.actions import Push

    wmap = VINES.workspace_map
    mask = VINES.plant.spaghetti_mask(VINES, Push(0.0, 0.0, 0.012, 0.0, 0.1))  # 10 cm to the right from the centre
    assert mask[pixel(wmap, 0.05, -0.1)]  # below the push, between start and end
    assert mask[pixel(wmap, -0.03, 0.25)]  # high above the (gripper-shifted) start: the triangle
    assert not mask[pixel(wmap, 0.09, 0.25)]  # high above the end: the vines there stay
    assert not mask[pixel(wmap, 0.15, -0.1)]  # beyond the end


def test_the_radial_model_fills_a_sector_and_ppg_uses_it_like_srpnet():
    from ppg_lerobot.actions import Push

    tangential = Push(0.2, 0.0, 0.225, np.pi / 2, 0.15)
    mask = DRACAENA.plant.spaghetti_mask(DRACAENA, tangential)
    wmap = DRACAENA.workspace_map
    assert mask[pixel(wmap, 0.25, 0.1)] and not mask[pixel(wmap, -0.2, 0.0)]  # the swept sector only
    radial = Push(0.2, 0.0, 0.225, 0.0, 0.15)  # along the radius: no angle swept, nothing revealed
    assert not DRACAENA.plant.spaghetti_mask(DRACAENA, radial).any()
    model = SpaghettiPredictor(DRACAENA, crop_size=200)
    state = MapState(torch.zeros(3, *wmap.shape), torch.zeros(1, *wmap.shape), torch.ones(wmap.shape, dtype=torch.bool))
    scorer = PushScorer(DRACAENA, CropScorer(DRACAENA, model, 200))
    nothing = np.zeros(wmap.shape, dtype=bool)
    scores = scorer(state, np.stack([tangential.to_array(), radial.to_array()]), nothing)
    assert scores[0] > 1000 and scores[1] == 0


def random_policy_and_state(setup, dtype: str, **overrides):
    """A small SRPNet with random weights (in ``dtype``) and a random observation of ``setup``'s map."""
    policy = tiny_policy(setup, precision=dtype, **overrides)
    rows, cols = setup.workspace_map.shape
    generator = torch.Generator().manual_seed(1)
    state = MapState(
        torch.rand(3, rows, cols, generator=generator),
        0.3 * torch.rand(1, rows, cols, generator=generator),
        torch.rand(rows, cols, generator=generator) > 0.1,
    )
    # a random network's margins hardly vary: spread them, and centre them on the threshold 0.5, so that
    # a good share of pixels lies on either side and near it
    pushes = torch.from_numpy(setup.action_space.grid()[::97].copy()).float()
    with torch.no_grad():
        policy.model.net.head.weight.mul_(200.0)
        margins = policy.model(crops_of(setup, state, pushes)).float()
        policy.model.net.head.bias[1] -= float((margins[:, 1] - margins[:, 0]).median())
    return policy, state


def crops_of(setup, state, pushes):
    from ppg_lerobot.scorers import crops_of_planes

    return crops_of_planes(setup.workspace_map, state.planes(), pushes, 200)


def some_pushes_and_c_t(setup):
    """About 150 grid pushes, and a C_t that covers the left three quarters of the map."""
    pushes = setup.action_space.grid()[:: max(1, len(setup.action_space.grid()) // 150)]
    revealed = np.zeros(setup.workspace_map.shape, dtype=bool)
    revealed[:, : setup.workspace_map.shape[1] * 3 // 4] = True
    return pushes, revealed


@pytest.mark.parametrize("use_action", [True, False], ids=["full", "no_action"])
@pytest.mark.parametrize("setup", [VINES, DRACAENA], ids=lambda s: s.name)
def test_the_fast_planning_path_scores_as_one_forward_pass_per_push(setup, use_action):
    policy, state = random_policy_and_state(setup, "float32", use_action=use_action)
    pushes, revealed = some_pushes_and_c_t(setup)
    naive_model = CropScorer(setup, policy.predict_revealed, 200, threshold=0.5)
    naive = PushScorer(setup, naive_model)(state, pushes, revealed)
    fast = PushScorer(setup, NetworkScorer(setup, policy.model, 0.5, torch.float32, batch_size=16))
    scores = fast(state, pushes, revealed)
    assert naive.sum() > 0 and (naive == 0).any()  # some crops lie wholly in C_t
    # the same decisions, up to float rounding of pixels at the threshold itself
    assert np.abs(scores - naive).max() <= 2 and (scores == naive).mean() > 0.9


@pytest.mark.parametrize("setup", [VINES, DRACAENA], ids=lambda s: s.name)
def test_expected_area_scoring_sums_the_probabilities_of_one_forward_pass(setup):
    policy, state = random_policy_and_state(setup, "float32")
    pushes, revealed = some_pushes_and_c_t(setup)
    naive = PushScorer(setup, CropScorer(setup, policy.predict_revealed, 200, scoring="expected"))(
        state, pushes, revealed
    )
    counted = PushScorer(setup, CropScorer(setup, policy.predict_revealed, 200))(state, pushes, revealed)
    for dtype, tolerance in ((torch.float32, 1e-3), (torch.bfloat16, BF16_MEAN_TOLERANCE))[: 2 if BF16_HERE else 1]:
        model = NetworkScorer(setup, policy.model, 0.5, dtype, scoring="expected")
        scores = PushScorer(setup, model)(state, pushes, revealed)
        assert np.abs(scores - naive).max() <= tolerance * 200 * 200, (dtype, np.abs(scores - naive).max())
    assert naive.sum() > 0 and not np.array_equal(naive, counted)  # a sum of probabilities, not a count
    assert np.all(naive >= 0.5 * counted - 1e-3)  # every counted pixel brings at least 0.5
    assert np.all(naive[counted == 0] < naive.max())


def test_an_unknown_scoring_is_named():
    with pytest.raises(ValueError, match="Unknown scoring 'mean'; choose one of"):
        CropScorer(VINES, lambda crops: None, 200, scoring="mean")


BF16_HERE = bf16_is_fast("cpu")  # torch runs bfloat16 convolutions on this CPU (AVX-512 BW/VL/DQ or AVX-NE-CONVERT)
needs_bf16 = pytest.mark.skipif(not BF16_HERE, reason="this CPU has no bfloat16 convolutions")
# the planning steps that run everywhere: in bfloat16 where the CPU can, else float32
FAST_DTYPE = "bfloat16" if BF16_HERE else "float32"


def test_planning_in_bfloat16_where_the_cpu_cannot_is_refused_with_the_fix():
    policy, state = random_policy_and_state(VINES, "float32")
    model = NetworkScorer(VINES, policy.model, 0.5, torch.bfloat16)
    if BF16_HERE:
        assert model.prepare(state).decoder is not None
    else:
        with pytest.raises(ValueError, match=r"plan in float32 \(--policy.precision=float32, or auto\)"):
            model.prepare(state)


# bfloat16 keeps 8 bits of mantissa: pixels near the threshold flip. Stated tolerance: the scores differ by
# at most 0.5 % of the crop on average and 2 % at worst (measured: 0.01-0.13 % and 0.1-0.4 %), and the
# push bf16 picks scores within 2 % of the fp32 best, by fp32.
BF16_MEAN_TOLERANCE, BF16_MAX_TOLERANCE, BF16_BEST_TOLERANCE = 0.005, 0.02, 0.02


@needs_bf16
@pytest.mark.parametrize("setup", [VINES, DRACAENA], ids=lambda s: s.name)
def test_the_bfloat16_planning_path_agrees_with_float32(setup):
    policy, state = random_policy_and_state(setup, "bfloat16")
    pushes, revealed = some_pushes_and_c_t(setup)
    exact = PushScorer(setup, NetworkScorer(setup, policy.model, 0.5, torch.float32))(state, pushes, revealed)
    fast = PushScorer(setup, NetworkScorer(setup, policy.model, 0.5, torch.bfloat16))(state, pushes, revealed)
    crop_pixels = 200 * 200
    assert exact.max() > 0.05 * crop_pixels  # enough predicted to compare
    difference = np.abs(fast - exact) / crop_pixels
    assert difference.mean() <= BF16_MEAN_TOLERANCE and difference.max() <= BF16_MAX_TOLERANCE, difference.max()
    assert exact[np.argmax(fast)] >= (1 - BF16_BEST_TOLERANCE) * exact.max()  # bf16's pick is as good, by fp32


def test_planning_reuses_its_decoder_until_the_weights_change():
    policy, state = random_policy_and_state(VINES, FAST_DTYPE)
    model = NetworkScorer(VINES, policy.model, 0.5, getattr(torch, FAST_DTYPE))
    first = model.prepare(state).decoder
    assert model.prepare(state).decoder is first
    with torch.no_grad():
        policy.model.net.head.bias.add_(1.0)  # an optimizer step, in effect
    assert model.prepare(state).decoder is not first


def test_crops_encoded_earlier_in_a_planning_step_score_as_fresh_ones():
    policy, state = random_policy_and_state(VINES, FAST_DTYPE)
    pushes, revealed = some_pushes_and_c_t(VINES)
    model = NetworkScorer(VINES, policy.model, 0.5, getattr(torch, FAST_DTYPE))
    fresh = PushScorer(VINES, model)(state, pushes, revealed)
    elsewhere = VINES.action_space.grid()[5::97]  # other starts
    # a third of the starts kept, then reused; the bank overflowing and starting again; a call beyond it
    for capacity, first in ((512, pushes[::3]), (160, elsewhere), (60, pushes[::3])):
        scorer = PushScorer(VINES, model)
        prepared = model.prepare(state)
        scorer._prepared = (state, PreparedMap(prepared.planning_map, prepared.decoder, capacity))
        scorer(state, first, revealed)  # as a first CEM iteration
        assert np.array_equal(scorer(state, pushes, revealed), fresh)


def decoder_level(dtype, batch=6, channels=8, phase=13, size=25, crops=3, seed=0):
    """Random inputs of one decoder level in ``dtype``, as the planner hands the fused passes them."""
    g = torch.Generator().manual_seed(seed)

    def tensor(*shape):
        return torch.randn(*shape, generator=g).to(dtype).contiguous(memory_format=torch.channels_last)

    y = tensor(batch, 4 * channels, phase, phase)
    crop_maps, bias_map = tensor(crops, channels, size, size), tensor(1, channels, size, size)
    crop_of = torch.randint(0, crops, (batch,), generator=g)
    return y, crop_maps, crop_of, bias_map


# (dtype, add_relu's tolerance: one rounding of the sum, count's relative tolerance). bfloat16 needs no
# bfloat16 hardware: the kernels work on its bit patterns, so both run on every CPU.
FUSED = {torch.bfloat16: (2**-7, 0.01), torch.float32: (1e-6, 1e-3)}


@pytest.mark.parametrize("dtype", list(FUSED), ids=str)
def test_the_fused_passes_match_their_torch_reference_on_any_cpu(dtype):
    from ppg_lerobot import planning_kernels, planning_net

    add_tolerance, count_tolerance = FUSED[dtype]
    y, crop_maps, crop_of, bias_map = decoder_level(dtype)
    fused = planning_kernels.add_relu(y, crop_maps, crop_of, bias_map, 25)
    assert fused.dtype == dtype
    reference = planning_net._add_relu(y.float(), crop_maps.float(), crop_of, bias_map.float(), 25)
    assert fused.shape == reference.shape and (fused >= 0).all()
    assert torch.allclose(fused.float(), reference, rtol=add_tolerance, atol=add_tolerance)

    g = torch.Generator().manual_seed(1)
    head, head_bias = torch.randn(8, generator=g), 0.1
    counted = torch.rand(6, 50, 50, generator=g) < 0.7
    args = (crop_maps.float(), crop_of, bias_map.float(), head, head_bias, counted)
    for scoring_margin in (0.0, None):  # count at probability 0.5, and expected pixels
        fused = planning_kernels.count_revealed(
            y, crop_maps, crop_of, bias_map, head, head_bias, counted, scoring_margin
        )
        reference = planning_net._count(y.float(), *args, scoring_margin)
        assert fused.shape == (6,) and (fused > 0).all()
        # float32 arithmetic inside, summed in another order: pixels at the threshold may flip
        assert torch.allclose(fused, reference, rtol=count_tolerance, atol=count_tolerance * 50 * 50), (
            fused,
            reference,
        )


@pytest.mark.slow
def test_the_device_check_plans_and_trains_without_lerobot_mujoco_or_open3d(tmp_path):
    """scripts/device_check.py, issue 28's CUDA check, runs where only torch and the small libraries are:
    on this CPU it plans and trains the fast vines SRPNet, and imports nothing the device machines lack."""
    out = tmp_path / "check.json"
    probe = (
        "import runpy, sys; sys.argv = sys.argv[1:]; "
        "code = 0\ntry:\n    runpy.run_path(sys.argv[0], run_name='__main__')\nexcept SystemExit as end:\n    code = end.code\n"
        "missing = [m for m in ('lerobot', 'mujoco', 'open3d') if m in sys.modules]\n"
        "assert not missing, missing\nsys.exit(code)"
    )
    script = PROJECT / "scripts" / "device_check.py"
    args = ["--devices", "cpu", "--repeats", "1", "--train-steps", "1", "--out", str(out)]
    result = subprocess.run(
        [sys.executable, "-c", probe, str(script), *args], capture_output=True, text=True, timeout=600
    )
    assert result.returncode == 0, result.stderr[-3000:]
    rows = json.loads(out.read_text())["rows"]
    assert [(r["device"], r["dtype"], r["what"]) for r in rows[:3]] == [
        ("cpu", "float32", "cem"),
        ("cpu", "float32", "exhaustive"),
        ("cpu", "float32", "train step, batch 32"),
    ]
    assert rows[1]["scored"] == len(VINES.action_space.grid()) and all(r["seconds"] > 0 for r in rows)
    assert VINES.action_space.is_feasible(Push.from_array(np.array(rows[0]["push"])))
    assert "| cpu | float32 | cem |" in result.stdout
