#!/usr/bin/env python
"""Does planning in bfloat16 choose as float32 would? Trials of PPG with the project's SRPNet checkpoints,
planned in bfloat16 (auto's choice on a CPU with AVX-512 BF16 / AMX), on scene seeds no part of the project used (300000+). At
every step the candidates the bfloat16 CEM scored are scored again in float32; reported per plant:

- how often bfloat16's pick is float32's pick among them;
- float32's score of bfloat16's pick, relative to float32's best among them (mean and worst).

    python scripts/precision_agreement.py --trials 6 --steps 10     # 60 planning steps per plant
"""

import argparse

import numpy as np
import torch
from lerobot_policy_srpnet import PRETRAINED_DIR
from ppg_experiments.average_precision import load_policy
from tqdm import tqdm

from ppg_lerobot.actions import Push
from ppg_lerobot.scorers import MapState, NetworkScorer, PushScorer
from ppg_lerobot.search import cem
from ppg_lerobot.sim import PlantSim, SimConfig
from ppg_lerobot.trials import RevealedArea

FRESH_SEEDS = 300000  # the benchmark uses 90000+, training data < 10000


def agreement(plant: str, trials: int, steps: int) -> dict:
    policy = load_policy(PRETRAINED_DIR / plant)
    config, setup = policy.config, policy.config.setup
    scorers = {
        dtype: PushScorer(setup, NetworkScorer(setup, policy.model, config.reveal_threshold, dtype))
        for dtype in (torch.float32, torch.bfloat16)
    }
    blur = config.model_inputs.height_scaling.median_blur
    same, ratios = [], []
    sim = PlantSim(SimConfig(plant=plant, seed=FRESH_SEEDS))
    with tqdm(total=trials * steps, desc=plant, unit="step") as progress:
        for trial in range(trials):
            sim.reset(FRESH_SEEDS + trial)
            maps = sim.observe().maps
            area = RevealedArea(setup, config.rule)
            area.start(maps)
            rng = np.random.default_rng(FRESH_SEEDS + trial)
            for _ in range(steps):
                state = MapState.from_maps(maps, blur)
                scored = []

                def score(pushes, state=state, scored=scored, revealed=area.revealed):
                    scored.append(pushes)
                    return scorers[torch.bfloat16](state, pushes, revealed)

                with torch.no_grad():
                    pick = cem(score, setup.action_space, rng, config.cem_settings).push
                    candidates = np.unique(np.concatenate(scored), axis=0)
                    exact = scorers[torch.float32](state, candidates, area.revealed)
                best = int(np.argmax(exact))
                at_pick = int(exact[np.flatnonzero((candidates == pick).all(1))[0]])
                same.append(bool(np.array_equal(candidates[best], pick)))
                ratios.append(at_pick / exact[best] if exact[best] else 1.0)
                sim.push(Push.from_array(pick))
                maps = sim.observe().maps
                area.observe(maps)
                progress.update()
    sim.close()
    return {
        "steps": len(same),
        "same_pick": float(np.mean(same)),
        "mean_ratio": float(np.mean(ratios)),
        "worst_ratio": float(np.min(ratios)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trials", type=int, default=6)
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    rows = {plant: agreement(plant, args.trials, args.steps) for plant in ("vines", "dracaena")}
    print("\n| plant | planning steps | bf16 picks fp32's pick | fp32 score of bf16's pick / fp32 best: mean | worst |")
    print("|---|---|---|---|---|")
    for plant, r in rows.items():
        print(
            f"| {plant} | {r['steps']} | {100 * r['same_pick']:.1f} % | {100 * r['mean_ratio']:.2f} % | {100 * r['worst_ratio']:.1f} % |"
        )


if __name__ == "__main__":
    main()
