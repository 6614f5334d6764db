"""Zenoh key expressions (plain strings; DESIGN.md §2). Every key lives under ``commap/<run-id>``.

=====================================  ==============  ===================  ========================
key                                    from → to       encoding             payload
=====================================  ==============  ===================  ========================
commap/<run>/hello/<role>              queryable       msgpack              Hello (reply to world)
commap/<run>/joined/<role>             liveliness      —                    token from the hello on
commap/<run>/alive/<role>              liveliness      —                    token while running
commap/<run>/alive/world               liveliness      —                    token while running
commap/<run>/sense/<role>              world → robot   msgpack              Sense
commap/<run>/path                      seeker → sup.   x-commap-bits/1      Path (tick tag)
commap/<run>/abstraction               sup. → seeker   x-commap-bits/1      Abstraction (tick tag)
commap/<run>/move                      seeker → world  msgpack              Move
commap/<run>/fly                       sup. → world    msgpack              Fly (scout route only)
commap/<run>/end                       world → robots  msgpack              End
commap/<run>/abort                     any → all       msgpack              Abort
commap/<run>/report/<role>             robot → world   msgpack              Report
=====================================  ==============  ===================  ========================

In a team (more than one Seeker or Supporter; docs/protocol.md, "Teams") every robot is named by
role and index, ``seeker/0``, ``supporter/1`` (:func:`robot`), and the per-robot keys carry that
name: ``sense/seeker/1``, ``hello/supporter/2``, ``alive/...``, ``report/...``; the link keys
name their ends: ``path/seeker/<i>`` (Seeker i to every Supporter), ``abstraction/supporter/<j>/
seeker/<i>`` (one per link; every other Supporter subscribes to it too: its mirror of Seeker i
needs it), ``move/seeker/<i>``. A pair keeps the keys above, byte for byte.

Paths and abstractions carry no tick, so their publisher attaches one (:func:`tick_tag`, a Zenoh
attachment outside the payload): a copy sent again after an outage is then told from the next
tick's message, even when their bytes are equal.
"""

from __future__ import annotations

import re

ROOT = "commap"
BITS_ENCODING = "x-commap-bits/1"  # MCAP message_encoding of the bit-packed channels
SIM_ENCODING = "msgpack"  # MCAP message_encoding of the msgpack channels (DESIGN.md §6)
_RUN_ID = re.compile(r"^[A-Za-z0-9_.-]{1,64}$")


class RunIdError(ValueError):
    """A run id that cannot name keys (the message says which characters are allowed)."""


def check_run_id(run_id: str) -> str:
    """A run id is 1–64 characters of ``A-Z a-z 0-9 _ . -`` (no key-expression wildcards)."""
    if not _RUN_ID.fullmatch(run_id):
        raise RunIdError(
            f"run id {run_id!r} must be 1-64 characters of A-Z, a-z, 0-9, '_', '.', '-'"
        )
    return run_id


def robot(role: str, index: int, team: bool) -> str:
    """A robot's name in keys and recordings: ``seeker/1`` in a team, the bare role in a pair."""
    return f"{role}/{index}" if team else role


def index_of(name: str) -> int:
    """The index in a robot's name (``supporter/2`` → 2; a pair's bare role is index 0)."""
    _, _, index = name.partition("/")
    return int(index) if index.isdigit() else 0


def hello(run: str, role: str) -> str:
    return f"{ROOT}/{run}/hello/{role}"


def joined(run: str, role: str) -> str:
    """A robot's token from the moment it answers the hello: it is setting up (loading its
    kernels, making its node), before its ``alive`` token says its subscribers are in place."""
    return f"{ROOT}/{run}/joined/{role}"


def alive(run: str, role: str) -> str:
    return f"{ROOT}/{run}/alive/{role}"


def sense(run: str, role: str) -> str:
    return f"{ROOT}/{run}/sense/{role}"


def path(run: str, seeker: str | None = None) -> str:
    """Seeker ``seeker``'s paths (a team's name, or None in a pair)."""
    return f"{ROOT}/{run}/path" + (f"/{seeker}" if seeker else "")


def abstraction(run: str, supporter: str | None = None, seeker: str | None = None) -> str:
    """The link from ``supporter`` to ``seeker`` (team names, or both None in a pair)."""
    return f"{ROOT}/{run}/abstraction" + (f"/{supporter}/{seeker}" if supporter else "")


def move(run: str, seeker: str | None = None) -> str:
    return f"{ROOT}/{run}/move" + (f"/{seeker}" if seeker else "")


def kind_path(seeker: str | None = None) -> str:
    """The key suffix of :func:`path` (what a robot publishes under ``commap/<run>/``)."""
    return "path" + (f"/{seeker}" if seeker else "")


def kind_abstraction(supporter: str | None = None, seeker: str | None = None) -> str:
    """The key suffix of :func:`abstraction`."""
    return "abstraction" + (f"/{supporter}/{seeker}" if supporter else "")


def kind_move(seeker: str | None = None) -> str:
    """The key suffix of :func:`move`."""
    return "move" + (f"/{seeker}" if seeker else "")


def kind_of(key: str) -> str:
    """What a key carries: the segment after ``commap/<run>/`` (``path``, ``abstraction``, ...);
    a key suffix (``abstraction/supporter/1/seeker/0``) is read the same way."""
    parts = key.split("/")
    if parts[0] == ROOT and len(parts) > 2:
        parts = parts[2:]
    return parts[0]


def fly(run: str) -> str:
    return f"{ROOT}/{run}/fly"


def end(run: str) -> str:
    return f"{ROOT}/{run}/end"


def abort(run: str) -> str:
    return f"{ROOT}/{run}/abort"


def report(run: str, role: str) -> str:
    return f"{ROOT}/{run}/report/{role}"


BIT_PACKED_TOPICS = ("path", "abstraction")


def encoding_of(key: str) -> str:
    """The MCAP ``message_encoding`` of the channel recording ``key``."""
    return BITS_ENCODING if kind_of(key) in BIT_PACKED_TOPICS else SIM_ENCODING


# ---- the tick tag (a Zenoh attachment on path and abstraction; docs/protocol.md, "Outages") ----
TAGGED_TOPICS = ("path", "abstraction")
TICK_TAG_BYTES = 4


def tick_tag(tick: int) -> bytes:
    """The attachment naming the tick of a path or abstraction (4 bytes, big-endian)."""
    return int(tick).to_bytes(TICK_TAG_BYTES, "big")


def read_tick_tag(tag: bytes | None) -> int | None:
    """The tick of a tag, or None when there is none or it is not 4 bytes (then untagged)."""
    if tag is None or len(tag) != TICK_TAG_BYTES:
        return None
    return int.from_bytes(tag, "big")
