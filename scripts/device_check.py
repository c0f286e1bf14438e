#!/usr/bin/env python
"""SRPNet on CUDA beside this machine's CPU, in one run: a planning step (CEM 3 x 300 and exhaustive)
and a few training steps, in float32 and in bfloat16, with the bfloat16 pick checked against float32's
on the same device. Issue 28's CUDA check, for a session lent a device machine.

It needs only torch, numpy, opencv, safetensors and draccus (no LeRobot, MuJoCo or Open3D, which the
device machines lack): the checkpoint's weights and config.json are read directly, and the scene is a
seeded random map with nothing revealed yet, so every push counts (timing, not planning quality).
bfloat16 runs where the device computes it natively (on a CPU: AVX-512 BF16 / AMX).

    python scripts/device_check.py [--checkpoint DIR] [--train-steps 10] [--repeats 3] [--out FILE.json]
"""

from __future__ import annotations

import argparse
import importlib
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import load_file

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the core library, uninstalled on a device machine
from ppg_lerobot.model import Crops, ModelInputs, RevealPredictor
from ppg_lerobot.plants import get_plant
from ppg_lerobot.precision import bf16_is_fast
from ppg_lerobot.scorers import MapState, NetworkScorer, PushScorer
from ppg_lerobot.search import cem, exhaustive

PRETRAINED = Path(__file__).resolve().parents[1] / "policies" / "lerobot_policy_srpnet" / "pretrained"


def load_predictor(checkpoint: Path) -> tuple[RevealPredictor, dict]:
    config = json.loads((checkpoint / "config.json").read_text())
    importlib.import_module(f"ppg_lerobot.plants.{config['plant']}")  # registers it where no entry point does
    plant = get_plant(config["plant"])
    weights = {k.removeprefix("model."): v for k, v in load_file(checkpoint / "model.safetensors").items()}
    inputs = ModelInputs(
        config["crop_size"],
        config["network_size"],
        plant.height_scaling,
        config["use_rgb"],
        config["use_height"],
        config["use_action"],
    )
    height_head = weights["net.head.weight"].shape[0] == 3  # reveal logits (2), and the height drop
    predictor = RevealPredictor(
        plant.setup.action_space, inputs, tuple(config["widths"]), height_head, config["action_channels"]
    )
    predictor.load_state_dict(weights)
    return predictor.eval(), config


def random_scene(setup, seed: int = 0) -> tuple[MapState, np.ndarray]:
    shape = setup.workspace_map.shape
    generator = torch.Generator().manual_seed(seed)
    rgb = torch.rand(3, *shape, generator=generator)
    height = 0.05 + 0.1 * torch.rand(1, *shape, generator=generator)
    return MapState(rgb, height, torch.ones(shape, dtype=torch.bool)), np.zeros(shape, dtype=bool)


