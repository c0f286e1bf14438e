"""Push Past Green: learning to look behind plant foliage by pushing it (Zhang & Gupta, CoRL 2023)."""

__version__ = "0.1.0"
