"""Push scorers: how many pixels a reveal model predicts a push reveals outside C_t, for many pushes on one
observation. ``PushScorer`` counts the countable pixels of each push's crop (in the region of interest,
with depth, not yet in C_t) that a ``RevealScorer`` predicts revealed: SRPNet through the planning decoder
(``NetworkScorer``), any crop predictor run naively (``CropScorer``: the hand-crafted models), or a blend.
A push's score is the number predicted revealed (probability >= threshold: the paper's ``count``) or the
sum of its probabilities (``expected``: the expected new area).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import cv2
import numpy as np
import torch

from .geometry import MapImages
from .model import Crops, RevealPredictor, crop_origin, crops_of_one_map, median_blur
from .planning_net import PlanningDecoder, score_margins
from .plants import PlantSetup
from .precision import bf16_is_fast


@dataclass
class MapState:
    """One observation's workspace maps as tensors: rgb (3, H, W) in [0, 1], height (1, H, W) metres,
    depth_valid (H, W)."""

    rgb: torch.Tensor
    height: torch.Tensor
    depth_valid: torch.Tensor

    @classmethod
    def from_maps(cls, maps: MapImages, median_blur_kernel: int = 0) -> MapState:
        """From numpy workspace maps; ``median_blur_kernel`` blurs the heights as a model's inputs expect."""
        height = median_blur(
            torch.from_numpy(np.where(maps.valid, maps.height, 0.0)).float()[None, None], median_blur_kernel
        )
        rgb = torch.from_numpy(np.ascontiguousarray(maps.rgb)).permute(2, 0, 1).float() / 255
        return cls(rgb, height[0], torch.from_numpy(np.asarray(maps.valid, dtype=bool)))

    def planes(self) -> torch.Tensor:
        """rgb, height and depth_valid as one (5, H, W) tensor, which ``crops_of_planes`` cuts."""
        return torch.cat([self.rgb, self.height, self.depth_valid[None].float()])


def crops_of_planes(wmap, planes: torch.Tensor, actions: torch.Tensor, size: int) -> Crops:
    """The crops a crop-based model takes, cut from ``MapState.planes`` at each push's start."""
    cut = crops_of_one_map(wmap, planes, actions, size)
    return Crops(cut[:, :3], cut[:, 3:4], cut[:, 4] > 0.5, actions)


SCORINGS = ("count", "expected")  # a push's score: predicted revealed pixels, or their summed probabilities


def check_scoring(scoring: str) -> None:
    if scoring not in SCORINGS:
        raise ValueError(f"Unknown scoring {scoring!r}; choose one of {list(SCORINGS)}")


def scoring_margin(threshold: float, scoring: str) -> float | None:
    """The logit margin a pixel must reach to count, or None to sum probabilities (``expected``)."""
    check_scoring(scoring)
    if not 0.0 < threshold < 1.0:
        raise ValueError(f"The reveal threshold must lie in (0, 1), got {threshold}")
    return math.log(threshold / (1.0 - threshold)) if scoring == "count" else None


class RevealScorer(Protocol):
    """What the planner asks of a model: prepare one observation, then score, for each push, the pixels of
    its ``counted`` (B, S, S) crop (S = ``crop_size``, centred at the push start, as ``crop_at_pushes`` cuts
    them) where it is predicted to reveal space: (B,) float32 counts or expected counts."""

    crop_size: int

    def prepare(self, state: MapState) -> object: ...

    def count(self, prepared: object, actions: torch.Tensor, counted: torch.Tensor) -> torch.Tensor: ...


def in_batches(count: Callable[[slice], torch.Tensor], n: int, batch_size: int) -> torch.Tensor:
    """``count`` over consecutive slices of n pushes, joined."""
    return torch.cat([count(slice(i, i + batch_size)) for i in range(0, n, batch_size)])


