"""Train / val / test splits by episode (the paper's 8:1:1), reproducible from a seed."""

from __future__ import annotations

import numpy as np

SPLITS = ("train", "val", "test")


def split_episodes(episodes: list[int], seed: int = 0, fractions=(0.8, 0.1, 0.1)) -> dict[str, list[int]]:
    """Shuffle the episodes with ``seed`` and cut them 8:1:1; val and test get at least one episode
    each whenever there are three or more."""
    if len(fractions) != 3 or abs(sum(fractions) - 1.0) > 1e-9 or min(fractions) < 0:
        raise ValueError(f"Split fractions must be three non-negative numbers summing to 1, got {fractions}")
    order = [int(e) for e in np.random.default_rng(seed).permutation(sorted(episodes))]
    n = len(order)
    n_val, n_test = (round(f * n) for f in fractions[1:])
    if n >= 3:
        n_val, n_test = max(n_val, 1 if fractions[1] else 0), max(n_test, 1 if fractions[2] else 0)
    n_train = n - n_val - n_test
    return {"train": order[:n_train], "val": order[n_train : n_train + n_val], "test": order[n_train + n_val :]}
