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


def side_by_side(images: list[np.ndarray], titles: list[str], scale: float = 1.0, gap: int = 16) -> np.ndarray:
    """Pictures (e.g. two methods' trial strips on one scene) in a row, each under its title, scaled."""
    if len(images) != len(titles):
        raise ValueError(f"{len(images)} pictures but {len(titles)} titles: give one title per picture")
    height = max(image.shape[0] for image in images)
    columns = []
    for image, title in zip(images, titles, strict=True):
        column = np.full((height + 32, image.shape[1], 3), 255, np.uint8)
        cv2.putText(column, title, (6, 23), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (0, 0, 0), 2, cv2.LINE_AA)
        column[32 : 32 + image.shape[0]] = image
        columns += [column, np.full((height + 32, gap, 3), 255, np.uint8)]
    row = np.concatenate(columns[:-1], axis=1)
    return row if scale == 1.0 else cv2.resize(row, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)


def height_image(height: np.ndarray, valid: np.ndarray, low: float, high: float) -> np.ndarray:
    """Heights as a colour map (invalid black)."""
    scaled = ((np.clip(height, low, high) - low) / max(high - low, 1e-9) * 255).astype(np.uint8)
    out = cv2.applyColorMap(scaled, cv2.COLORMAP_VIRIDIS)[:, :, ::-1].copy()
    out[~valid] = INVALID_RGB
    return out


def probability_image(probability: np.ndarray, valid: np.ndarray) -> np.ndarray:
    out = cv2.applyColorMap((np.clip(probability, 0, 1) * 255).astype(np.uint8), cv2.COLORMAP_INFERNO)[
        :, :, ::-1
    ].copy()
    out[~valid] = INVALID_RGB
    return out


def save_prediction_figure(
    path, crops, predictions: dict[str, np.ndarray], threshold: float, resolution: float
) -> Path:
    """Fig. S4 of the paper: per push, the RGB crop with the push, the height map, the ground truth and each
    model's predicted probability of revealing (its threshold contour in white)."""
    rows = []
    for i in range(len(crops.actions)):
        rgb = (crops.rgb[i].permute(1, 2, 0).numpy() * 255).astype(np.uint8)
        valid = crops.valid[i].numpy()
        size = rgb.shape[0]
        *_, theta, length = crops.actions[i].tolist()
        start = (size / 2, size / 2)
        end = (start[0] - length * np.sin(theta) / resolution, start[1] + length * np.cos(theta) / resolution)
        heights = crops.height[i, 0].numpy()
        depth_valid = crops.depth_valid[i].numpy()
        tiles = [
            labelled(draw_push(rgb, start, end), "RGB + push"),
            labelled(
                height_image(heights, depth_valid, *np.percentile(heights[depth_valid], [2, 98]))
                if depth_valid.any()
                else np.zeros_like(rgb),
                "height",
            ),
            labelled(revealed_overlay(rgb, crops.revealed[i].numpy(), valid), "ground truth"),
        ]
        for name, probability in predictions.items():
            tile = probability_image(probability[i], valid)
            contours, _ = cv2.findContours(
                (probability[i] >= threshold).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE
            )
            cv2.drawContours(tile, contours, -1, (255, 255, 255), 1)
            tiles.append(labelled(tile, name))
        rows.append(tiles)
    return write_grid(rows, path)