class CropScorer:
    """A model that predicts from cut crops (``predict(Crops) -> (B, S, S)`` probabilities), thresholded:
    the hand-crafted models, and SRPNet run the naive way (one full forward pass per push)."""

    def __init__(
        self,
        setup: PlantSetup,
        predict: Callable[[Crops], torch.Tensor],
        crop_size: int,
        threshold: float = 0.5,
        batch_size: int = 32,
        scoring: str = "count",
    ):
        self.setup, self.predict, self.crop_size, self.threshold = setup, predict, crop_size, threshold
        self.batch_size, self.margin = batch_size, scoring_margin(threshold, scoring)

    def prepare(self, state: MapState) -> torch.Tensor:
        return state.planes()

    def count(self, maps: torch.Tensor, actions: torch.Tensor, counted: torch.Tensor) -> torch.Tensor:
        def batch(part: slice) -> torch.Tensor:
            predicted = self.predict(crops_of_planes(self.setup.workspace_map, maps, actions[part], self.crop_size))
            if self.margin is None:
                return (predicted.float() * counted[part]).sum((1, 2))
            return ((predicted >= self.threshold) & counted[part]).sum((1, 2), dtype=torch.int32).float()

        return in_batches(batch, len(actions), self.batch_size)


class NetworkScorer:
    """SRPNet for planning, in ``dtype`` (float32 or bfloat16): the input channels are prepared once per
    map, each distinct crop is encoded once, and the rest runs through ``PlanningDecoder`` (composed
    kernels, per-crop halves, fused per-push passes), thresholded on the logit margin. In float32 the
    scores equal ``CropScorer`` over ``RevealPredictor.forward`` up to float rounding (tested)."""

    def __init__(
        self,
        setup: PlantSetup,
        predictor: RevealPredictor,
        threshold: float = 0.5,
        dtype: torch.dtype = torch.float32,
        batch_size: int = 32,
        scoring: str = "count",
    ):
        self.setup, self.predictor, self.dtype, self.batch_size = setup, predictor, dtype, batch_size
        self.margin = scoring_margin(threshold, scoring)
        self._decoder: PlanningDecoder | None = None
        self._weights: tuple | None = None  # the weights' versions the decoder was built from

    @property
    def crop_size(self) -> int:
        return self.predictor.inputs.crop_size

    def prepare(self, state: MapState) -> PreparedMap:
        """The planning map, and the decoder of the weights as they are now."""
        if self.predictor.training:
            raise RuntimeError("Planning folds batch norm's running statistics: call .eval() first")
        device = next(self.predictor.parameters()).device
        planning_map = self.predictor.planning_map(
            state.rgb.to(device), state.height.to(device), state.depth_valid.to(device)
        )
        return PreparedMap(planning_map, self.decoder(device))

    def decoder(self, device: torch.device) -> PlanningDecoder:
        """The planning decoder, rebuilt only when a weight changed (every in-place update bumps its version)."""
        weights = (device, *(t._version for t in self.predictor.net.state_dict(keep_vars=True).values()))
        if self._weights != weights:
            if self.dtype == torch.bfloat16 and not bf16_is_fast(device):
                raise ValueError(
                    f"Planning in bfloat16 needs bfloat16 convolutions, which {device} lacks (a CPU needs AVX-512 "
                    "BW/VL/DQ or AVX-NE-CONVERT): plan in float32 (--policy.precision=float32, or auto)"
                )
            self._decoder, self._weights = PlanningDecoder(self.predictor.net, self.dtype, device), weights
        return self._decoder

    def count(self, prepared: PreparedMap, actions: torch.Tensor, counted: torch.Tensor):
        planning_map, decoder = prepared.planning_map, prepared.decoder
        encoded = self.predictor.encode_action(actions) if self.predictor.inputs.use_action else None
        if self.predictor.image_blind:
            # every crop is the same constant image: one encoding, and one prediction per distinct push
            images = self.predictor.images_at(self.setup.workspace_map, planning_map, actions[:1, :2])
            crop_maps = decoder.crop_maps(decoder.encode(images))
            if encoded is None:
                codes, push_of = None, torch.zeros(len(actions), dtype=torch.long)
            else:
                codes, push_of = torch.unique(encoded, dim=0, return_inverse=True)
            n_codes = 1 if codes is None else len(codes)
            margins = decoder.logit_margins(crop_maps, torch.zeros(n_codes, dtype=torch.long), codes)
            margins = self.predictor._at_crop_size(margins)[:, 0]
            return score_margins(margins[push_of], counted.to(margins.device), self.margin).cpu()
        # the distinct crops of the call not encoded earlier in this step are encoded in one batch; the
        # pushes then go in batches of batch_size, grouped by the encoding that holds their crops
        starts, start_of = torch.unique(actions[:, :2], dim=0, return_inverse=True)
        located = prepared.crop_maps(starts, lambda new: self._encode(planning_map, decoder, new))
        segment_of, crop_of = located.segment_of[start_of], located.row_of[start_of]
        scores = torch.empty(len(actions))
        for segment, crop_maps in enumerate(located.segments):
            members = (segment_of == segment).nonzero()[:, 0]
            if not len(members):
                continue

            def batch(part: slice, members=members, crop_maps=crop_maps) -> torch.Tensor:
                pushes = members[part]
                codes = encoded[pushes] if encoded is not None else None
                return decoder.count(crop_maps, crop_of[pushes], codes, counted[pushes], self.margin)

            scores[members] = in_batches(batch, len(members), self.batch_size).cpu()
        return scores

    def _encode(self, planning_map: torch.Tensor, decoder: PlanningDecoder, starts: torch.Tensor) -> list[torch.Tensor]:
        images = self.predictor.images_at(self.setup.workspace_map, planning_map, starts)
        return decoder.crop_maps(decoder.encode(images))


