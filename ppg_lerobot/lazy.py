"""Names a package exports but loads only when first asked for: how the plugins stay light on import
(LeRobot imports them in every CLI) while ``from package import Name`` keeps working."""

from __future__ import annotations

import importlib
from collections.abc import Callable


def lazy_exports(package: str, modules: dict[str, str]) -> Callable[[str], object]:
    """A module ``__getattr__`` for ``package``: each name in ``modules`` comes from the (relative) module
    it maps to, imported on first access."""

    def __getattr__(name: str) -> object:
        if name in modules:
            return getattr(importlib.import_module(modules[name], package), name)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    return __getattr__
