#!/usr/bin/env python
"""Two or more trial strips (ppg-benchmark's trial_strip.png, e.g. two methods on one scene seed) side by
side under their titles, scaled, as one picture small enough to commit (a .jpg output is JPEG).

    python scripts/side_by_side_strips.py --strips A/trial_strip.png B/trial_strip.png \
        --titles "PPG w/ SRPNet" "image-blind" --scale=0.5 --output=strips.jpg
"""

import argparse
import sys
from pathlib import Path

import cv2

from ppg_lerobot.visualize import side_by_side


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--strips", type=Path, nargs="+", required=True, help="the pictures, left to right")
    parser.add_argument("--titles", nargs="+", required=True, help="one title per picture")
    parser.add_argument("--output", type=Path, required=True)
    parser.add_argument("--scale", type=float, default=0.5, help="the output's size over the pictures' (0, 1]")
    args = parser.parse_args(argv)
    if not 0 < args.scale <= 1:
        parser.exit(2, f"error: --scale must lie in (0, 1], got {args.scale}\n")
    images = []
    for path in args.strips:
        image = cv2.imread(str(path))
        if image is None:
            parser.exit(2, f"error: {path} is not a picture OpenCV reads (draw it with ppg-benchmark first)\n")
        images.append(image)
    try:
        row = side_by_side(images, args.titles, args.scale)
    except ValueError as err:  # e.g. a title too few or too many
        parser.exit(2, f"error: {err}\n")
    args.output.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(args.output), row, [cv2.IMWRITE_JPEG_QUALITY, 85]):
        parser.exit(2, f"error: could not write {args.output} (a .png or .jpg name in a writable folder)\n")
    print(f"{args.output}: {', '.join(args.titles)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
