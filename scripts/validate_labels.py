#!/usr/bin/env python
"""Check the label rules against the simulator's exact truth, on frames seen through the sensor model
(ppg_lerobot.sim.sensor: depth noise, holes at edges and thin structures, colour jitter).

- vines_all: intersection over union with the exact board visibility (segmentation) of the same pushes;
- vines_5cm: intersection over union with the same rule on the exact frames;
- dracaena: the FPFH + RANSAC + ICP alignment against the plant's known wobble (at the plant centre).

    python scripts/validate_labels.py --vines-pushes 60 --dracaena-pushes 60   # --exact: no sensor errors
"""

import argparse
import json
from dataclasses import asdict
from pathlib import Path

import numpy as np

from ppg_lerobot.sim import SimConfig
from ppg_lerobot.sim.sensor import SensorConfig
from ppg_lerobot.sim.studies import add_integrator_option, label_truth_study

PUSHES_PER_SCENE = 6


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--vines-pushes", type=int, default=60)
    parser.add_argument("--dracaena-pushes", type=int, default=60)
    parser.add_argument("--seed", type=int, default=2000)
    parser.add_argument("--output", type=Path, default=Path("outputs/label_validation"))
    parser.add_argument("--exact", action="store_true", help="the simulator's exact frames, no sensor model")
    add_integrator_option(parser)
    args = parser.parse_args(argv)
    sensor = SensorConfig(enabled=not args.exact)

    scenes = lambda n: max(1, -(-n // PUSHES_PER_SCENE))  # noqa: E731
    vines = label_truth_study(
        SimConfig(plant="vines", seed=args.seed, sensor=sensor, integrator=args.integrator),
        scenes(args.vines_pushes),
        PUSHES_PER_SCENE,
    )
    dracaena = label_truth_study(
        SimConfig(plant="dracaena", seed=args.seed, sensor=sensor, integrator=args.integrator),
        scenes(args.dracaena_pushes),
        PUSHES_PER_SCENE,
    )
    ious = [c.iou for c in vines if c.iou is not None]
    ious_5cm = [c.iou_5cm for c in vines if c.iou_5cm is not None]
    ok = [c.translation_error_mm <= 5.0 and c.rotation_error_deg <= 1.0 for c in dracaena]
    summary = {
        "sensor": asdict(sensor),
        "integrator": args.integrator,
        "vines_all_iou_mean": float(np.mean(ious)),
        "vines_all_iou_min": float(np.min(ious)),
        "vines_pushes_compared": len(ious),
        "vines_pushes_revealing_nothing_in_either": len(vines) - len(ious),
        "vines_5cm_iou_mean": float(np.mean(ious_5cm)),
        "vines_5cm_iou_min": float(np.min(ious_5cm)),
        "vines_5cm_pushes_compared": len(ious_5cm),
        "dracaena_within_5mm_1deg": float(np.mean(ok)),
        "dracaena_translation_error_mm_median": float(np.median([c.translation_error_mm for c in dracaena])),
        "dracaena_translation_error_mm_max": float(np.max([c.translation_error_mm for c in dracaena])),
        "dracaena_rotation_error_deg_median": float(np.median([c.rotation_error_deg for c in dracaena])),
        "dracaena_rotation_error_deg_max": float(np.max([c.rotation_error_deg for c in dracaena])),
        "dracaena_pushes": len(dracaena),
        "dracaena_label_s_median": float(np.median([c.label_s for c in dracaena])),
        "dracaena_label_s_max": float(np.max([c.label_s for c in dracaena])),
    }
    args.output.mkdir(parents=True, exist_ok=True)
    records = {
        "vines": [asdict(c) | {"push": asdict(c.push)} for c in vines],
        "dracaena": [asdict(c) | {"push": asdict(c.push)} for c in dracaena],
    }
    (args.output / "label_validation.json").write_text(json.dumps({"summary": summary, **records}, indent=2))
    print(
        f"vines_all vs exact board visibility: mean IoU {summary['vines_all_iou_mean']:.3f} "
        f"(min {summary['vines_all_iou_min']:.3f}) over {len(ious)} pushes\n"
        f"vines_5cm vs the same rule on exact frames: mean IoU {summary['vines_5cm_iou_mean']:.3f} "
        f"(min {summary['vines_5cm_iou_min']:.3f}) over {len(ious_5cm)} pushes\n"
        f"dracaena alignment vs known wobble: {summary['dracaena_within_5mm_1deg']:.0%} of {len(dracaena)} pushes "
        f"within 5 mm and 1 deg (median {summary['dracaena_translation_error_mm_median']:.2f} mm, "
        f"{summary['dracaena_rotation_error_deg_median']:.2f} deg; max {summary['dracaena_translation_error_mm_max']:.2f} mm, "
        f"{summary['dracaena_rotation_error_deg_max']:.2f} deg); labelling a push took "
        f"{summary['dracaena_label_s_median']:.2f} s (median; max {summary['dracaena_label_s_max']:.2f} s)"
    )
    return summary


if __name__ == "__main__":
    main()
