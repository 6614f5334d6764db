"""The world package's exceptions: one small tree, messages that name the value and the fix."""

from __future__ import annotations


class WorldError(Exception):
    """Base of every error raised by :mod:`world`."""


class ScenarioError(WorldError):
    """A scenario (or the map it names) is invalid; the message names the field and the fix."""


class MapError(ScenarioError):
    """A map file cannot be read or a map generator got invalid parameters."""


class PeerLost(WorldError):
    """A robot (or the world) disappeared or aborted the run; processes exit with code 2."""


class JoinTimeout(WorldError):
    """A robot did not join within the start-up bound; the message names it and the fix."""


class RecordingFailed(WorldError):
    """The recording cannot be created or written (a directory, no permission, a full disk)."""


class JoinFailed(JoinTimeout):
    """A robot cannot join, known before the join timeout: it went away after answering the
    hello, or two robots of one role answered (robots without ``--run-id`` on a shared router)."""


class RunAborted(PeerLost):
    """A robot aborted the run: every process has its Abort already (the world adds none)."""


class DuplicateRobot(JoinFailed):
    """Two robots answered as the same robot of a team (the same role and index); the run does
    not start (exit code 1, as for a robot that does not join)."""
