"""C_t of Algorithm 1: the space revealed so far in a trial, grown after every push by the label rule."""

from __future__ import annotations

import numpy as np

from .geometry import MapImages
from .labels import reveal, visible_space
from .plants import PlantSetup


class RevealedSpace:
    """C_t of Algorithm 1: C_0 is the space visible at the start (or, for targeted revealing, everything
    outside the target), and each observation adds what the last push revealed by ``rule``."""

    def __init__(self, setup: PlantSetup, rule: str, target: np.ndarray | None = None):
        if target is not None and target.shape != setup.workspace_map.shape:
            raise ValueError(f"The target mask is {target.shape}, the workspace map {setup.workspace_map.shape}")
        self.setup, self.rule, self.target = setup, rule, target
        self.revealed: np.ndarray | None = None
        self.previous: MapImages | None = None

    def observe(self, maps: MapImages) -> np.ndarray:
        """Update C_t with a new observation; returns the space newly revealed since the previous one."""
        if self.previous is None:
            start = visible_space(self.rule, maps)
            self.revealed = start if self.target is None else start | ~self.target
            new = np.zeros_like(self.revealed)
        else:
            new = reveal(self.rule, self.previous, maps, self.setup.workspace_map).revealed & ~self.revealed
            self.revealed = self.revealed | new
        self.previous = maps
        return new
