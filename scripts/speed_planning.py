#!/usr/bin/env python
"""Per-step planning time on this machine, side by side in one process, on the same network and scene:

- PPG's planner (``NetworkScorer``: composed kernels, per-crop halves, fused per-push passes), exhaustive
  and CEM, in float32 and in bfloat16;
- the authors' algorithm: cut every candidate's crop, then the full UNet in batches of 300, float32
  (their exhaustive ``cem_controller`` mode);
- the naive loop: one full forward pass per candidate, batch 1, float32;
- the convolutions' achieved GFLOP/s over each precision's whole exhaustive step, beside a probe that runs
  the same per-push convolution shapes alone: how far the step is from what this CPU's conv kernels do.
  bfloat16 runs only where the CPU has bfloat16 convolutions.

That the float32 path scores exactly like one forward pass per push, and bfloat16 within a stated
tolerance, are tests (tests/test_planner.py).

    python scripts/speed_planning.py [--checkpoint DIR] [--threads 2] [--repeats 3] [--cem-repeats N] [--authors-plants vines dracaena]

By default it times the project's SRPNet checkpoints, the standard and the fast ones, on a fresh full-size
plant with C_0 (the space visible at the start) already revealed, as in a trial's first step.
"""

import argparse
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from lerobot.configs.policies import PreTrainedConfig
from lerobot_policy_srpnet import PRETRAINED_DIR, SRPNetPolicy

from ppg_lerobot.model import Crops, crop_at_pushes
from ppg_lerobot.planning_net import CHANNELS_LAST, PlanningDecoder
from ppg_lerobot.precision import bf16_is_fast
from ppg_lerobot.revealed_space import RevealedSpace
from ppg_lerobot.scorers import MapState, NetworkScorer, PushScorer
from ppg_lerobot.search import CEMSettings, cem, exhaustive
from ppg_lerobot.sim import PlantSim, SimConfig

AUTHORS_BATCH = 300


def load(path: Path) -> SRPNetPolicy:
    """The checkpoint as trained, in float32 and NCHW: the baselines run it as shipped."""
    config = PreTrainedConfig.from_pretrained(path)
    config.precision = "float32"
    return SRPNetPolicy.from_pretrained(path, config=config).eval()


def observation(policy: SRPNetPolicy) -> tuple[MapState, np.ndarray]:
    """A fresh simulated plant (seed 0, full size) and C_0, the space visible on it."""
    setup = policy.config.setup
    sim = PlantSim(SimConfig(plant=setup.name, seed=0))
    maps = sim.observe().maps
    sim.close()
    start = RevealedSpace(setup, policy.config.rule)
    start.observe(maps)
    return MapState.from_maps(maps, policy.config.model_inputs.height_scaling.median_blur), start.revealed


def crop_scores(policy, state, pushes, revealed, batch_size: int) -> np.ndarray:
    """Crop every candidate and run the whole UNet on it, ``batch_size`` candidates per pass (float32)."""
    setup = policy.config.setup
    countable = torch.from_numpy(~revealed & setup.roi_mask) & state.depth_valid
    maps = torch.cat([state.rgb, state.height, state.depth_valid[None].float(), countable[None].float()])[None]
    pushes = torch.tensor(np.asarray(pushes), dtype=torch.float32)
    scores = []
    with torch.no_grad():
        for i in range(0, len(pushes), batch_size):
            part = pushes[i : i + batch_size]
            cut = crop_at_pushes(setup.workspace_map, maps.expand(len(part), -1, -1, -1), part, policy.config.crop_size)
            out = policy.model(Crops(cut[:, :3], cut[:, 3:4], cut[:, 4] > 0.5, part))
            revealed_there = policy.model.revealed_probability(out) >= policy.config.reveal_threshold
            scores.append((revealed_there & (cut[:, 5] > 0.5)).sum((1, 2)).numpy())
    return np.concatenate(scores)


def timed(fn, repeats: int = 1):
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return result, float(np.median(times))


def conv_flops(decoder: PlanningDecoder, image: torch.Tensor) -> tuple[float, float, list[tuple]]:
    """FLOPs of the convolutions the planner runs per distinct crop and per push, and the per-push
    convolutions' (input shape, weight) for the probe."""
    per_crop = 0.0
    levels = decoder.encode(image)
    for (weight, _), level in zip(decoder.encoder, levels, strict=True):
        per_crop += 2 * weight[0].numel() * level.shape[1] * level.shape[-2] * level.shape[-1]
    maps = decoder.crop_maps(levels)
    for level, skip, crop_map in zip(decoder.levels, reversed(levels[:-1]), maps, strict=True):
        per_crop += 2 * level["skip"][0].numel() * crop_map.shape[1] * skip.shape[-2] * skip.shape[-1]
    per_push, shapes = 0.0, []
    for i in range(1, len(decoder.levels)):
        side = (maps[i].shape[-1] + 1) // 2  # the phase conv runs at input resolution (padded when odd)
        phases = decoder.levels[i]["phases"]
        per_push += 2 * phases[0].numel() * phases.shape[0] * side * side
        shapes.append(((phases.shape[1], side), phases))
    return per_crop, per_push, shapes


def probe_gflops(shapes, batch_size: int, dtype: torch.dtype, repeats: int = 20) -> float:
    """The per-push convolutions alone, at the planner's batch size: this CPU's conv speed on them."""
    inputs = [
        torch.randn(batch_size, c, s, s).to(dtype).contiguous(memory_format=CHANNELS_LAST) for (c, s), _ in shapes
    ]
    flops = sum(2 * w[0].numel() * w.shape[0] * s * s * batch_size for (_, s), w in shapes)

    def run():
        for x, (_, weight) in zip(inputs, shapes, strict=True):
            F.conv2d(x, weight.to(dtype), padding=1)

    run()
    _, seconds = timed(run, repeats)
    return flops / seconds / 1e9


