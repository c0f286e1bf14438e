"""Learning during a trial: SRPNet fine-tuned on the trial's own pushes, labelled as ppg-label labels them."""

import dataclasses

import numpy as np
import pytest
import torch
from conftest import SMALL_DRACAENA, SMALL_VINES, tiny_policy

from ppg_lerobot.labels import reveal
from ppg_lerobot.model import crop_at_pushes
from ppg_lerobot.online_learning import OnlineLearning, TrialLearner
from ppg_lerobot.revealed_space import RevealedSpace
from ppg_lerobot.scorers import MapState, PushScorer
from ppg_lerobot.sim import PlantSim, SimConfig

# the Dracaena's labels need its full camera: at 128 x 128 its pushes reveal nothing
SCENES = {
    "vines": SMALL_VINES,
    "dracaena": dataclasses.replace(SimConfig(plant="dracaena", seed=3), sensor=SMALL_DRACAENA.sensor),
}


def a_revealing_push(sim):
    """The first of the plant's tiling pushes that reveals something on this scene, with the maps around it."""
    for push in sim.setup.plant.tiling_pushes(sim.setup):
        before = sim.observe().maps
        sim.push(push)
        after = sim.observe().maps
        if reveal(sim.setup.label_rule, before, after, sim.setup.workspace_map).revealed.any():
            return before, push.to_array(), after
    raise AssertionError("no tiling push revealed anything")


def weights(model) -> dict:
    return {k: v.clone() for k, v in model.state_dict().items()}


@pytest.fixture(params=sorted(SCENES))
def sim(request):
    sim = PlantSim(SCENES[request.param])
    yield sim
    sim.close()


def test_a_trial_fine_tunes_on_its_labelled_pushes_and_reset_restores_the_weights(sim):
    policy = tiny_policy(
        sim.setup, precision="float32", online_steps=4, online_lr=1e-2, cem_samples=30, scoring="expected"
    )
    chooser, learner = policy.chooser, policy.chooser.learner
    assert isinstance(learner, TrialLearner) and "learning online (4 steps a push at lr 0.01)" in chooser.name
    trained = weights(policy.model)
    before, push, after = a_revealing_push(sim)

    with torch.inference_mode():  # as lerobot-eval and ppg-benchmark plan
        chooser.reset(np.random.default_rng(0))
        learner.pushed(before, push)
        revealed = RevealedSpace(sim.setup, sim.setup.label_rule)
        revealed.observe(before)
        revealed.observe(after)
        state = MapState.from_maps(after, policy.config.model_inputs.height_scaling.median_blur)
        pushes = sim.setup.action_space.grid()[::50]
        scorer = PushScorer(sim.setup, policy.reveal_model())
        before_learning = scorer(state, pushes, revealed.revealed)
        learner.observe(after)
        after_learning = PushScorer(sim.setup, policy.reveal_model())(state, pushes, revealed.revealed)

    # the sample is the push's crop, labelled by the plant's rule as ppg-label labels a recording
    (sample,) = learner.samples
    label = reveal(sim.setup.label_rule, before, after, sim.setup.workspace_map)
    crop = crop_at_pushes(
        sim.setup.workspace_map, torch.from_numpy(label.revealed)[None, None].float(), sample.actions, 200
    )
    assert torch.equal(sample.revealed, crop[:, 0] > 0.5) and sample.revealed.any()
    assert (sample.height_drop is not None) == policy.model.height_head
    # it learned: the loss on the trial's push fell, the weights moved, and the planner scores with them
    assert len(learner.last_losses) == 4 and learner.last_losses[-1] < learner.last_losses[0]
    assert any(not torch.equal(trained[k], v) for k, v in policy.model.state_dict().items())
    assert not np.array_equal(before_learning, after_learning)
    # the next trial starts from the checkpoint's weights, bitwise
    with torch.inference_mode():
        chooser.reset(np.random.default_rng(1))
    assert all(torch.equal(trained[k], v) for k, v in policy.model.state_dict().items())
    assert not learner.samples
    np.testing.assert_array_equal(
        PushScorer(sim.setup, policy.reveal_model())(state, pushes, revealed.revealed), before_learning
    )


def test_bad_online_learning_settings_are_named():
    with pytest.raises(ValueError, match="0 \\(off\\) or more"):
        OnlineLearning(steps=-1)
    with pytest.raises(ValueError, match="learning rate must be positive"):
        OnlineLearning(steps=1, lr=0.0)
    from lerobot_policy_srpnet import SRPNetConfig

    with pytest.raises(ValueError, match="learning rate must be positive"):
        SRPNetConfig(online_steps=2, online_lr=-1e-3)
    assert not SRPNetConfig().online_learning.enabled  # off by default: the paper's planner