def plot_revealed_curves(path: str | Path, curves: dict[str, dict[str, np.ndarray]], title: str) -> Path:
    """The paper's Figs. 5 and 6: one panel per setting, the mean revealed area of each method after
    every push with its 95% bootstrap CI as a band. ``curves``: {setting: {method: (trials, steps + 1)}}."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .evaluation import mean_ci

    fig, axes = plt.subplots(1, len(curves), figsize=(4.2 * len(curves), 3.6), squeeze=False)
    for ax, (setting, methods) in zip(axes[0], curves.items(), strict=True):
        for method, values in sorted(methods.items()):
            stats = [mean_ci(values[:, t]) for t in range(values.shape[1])]
            steps = np.arange(values.shape[1])
            ax.plot(steps, [s.mean for s in stats], marker="o", markersize=3, label=f"{method} (n={len(values)})")
            ax.fill_between(steps, [s.low for s in stats], [s.high for s in stats], alpha=0.2)
        ax.set_title(setting)
        ax.set_xlabel("pushes")
        ax.set_ylabel("space revealed (cm$^2$)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
    fig.suptitle(f"{title}: mean and 95% CI")
    return save_figure(fig, path)


def plot_calibration(path: str | Path, points: dict[str, dict[str, tuple[np.ndarray, np.ndarray]]]) -> Path:
    """Predicted against revealed new area per push, one panel per setting, one colour per method that
    plans, with the diagonal. ``points``: {setting: {method: (predicted, revealed) cm^2 arrays}}."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(points), figsize=(4.2 * len(points), 3.8), squeeze=False)
    for ax, (setting, methods) in zip(axes[0], points.items(), strict=True):
        top = 1.0
        for method, (predicted, revealed) in sorted(methods.items()):
            ax.scatter(predicted, revealed, s=8, alpha=0.6, label=f"{method} (n={len(predicted)})")
            top = max(top, float(np.max(predicted, initial=0)), float(np.max(revealed, initial=0)))
        ax.plot([0, top], [0, top], color="grey", linewidth=1, linestyle="--")
        ax.set_title(setting)
        ax.set_xlabel("predicted new area (cm$^2$)")
        ax.set_ylabel("revealed new area (cm$^2$)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
    fig.suptitle("Calibration: the planned push's predicted against its revealed area")
    return save_figure(fig, path)


def plot_force_tradeoff(path: str | Path, result: dict) -> Path:
    """The gentle planner's area against its pushes' 95th-percentile contact force, one point per force
    budget, beside the planner without one; ``result`` as ``scripts/gentle_tradeoff.py`` writes it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = result["budgets"]
    fig, ax = plt.subplots(figsize=(5.2, 4.0))
    force = [r["peak_force_n"]["p95"] for r in rows]
    area = [r["ours_cm2"] for r in rows]
    spread = [
        [r["ours_cm2"] - (r["theirs_cm2"] + r["ci95_cm2"][0]) for r in rows],
        [(r["theirs_cm2"] + r["ci95_cm2"][1]) - r["ours_cm2"] for r in rows],
    ]
    ax.errorbar(force, area, yerr=spread, fmt="o", capsize=3, label="force budget (N); 95% CI of the paired difference")
    for f, a, r in zip(force, area, rows, strict=True):
        ax.annotate(f"{r['budget_n']:g}", (f, a), textcoords="offset points", xytext=(5, -10), fontsize=8)
    reference = rows[0]
    ref_force, ref_area = reference["reference_peak_force_n"]["p95"], reference["theirs_cm2"]
    ax.scatter([ref_force], [ref_area], marker="*", s=120, color="black", label="no budget", zorder=3)
    ax.axhline(0.9 * ref_area, color="grey", linestyle="--", linewidth=1, label="90% of its area")
    ax.axvline(0.7 * ref_force, color="grey", linestyle=":", linewidth=1, label="30% below its p95 force")
    ax.set_xscale("log")
    ax.set_xlabel("95th-percentile peak contact force per push (N)")
    ax.set_ylabel("area revealed after the trial (cm$^2$)")
    first, last = result["seeds"]
    ax.set_title(f"PPG w/ SRPNet under a force budget\n{result['setting']}, seeds {first}-{last}", fontsize=9)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="lower right")
    return save_figure(fig, path)


def save_figure(fig, path: str | Path) -> Path:
    """Lay out, write (creating the folder) and close a matplotlib figure."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def tinted(rgb: np.ndarray, mask: np.ndarray, colour: tuple[int, int, int], alpha: float = 0.6) -> np.ndarray:
    out = rgb.astype(np.float32).copy()
    out[mask] = (1 - alpha) * out[mask] + alpha * np.array(colour, dtype=np.float32)
    return out.clip(0, 255).astype(np.uint8)


C_T_RGB = (255, 150, 0)
PREDICTED_RGB = (255, 230, 0)


def predicted_overlay(rgb: np.ndarray, probability: np.ndarray, threshold: float, seen: np.ndarray) -> np.ndarray:
    """The predicted probability of revealing new space, outside ``seen`` (C_t before the push, which no
    push can reveal again), as a yellow tint, full at ``threshold`` (the planner's)."""
    new = np.where(seen, 0.0, probability)
    alpha = 0.8 * np.clip(new / threshold, 0.0, 1.0)[..., None]
    out = (1 - alpha) * rgb.astype(np.float32) + alpha * np.array(PREDICTED_RGB, dtype=np.float32)
    return out.clip(0, 255).astype(np.uint8)


def revealed_before(step) -> np.ndarray:
    """C_t before a trial step's push: C_t after it grew by what the push revealed."""
    return step.revealed_so_far & ~step.newly_revealed


def revealed_so_far_overlay(rgb: np.ndarray, revealed: np.ndarray, at_start: np.ndarray) -> np.ndarray:
    """What the trial's pushes revealed so far (C_t less what was in view at the start) tinted orange
    over the scene."""
    return tinted(rgb, revealed & ~at_start, C_T_RGB, 0.7)


def save_trial_strip(
    path: str | Path,
    wmap,
    steps,
    predicted: list[np.ndarray | None] | None = None,
    threshold: float = 0.5,
    tile_px: int = 240,
) -> Path:
    """One trial, a row per push: the scene before with the push arrow (black where it has no depth: the
    sensor model's holes); the model's predicted reveal of new space for that push, outside C_t (yellow,
    full at ``threshold``, when given); the scene after with what the push revealed (red); and what the
    trial's pushes revealed so far (C_t less what was in view at the start, orange). Labels: the push's
    insertion height and peak contact force where known. ``steps``: ``ppg_lerobot.trials.TrialStep`` s;
    ``wmap``: their workspace map."""

    def tile(image: np.ndarray, text: str) -> np.ndarray:
        size = (tile_px, tile_px * image.shape[0] // image.shape[1])
        return labelled(cv2.resize(image, size, interpolation=cv2.INTER_AREA), text)

    rows, total = [], 0.0
    for k, step in enumerate(steps):
        total += step.revealed_cm2
        start, end = wmap.pixel_of(*step.push.start), wmap.pixel_of(*step.push.end)
        seen = np.where(step.before.valid[..., None], step.before.rgb, 0).astype(np.uint8)
        row = [tile(draw_push(seen, start, end), f"push {k + 1}, z {100 * step.push.z:.1f} cm")]
        if predicted is not None:
            image = (
                step.before.rgb
                if predicted[k] is None
                else predicted_overlay(step.before.rgb, predicted[k], threshold, revealed_before(step))
            )
            row.append(tile(draw_push(image, start, end), "predicted"))
        force = "" if step.peak_force_n is None else f", {step.peak_force_n:.0f} N"
        row.append(
            tile(tinted(step.after.rgb, step.newly_revealed, REVEALED_RGB), f"+{step.revealed_cm2:.0f} cm2{force}")
        )
        at_start = revealed_before(steps[0])
        row.append(
            tile(revealed_so_far_overlay(step.after.rgb, step.revealed_so_far, at_start), f"C_t, {total:.0f} cm2")
        )
        rows.append(row)
    return write_grid(rows, path)


def save_trial_rerun(
    path: str | Path, wmap, steps, predicted: list[np.ndarray | None] | None = None, threshold: float = 0.5
) -> Path:
    """The trial of ``save_trial_strip`` as a rerun recording (``rerun <path>``), one time step per push:
    the maps before and after, the push arrow, the predicted and the revealed space, C_t and the revealed
    area. Needs the ``[viz]`` extra (rerun-sdk)."""
    try:
        import rerun as rr
    except ImportError as err:
        raise ImportError("A rerun recording needs rerun-sdk: pip install -e '.[viz]'") from err
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    recording = rr.RecordingStream("ppg_trial")
    recording.save(str(path))
    total = 0.0
    for k, step in enumerate(steps):
        total += step.revealed_cm2
        recording.set_time("push", sequence=k + 1)
        (r0, c0), (r1, c1) = wmap.pixel_of(*step.push.start), wmap.pixel_of(*step.push.end)
        recording.log("before/rgb", rr.Image(step.before.rgb))
        recording.log("before/push", rr.Arrows2D(origins=[[c0, r0]], vectors=[[c1 - c0, r1 - r0]]))
        if predicted is not None and predicted[k] is not None:
            overlay = predicted_overlay(step.before.rgb, predicted[k], threshold, revealed_before(step))
            recording.log("predicted", rr.Image(overlay))
        recording.log("after/revealed", rr.Image(tinted(step.after.rgb, step.newly_revealed, REVEALED_RGB)))
        recording.log(
            "C_t", rr.Image(revealed_so_far_overlay(step.after.rgb, step.revealed_so_far, revealed_before(steps[0])))
        )
        recording.log("revealed_cm2", rr.Scalars(total))
    recording.flush()
    return path