def planning_dtypes() -> list[torch.dtype]:
    """float32, and bfloat16 where this CPU runs bfloat16 convolutions (the planner refuses it elsewhere)."""
    return [torch.float32, *([torch.bfloat16] if bf16_is_fast(torch.device("cpu")) else [])]


def benchmark(path: Path, repeats: int, cem_repeats: int, authors: bool) -> list[dict]:
    policy = load(path)
    setup, space = policy.config.setup, policy.config.setup.action_space
    state, revealed = observation(policy)
    settings = CEMSettings()
    rows = []
    for dtype in planning_dtypes():
        model = NetworkScorer(
            setup, policy.model, policy.config.reveal_threshold, dtype, policy.config.planner_batch_size
        )

        def scorer(model=model):
            """A planning step's scorer: nothing carried over from an earlier step (as in PPG.choose)."""
            scorer = PushScorer(setup, model)
            return lambda pushes: scorer(state, pushes, revealed)

        exhaustive(scorer(), space)  # warm-up: kernels compiled, weights prepared
        name = "float32" if dtype == torch.float32 else "bfloat16"
        for search, plan, times in (
            ("exhaustive", lambda scorer=scorer: exhaustive(scorer(), space), repeats),
            (
                f"CEM {settings.iterations} x {settings.samples}",
                lambda scorer=scorer: cem(scorer(), space, np.random.default_rng(0), settings),
                cem_repeats,
            ),
        ):
            result, seconds = timed(plan, times)
            rows.append(
                {
                    "checkpoint": path.name,
                    "method": f"PPG planner, {name}",
                    "search": search,
                    "seconds": seconds,
                    "scored": result.evaluated,
                    "best": result.score,
                    "push": result.push,
                }
            )
        image = torch.zeros(1, policy.model.inputs.channels, *(policy.config.network_size,) * 2)
        per_crop, per_push, shapes = conv_flops(model.decoder(torch.device("cpu")), image)
        step = rows[-2]  # this precision's exhaustive step
        crops = len(np.unique(space.grid()[:, :2], axis=0))
        step["gflops"] = (per_crop * crops + per_push * step["scored"]) / step["seconds"] / 1e9
        step["probe_gflops"] = probe_gflops(shapes, policy.config.planner_batch_size, dtype)
    grid = space.grid()
    cem_candidates = grid[np.random.default_rng(0).integers(0, len(grid), settings.iterations * settings.samples)]
    with torch.no_grad():
        _, seconds = timed(lambda: crop_scores(policy, state, cem_candidates, revealed, 1))
    rows.append(
        {
            "checkpoint": path.name,
            "method": "naive loop, batch 1, float32",
            "search": "CEM's 900 candidates",
            "seconds": seconds,
            "scored": len(cem_candidates),
        }
    )
    if authors:
        scores, seconds = timed(lambda: crop_scores(policy, state, grid, revealed, AUTHORS_BATCH))
        rows.append(
            {
                "checkpoint": path.name,
                "method": "authors' algorithm, batches of 300, float32",
                "search": "exhaustive",
                "seconds": seconds,
                "scored": len(grid),
                "best": int(scores.max()),
                "push": grid[int(np.argmax(scores))],
            }
        )
    return rows


def table(rows: list[dict]) -> str:
    lines = [
        "| checkpoint | method | search | step | pushes scored | best score (push) | vs authors | conv GFLOP/s (probe) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    authors = {r["checkpoint"]: r["seconds"] for r in rows if r["method"].startswith("authors")}
    for r in rows:
        best = f"{r['best']} ({np.round(r['push'], 3).tolist()})" if "best" in r else "-"
        ratio = (
            f"{authors[r['checkpoint']] / r['seconds']:.0f}x faster"
            if r["checkpoint"] in authors and r["search"] == "exhaustive" and not r["method"].startswith("authors")
            else "-"
        )
        flops = f"{r['gflops']:.0f} ({r['probe_gflops']:.0f})" if "gflops" in r else "-"
        lines.append(
            f"| {r['checkpoint']} | {r['method']} | {r['search']} | {r['seconds']:.3f} s | {r['scored']} | {best} | {ratio} | {flops} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", action="append", default=[], help="SRPNet checkpoints (default: the project's)")
    parser.add_argument("--threads", type=int, default=2, help="torch threads (default 2, this machine's cores)")
    parser.add_argument("--repeats", type=int, default=3, help="timed repeats of each planner step (median)")
    parser.add_argument("--cem-repeats", type=int, help="timed repeats of each CEM step (default --repeats)")
    parser.add_argument(
        "--authors-plants",
        nargs="*",
        default=["vines"],
        help="plants to time the authors' algorithm on (the Dracaena's takes minutes)",
    )
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    default = ("vines", "vines_fast", "dracaena", "dracaena_fast")  # the standard and the fast ones
    paths = [Path(p) for p in args.checkpoint] or [PRETRAINED_DIR / name for name in default]
    cem_repeats = args.cem_repeats or args.repeats
    rows = []
    for path in paths:
        plant = PreTrainedConfig.from_pretrained(path).plant
        rows += benchmark(path, args.repeats, cem_repeats, authors=plant in args.authors_plants)
    print(f"\n{torch.get_num_threads()} torch threads; checkpoints {[str(p) for p in paths]}\n")
    print(table(rows))


if __name__ == "__main__":
    main()
