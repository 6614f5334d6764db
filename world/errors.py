"""The world package's exceptions: one small tree, messages that name the value and the fix."""

from __future__ import annotations


class WorldError(Exception):
    """Base of every error raised by :mod:`world`."""


class ScenarioError(WorldError):
    """A scenario (or the map it names) is invalid; the message names the field and the fix."""


class MapError(ScenarioError):
    """A map file cannot be read or a map generator got invalid parameters."""
