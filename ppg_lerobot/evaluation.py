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