def synchronize(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def timed(fn, device: torch.device, repeats: int) -> tuple[object, float]:
    """The result of the last call, and the median seconds of ``repeats`` calls after one warm-up."""
    result, seconds = fn(), []
    for _ in range(repeats):
        synchronize(device)
        start = time.perf_counter()
        result = fn()
        synchronize(device)
        seconds.append(time.perf_counter() - start)
    return result, statistics.median(seconds)


def plan_rows(predictor, config, device, dtype, repeats: int) -> list[dict]:
    setup = get_plant(config["plant"]).setup
    state, revealed = random_scene(setup)
    network = NetworkScorer(setup, predictor, config["reveal_threshold"], dtype, config["planner_batch_size"])
    scorer = PushScorer(setup, network)

    def score(pushes):
        return scorer(state, pushes, revealed)

    rows = []
    for search, run in (
        ("cem", lambda: cem(score, setup.action_space, np.random.default_rng(0))),
        ("exhaustive", lambda: exhaustive(score, setup.action_space)),
    ):
        plan, seconds = timed(run, device, repeats if search == "cem" else 1)
        rows.append({"search": search, "seconds": seconds, "scored": plan.evaluated, "push": plan.push.tolist()})
    return rows


def train_seconds(predictor, device, dtype, steps: int, batch: int = 32) -> float:
    """Seconds per training step (forward, loss, backward, Adam) on a seeded random batch."""
    size = predictor.inputs.crop_size
    generator = torch.Generator().manual_seed(0)
    crops = Crops(
        torch.rand(batch, 3, size, size, generator=generator),
        0.1 * torch.rand(batch, 1, size, size, generator=generator),
        torch.ones(batch, size, size, dtype=torch.bool),
        torch.zeros(batch, 5),
        torch.rand(batch, size, size, generator=generator) < 0.05,
        torch.ones(batch, size, size, dtype=torch.bool),
        torch.zeros(batch, size, size),
    ).to(device)
    optimizer = torch.optim.Adam(predictor.parameters(), lr=1e-4)
    predictor.train()

    def step():
        with torch.autocast(device.type, dtype=torch.bfloat16, enabled=dtype == torch.bfloat16):
            out = predictor(crops)
        loss = predictor.loss(out, crops, 0.01, 1.0)["loss"]
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()

    _, seconds = timed(step, device, steps)
    predictor.eval()
    return seconds


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", type=Path, default=PRETRAINED / "vines_fast")
    parser.add_argument("--devices", nargs="*", help="default: cpu, and cuda where there is one")
    parser.add_argument("--repeats", type=int, default=3, help="timed CEM steps (median)")
    parser.add_argument("--train-steps", type=int, default=10, help="timed training steps (median)")
    parser.add_argument("--out", type=Path, help="also write the rows here (JSON)")
    args = parser.parse_args(argv)
    devices = args.devices or ["cpu", *(["cuda"] if torch.cuda.is_available() else [])]
    rows = []
    for name in devices:
        device = torch.device(name)
        dtypes = [torch.float32, *([torch.bfloat16] if bf16_is_fast(device) else [])]
        for dtype in dtypes:
            predictor, config = load_predictor(args.checkpoint)
            predictor.to(device)
            for row in plan_rows(predictor, config, device, dtype, args.repeats):
                rows.append(
                    {"device": name, "dtype": str(dtype).removeprefix("torch."), "what": row.pop("search"), **row}
                )
            seconds = train_seconds(predictor, device, dtype, args.train_steps)
            rows.append(
                {
                    "device": name,
                    "dtype": str(dtype).removeprefix("torch."),
                    "what": "train step, batch 32",
                    "seconds": seconds,
                }
            )
            print(json.dumps(rows[-3:]), flush=True)
    float32_pick = {(r["device"], r["what"]): r["push"] for r in rows if "push" in r and r["dtype"] == "float32"}
    for r in rows:
        if "push" in r and r["dtype"] == "bfloat16":
            r["same_push_as_float32"] = r["push"] == float32_pick[(r["device"], r["what"])]
    cpu = {r["what"]: r["seconds"] for r in rows if r["device"] == "cpu" and r["dtype"] == "float32"}
    print(f"\n{args.checkpoint.name}; torch {torch.__version__}, {torch.get_num_threads()} CPU threads")
    print("| device | dtype | what | seconds | vs CPU float32 | pushes scored | bf16 pick = fp32 |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        ratio = f"{cpu[r['what']] / r['seconds']:.1f}x" if r["what"] in cpu else "-"
        same = {True: "yes", False: "no"}.get(r.get("same_push_as_float32"), "-")
        print(
            f"| {r['device']} | {r['dtype']} | {r['what']} | {r['seconds']:.3f} | {ratio} | {r.get('scored', '-')} | {same} |"
        )
    if args.out:
        args.out.write_text(
            json.dumps({"checkpoint": str(args.checkpoint), "torch": torch.__version__, "rows": rows}, indent=1)
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
