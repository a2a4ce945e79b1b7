"""Typed access to a world document's fields, and the error that names a bad one (no ROS).

Every section of a world file (``ispace_sim.world``, ``ispace_sim.world_camera``) is read
through :class:`Fields`, which records the keys it read so that any other key is refused.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

COLOR_NAMES_RGB: dict[str, tuple[int, int, int]] = {
    'red': (200, 40, 40),
    'green': (40, 160, 60),
    'blue': (40, 70, 200),
    'yellow': (220, 200, 40),
    'orange': (230, 130, 30),
    'purple': (120, 50, 160),
    'brown': (120, 80, 40),
    'grey': (110, 110, 110),
    'gray': (110, 110, 110),
    'black': (20, 20, 20),
    'white': (245, 245, 245),
    'teal': (30, 140, 140),
}


class WorldError(ValueError):
    """A world file that cannot be used; the message names the field."""


def short(value: Any, limit: int = 60) -> str:
    """``repr(value)`` cut to ``limit`` characters, for messages about a whole file's text."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit] + '...'


def as_number(value: Any, where: str) -> float:
    """A finite number, or WorldError naming ``where``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise WorldError(f'{where}: expected a finite number, got {short(value)}')
    return float(value)


def as_point(value: Any, where: str) -> tuple[float, float]:
    """An [x, y] pair of finite numbers, or WorldError naming ``where``."""
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise WorldError(f'{where}: expected [x, y], got {short(value)}')
    return as_number(value[0], where), as_number(value[1], where)


class Fields:
    """Typed access to one mapping of the world document, with the path for messages."""

    _MISSING = object()

    def __init__(self, data: Any, where: str) -> None:
        if data is None:
            data = {}
        if not isinstance(data, Mapping):
            raise WorldError(f'{where or "document"}: expected a mapping, got {short(data)}')
        self.data, self.where = data, where
        self.used: set[str] = set()

    def _key(self, key: str) -> str:
        return f'{self.where}.{key}' if self.where else key

    def get(self, key: str, kind: type, default: Any = _MISSING) -> Any:
        """The value of ``key`` of type ``kind`` (``default`` when absent, else an error)."""
        self.used.add(key)
        if key not in self.data or self.data[key] is None:
            if default is self._MISSING:
                raise WorldError(f'{self._key(key)}: missing')
            return default
        value = self.data[key]
        if kind is int and (isinstance(value, bool) or not isinstance(value, int)):
            raise WorldError(f'{self._key(key)}: expected an integer, got {short(value)}')
        if not isinstance(value, kind):
            raise WorldError(f'{self._key(key)}: expected {kind.__name__}, got {short(value)}')
        return value

    def section(self, key: str, optional: bool = False) -> Fields:
        """The mapping under ``key``, as Fields of its own."""
        value = self.get(key, dict, {} if optional else self._MISSING)
        return Fields(value, self._key(key))

    def number(
        self,
        key: str,
        *,
        low: float | None = None,
        high: float | None = None,
        default: Any = _MISSING,
    ) -> float:
        """A number under ``key`` within [low, high]."""
        self.used.add(key)
        if key not in self.data:
            if default is self._MISSING:
                raise WorldError(f'{self._key(key)}: missing')
            return float(default)
        value = as_number(self.data[key], self._key(key))
        if (low is not None and value < low) or (high is not None and value > high):
            raise WorldError(f'{self._key(key)}: {value} is not in [{low}, {high}]')
        return value

    def point(self, key: str, low: float | None = None) -> tuple[float, float]:
        """An [x, y] under ``key``, each at least ``low`` when given."""
        value = as_point(self.get(key, list), self._key(key))
        if low is not None and min(value) < low:
            raise WorldError(f'{self._key(key)}: both values must be at least {low}')
        return value

    def color(self, key: str, default: Any = _MISSING) -> tuple[int, int, int]:
        """A colour name or [r, g, b] under ``key``, as BGR."""
        self.used.add(key)
        if key not in self.data:
            if default is self._MISSING:
                raise WorldError(f'{self._key(key)}: missing')
            rgb = default
        else:
            value = self.data[key]
            if isinstance(value, str):
                if value not in COLOR_NAMES_RGB:
                    names = ', '.join(sorted(COLOR_NAMES_RGB))
                    raise WorldError(f'{self._key(key)}: unknown colour {short(value)} ({names})')
                rgb = COLOR_NAMES_RGB[value]
            elif (
                isinstance(value, list)
                and len(value) == 3
                and all(isinstance(c, int) and not isinstance(c, bool) and 0 <= c <= 255
                        for c in value)
            ):
                rgb = tuple(value)
            else:
                raise WorldError(f'{self._key(key)}: expected a colour name or [r, g, b] 0-255')
        return int(rgb[2]), int(rgb[1]), int(rgb[0])

    def reject_unknown(self) -> None:
        """Refuse any key that was not read."""
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            raise WorldError(f'{self._key(unknown[0])}: unknown field')
