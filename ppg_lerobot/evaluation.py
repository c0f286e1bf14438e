"""Statistics for reporting: means with bootstrap 95% confidence intervals."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class MeanCI:
    mean: float
    low: float
    high: float
    n: int

    def __str__(self) -> str:
        return f"{self.mean:.1f} [{self.low:.1f}, {self.high:.1f}] (n={self.n})"


def mean_ci(values, confidence: float = 0.95, n_boot: int = 5000, seed: int = 0) -> MeanCI:
    """Mean and percentile-bootstrap confidence interval (the paper's 95% CIs over trials)."""
    x = np.asarray(values, dtype=np.float64).ravel()
    if x.size == 0:
        raise ValueError("Cannot compute a mean of no values")
    if not np.all(np.isfinite(x)):
        raise ValueError("Values must be finite")
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, x.size, size=(n_boot, x.size))].mean(axis=1)
    tail = (1.0 - confidence) / 2.0
    low, high = np.quantile(means, [tail, 1.0 - tail])
    return MeanCI(float(x.mean()), float(low), float(high), int(x.size))


def _ranked_steps(scores, labels) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Score thresholds from high to low, with the precision and recall of predicting ``score >= each``."""
    scores = np.asarray(scores, dtype=np.float64).ravel()
    labels = np.asarray(labels).ravel().astype(bool)
    if scores.shape != labels.shape:
        raise ValueError(f"{scores.size} scores for {labels.size} labels")
    if not np.all(np.isfinite(scores)):
        raise ValueError("Scores must be finite")
    n_positive = int(labels.sum())
    if n_positive == 0:
        raise ValueError("Precision and recall are undefined without a single positive label")
    order = np.argsort(-scores, kind="stable")
    scores, labels = scores[order], labels[order]
    last_of_threshold = np.r_[np.flatnonzero(np.diff(scores)), scores.size - 1]
    true_positives = np.cumsum(labels)[last_of_threshold]
    return scores[last_of_threshold], true_positives / (last_of_threshold + 1), true_positives / n_positive


def average_precision(scores, labels) -> float:
    """Average precision of ``scores`` ranking the true ``labels`` (flat arrays, e.g. all valid pixels of a
    split): sum over distinct score thresholds of (R_n - R_{n-1}) * P_n, the step-wise definition that
    scikit-learn's ``average_precision_score`` uses (tied scores form one threshold)."""
    _, precision, recall = _ranked_steps(scores, labels)
    return float(np.sum(np.diff(np.r_[0.0, recall]) * precision))


def best_f1_threshold(scores, labels) -> tuple[float, float]:
    """The threshold t maximising the F1 score of predicting ``score >= t``, and that F1."""
    thresholds, precision, recall = _ranked_steps(scores, labels)
    f1 = 2 * precision * recall / np.maximum(precision + recall, 1e-12)
    best = int(np.argmax(f1))
    return float(thresholds[best]), float(f1[best])


def scores_at_threshold(scores, labels, threshold: float) -> dict[str, float]:
    """Precision, recall and F1 of predicting ``score >= threshold``, the share of items so predicted, and
    the highest score (whether a model reaches a fixed threshold such as the paper's 0.5 at all)."""
    scores = np.asarray(scores, dtype=np.float64).ravel()
    labels = np.asarray(labels).ravel().astype(bool)
    if scores.shape != labels.shape or scores.size == 0:
        raise ValueError(f"{scores.size} scores for {labels.size} labels")
    predicted = scores >= threshold
    true_positives = float((predicted & labels).sum())
    precision = true_positives / max(float(predicted.sum()), 1.0)
    recall = true_positives / max(float(labels.sum()), 1.0)
    return {
        "threshold": float(threshold),
        "precision": precision,
        "recall": recall,
        "f1": 2 * precision * recall / max(precision + recall, 1e-12),
        "predicted_share": float(predicted.mean()),
        "max_score": float(scores.max()),
    }