def common_crop_size(models: list[RevealScorer], what: str) -> int:
    """The one crop size that models scoring the same crops share."""
    sizes = {model.crop_size for model in models}
    if len(sizes) != 1:
        raise ValueError(f"{what} models of one crop size; got sizes {sorted(sizes)}")
    return sizes.pop()


class BlendedScorer:
    """The weighted sum of several models' scores over the same crops, e.g. SRPNet shrunk toward its
    image-blind model: the argmax over hundreds of pushes finds one model's over-predictions (the
    optimizer's curse), which a second model with other errors tempers."""

    def __init__(self, models: list[RevealScorer], weights: list[float]):
        if len(weights) != len(models):
            raise ValueError(f"Blend models with one weight each; got {len(models)} models and weights {weights}")
        if min(weights) < 0 or sum(weights) <= 0:
            raise ValueError(f"Blend weights must be non-negative, not all 0; got {weights}")
        self.models, self.weights, self.crop_size = models, weights, common_crop_size(models, "Blend")

    def prepare(self, state: MapState) -> list:
        return [model.prepare(state) for model in self.models]

    def count(self, prepared: list, actions: torch.Tensor, counted: torch.Tensor) -> torch.Tensor:
        parts = zip(self.models, prepared, self.weights, strict=True)
        return sum(weight * model.count(p, actions, counted) for model, p, weight in parts if weight)


class EnsembleScorer:
    """Pessimism against the optimizer's curse: the members' mean score minus ``pessimism`` standard
    deviations of their scores (at least 0). Members trained apart (other seeds, other resamples) agree
    where the data taught them and disagree where one over-predicts, and the argmax over hundreds of
    pushes seeks exactly those; a lower bound stops it winning by one member's error."""

    def __init__(self, models: list[RevealScorer], pessimism: float = 1.0):
        if len(models) < 2:
            raise ValueError(f"An ensemble needs at least 2 members to disagree, got {len(models)}")
        if not pessimism >= 0:
            raise ValueError(f"pessimism must be 0 or more (0: the members' mean), got {pessimism}")
        self.models, self.pessimism, self.crop_size = models, pessimism, common_crop_size(models, "Ensemble")

    def prepare(self, state: MapState) -> list:
        return [model.prepare(state) for model in self.models]

    def count(self, prepared: list, actions: torch.Tensor, counted: torch.Tensor) -> torch.Tensor:
        scores = torch.stack(
            [m.count(p, actions, counted).double() for m, p in zip(self.models, prepared, strict=True)]
        )
        lower = scores.mean(dim=0) - self.pessimism * scores.std(dim=0, correction=1)
        return lower.clamp(min=0.0)


@dataclass
class LocatedCrops:
    """Where the crop maps of some push starts are: ``segments[k]`` holds one encoding's per-level maps
    (n_k, C, H, W), and start i is row ``row_of[i]`` of segment ``segment_of[i]``."""

    segments: list[list[torch.Tensor]]
    segment_of: torch.Tensor
    row_of: torch.Tensor


