"""Finding a registered choice (a plant, a label rule, a baseline) by name, as LeRobot's configs do."""

from __future__ import annotations

from collections.abc import Callable

import draccus


def registered[T: draccus.ChoiceRegistry](
    registry: type[T], name: str, what: str, load_plugins: Callable[[], None] | None = None
) -> T:
    """An instance of the choice registered in ``registry`` as ``name``. An unknown name first runs
    ``load_plugins`` (modules that register more choices), then fails naming the known ones."""
    if name not in registry.get_known_choices() and load_plugins is not None:
        load_plugins()
    try:
        return registry.get_choice_class(name)()
    except KeyError:
        raise ValueError(f"Unknown {what} {name!r}; choose one of {sorted(registry.get_known_choices())}") from None
