"""Pictures people would rather look at than numbers: revealed-space overlays and image strips."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

REVEALED_RGB = (255, 40, 40)
INVALID_RGB = (0, 0, 0)


def revealed_overlay(
    rgb: np.ndarray, revealed: np.ndarray, valid: np.ndarray | None = None, alpha: float = 0.7
) -> np.ndarray:
    """The after-image with revealed pixels tinted red and invalid ones black."""
    out = rgb.astype(np.float32).copy()
    out[revealed] = (1 - alpha) * out[revealed] + alpha * np.array(REVEALED_RGB, dtype=np.float32)
    if valid is not None:
        out[~valid] = INVALID_RGB
    return out.clip(0, 255).astype(np.uint8)


def labelled(image: np.ndarray, text: str) -> np.ndarray:
    out = np.ascontiguousarray(image.copy())
    cv2.putText(out, text, (6, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(out, text, (6, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (255, 255, 255), 1, cv2.LINE_AA)
    return out


def draw_push(image: np.ndarray, start_px: tuple[float, float], end_px: tuple[float, float]) -> np.ndarray:
    """An arrow from start to end, given as (row, col) map pixels."""
    out = np.ascontiguousarray(image.copy())
    a = (int(round(start_px[1])), int(round(start_px[0])))
    b = (int(round(end_px[1])), int(round(end_px[0])))
    cv2.arrowedLine(out, a, b, (255, 255, 0), 2, cv2.LINE_AA, tipLength=0.2)
    return out


def write_grid(rows: list[list[np.ndarray]], path: str | Path, gap: int = 4) -> Path:
    """Write rows of equally sized RGB tiles as one PNG."""
    h, w = rows[0][0].shape[:2]
    n_cols = max(len(r) for r in rows)
    canvas = np.full((len(rows) * (h + gap) - gap, n_cols * (w + gap) - gap, 3), 255, dtype=np.uint8)
    for i, row in enumerate(rows):
        for j, tile in enumerate(row):
            canvas[i * (h + gap) : i * (h + gap) + h, j * (w + gap) : j * (w + gap) + w] = tile
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), canvas[:, :, ::-1]):
        raise OSError(f"Could not write {path}")
    return path