@dataclass
class PreparedMap:
    """One observation prepared for ``NetworkScorer``: its planning map, the decoder, and the crop maps of
    the push starts encoded so far in this planning step (CEM's iterations come back to the same starts),
    each encoding kept as it came (copying them into one bank cost 5 % of a step). It keeps ``capacity``
    crops (about 0.5 MB each for the project's networks); when a call would overflow it, it starts again
    empty."""

    planning_map: torch.Tensor
    decoder: PlanningDecoder
    capacity: int = 512
    _where: dict = field(default_factory=dict)  # start -> (segment, row)
    _segments: list = field(default_factory=list)

    def crop_maps(self, starts: torch.Tensor, encode: Callable[[torch.Tensor], list[torch.Tensor]]) -> LocatedCrops:
        """The crop maps of ``starts`` (N, 2), encoding those not kept yet."""
        if len(starts) > self.capacity:  # more than it keeps: this call's own maps, not kept
            return LocatedCrops([encode(starts)], torch.zeros(len(starts), dtype=torch.long), torch.arange(len(starts)))
        keys = [row.tobytes() for row in starts.numpy()]
        fresh = [i for i, key in enumerate(keys) if key not in self._where]
        if len(self._where) + len(fresh) > self.capacity:
            self._where.clear()
            self._segments.clear()
            fresh = list(range(len(keys)))
        if fresh:
            self._where.update((keys[i], (len(self._segments), row)) for row, i in enumerate(fresh))
            self._segments.append(encode(starts[fresh]))
        where = torch.tensor([self._where[key] for key in keys], dtype=torch.long).reshape(-1, 2)
        return LocatedCrops(self._segments, where[:, 0], where[:, 1])


class PushScorer:
    """Scores pushes (N, 5) by the pixels ``model`` predicts revealed in their crops that are inside the
    region of interest, have depth, and are not yet in C_t. Pushes repeated on the grid are scored once,
    and a push whose crop holds no such pixel scores 0 without running the model. The model gets
    ``chunk`` pushes at a time (their counted masks: 256 x 200 x 200 bools are 10 MB)."""

    def __init__(self, setup: PlantSetup, model: RevealScorer, chunk: int = 256):
        self.setup, self.model, self.chunk = setup, model, chunk
        self._prepared: tuple[MapState, object] | None = None
        self.roi = torch.from_numpy(setup.roi_mask)

    @torch.no_grad()
    def __call__(self, state: MapState, pushes: np.ndarray, revealed_so_far: np.ndarray) -> np.ndarray:
        """(N,) predicted new revealed pixels of each push (expected ones, when the model sums probabilities)."""
        pushes = np.asarray(pushes, dtype=np.float64).reshape(-1, 5)
        unique, inverse = np.unique(pushes, axis=0, return_inverse=True)  # sorted: shared starts are adjacent
        countable = torch.from_numpy(~np.asarray(revealed_so_far, dtype=bool)) & self.roi & state.depth_valid
        if self._prepared is None or self._prepared[0] is not state:  # CEM scores one state several times
            self._prepared = (state, self.model.prepare(state))
        prepared = self._prepared[1]
        scores = np.zeros(len(unique), dtype=np.float64)
        active = np.flatnonzero(self._countable_pixels(countable, unique) > 0)
        for start in range(0, len(active), self.chunk):
            rows = active[start : start + self.chunk]
            actions = torch.from_numpy(unique[rows]).float()
            counted = crops_of_one_map(self.setup.workspace_map, countable[None], actions, self.model.crop_size)[:, 0]
            scores[rows] = self.model.count(prepared, actions, counted).numpy()
        return scores[inverse.reshape(-1)]

    def _countable_pixels(self, countable: torch.Tensor, pushes: np.ndarray) -> np.ndarray:
        """(N,) countable pixels in each push's crop, from a summed-area table (four look-ups a push)."""
        size = self.model.crop_size
        rows, cols = (v.numpy() for v in crop_origin(self.setup.workspace_map, pushes[:, 0], pushes[:, 1], size))
        if (
            rows.min() < 0
            or cols.min() < 0
            or rows.max() + size > countable.shape[0]
            or cols.max() + size > countable.shape[1]
        ):
            crops_of_one_map(
                self.setup.workspace_map, countable[None], torch.from_numpy(pushes).float(), size
            )  # names it
        table = cv2.integral(countable.numpy().astype(np.uint8), sdepth=cv2.CV_32S)  # (H + 1, W + 1)
        return table[rows + size, cols + size] - table[rows, cols + size] - table[rows + size, cols] + table[rows, cols]
