"""Fine-tuning SRPNet during a trial on the trial's own pushes. After every push the robot has a labelled
sample, exactly as ``ppg-label`` would make it: the observation before, the push, and what the label
rule says it revealed in the observation after. ``TrialLearner`` takes a few gradient steps on all of the
trial's samples so far before the next push is planned, so the network's errors on this plant (foliage
that swings back, over-predictions the argmax keeps finding) shrink as the trial goes on. ``reset`` puts
the weights back for the next trial.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
import torch

from .geometry import MapImages
from .labels import reveal
from .model import Crops, RevealPredictor, crops_of_one_map
from .plants import PlantSetup
from .scorers import MapState, crops_of_planes


@dataclass(frozen=True)
class OnlineLearning:
    """``steps`` Adam steps at ``lr`` on the trial's labelled pushes after each push (0: off, the paper's
    planner). Batch norm keeps its trained statistics: a trial's few crops would be a poor estimate."""

    steps: int = 0
    lr: float = 1e-4

    def __post_init__(self):
        if self.steps < 0:
            raise ValueError(f"online learning steps must be 0 (off) or more, got {self.steps}")
        if not self.lr > 0:
            raise ValueError(f"the online learning rate must be positive, got {self.lr}")

    @property
    def enabled(self) -> bool:
        return self.steps > 0


@dataclass(frozen=True)
class LossSettings:
    """The training loss's settings (SRPNetConfig's), so that a trial fine-tunes on what training fit."""

    huber_delta: float = 0.1
    height_weight: float = 1.0


class TrialLearner:
    """Fine-tunes ``predictor`` in place on one trial's pushes: ``pushed`` after the planner picks a push,
    ``observe`` with the observation after it (labels that push, then trains), ``reset`` between trials."""

    def __init__(
        self,
        predictor: RevealPredictor,
        setup: PlantSetup,
        rule: str,
        settings: OnlineLearning,
        median_blur: int = 0,
        loss: LossSettings | None = None,
    ):
        if not settings.enabled:
            raise ValueError("A TrialLearner needs OnlineLearning.steps > 0")
        self.predictor, self.setup, self.rule, self.settings = predictor, setup, rule, settings
        self.median_blur, self.loss = median_blur, loss or LossSettings()
        self._initial: dict | None = None  # the weights before this trial's first step
        self.reset()

    def reset(self) -> None:
        """The weights the trial started with back, and no samples: a new trial. (The weights are kept at
        the trial's first step, not here: a policy builds its planner before its checkpoint is loaded.)"""
        if self._initial is not None:
            with torch.inference_mode(False), torch.no_grad():
                self.predictor.load_state_dict(self._initial)
        self._initial = None
        self.samples: list[Crops] = []
        self._pending: tuple[MapImages, np.ndarray] | None = None
        self.optimizer = torch.optim.Adam(self.predictor.parameters(), lr=self.settings.lr)  # fresh moments
        self.last_losses: list[float] = []

    def pushed(self, before: MapImages, push: np.ndarray) -> None:
        self._pending = (before, np.asarray(push, dtype=np.float64).copy())

    def observe(self, after: MapImages) -> None:
        """Label the last push by ``after`` and train on every push of the trial so far."""
        if self._pending is None:
            return
        before, push = self._pending
        self._pending = None
        # planners run under inference mode (lerobot-eval's), whose tensors autograd cannot save
        with torch.inference_mode(False), torch.enable_grad():
            self.samples.append(self.labelled_crop(before, after, push))
            self._train()

    def labelled_crop(self, before: MapImages, after: MapImages, push: np.ndarray) -> Crops:
        """The push's crop with its label, as training crops it (``batch_inputs.crops_from_batch``)."""
        wmap, size = self.setup.workspace_map, self.predictor.inputs.crop_size
        actions = torch.as_tensor(push, dtype=torch.float32)[None]
        crops = crops_of_planes(wmap, MapState.from_maps(before, self.median_blur).planes(), actions, size)
        label = reveal(self.rule, before, after, wmap)
        planes = [label.revealed, label.valid]
        if self.predictor.height_head:
            planes.append(label.height_drop)
        cut = crops_of_one_map(wmap, torch.from_numpy(np.stack(planes).astype(np.float32)), actions, size)
        return crops.labelled(cut[:, 0] > 0.5, cut[:, 1] > 0.5, cut[:, 2] if self.predictor.height_head else None)

    def _train(self) -> None:
        if self._initial is None:
            self._initial = copy.deepcopy(self.predictor.state_dict())
        batch = Crops.concatenate(self.samples)
        was_training = self.predictor.training
        self.predictor.eval()  # batch norm's trained statistics; gradients flow all the same
        self.last_losses = []
        for _ in range(self.settings.steps):
            self.optimizer.zero_grad(set_to_none=True)
            losses = self.predictor.loss(self.predictor(batch), batch, self.loss.huber_delta, self.loss.height_weight)
            losses["loss"].backward()
            self.optimizer.step()
            self.last_losses.append(losses["loss"].item())
        self.predictor.train(was_training)
