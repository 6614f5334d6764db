"""Recordings for the tests of the offline tools, made in this process (no Zenoh), and edits.

:func:`make_recording` runs the lockstep loop with both agents in-process and records, with the
world's own :class:`world.recorder.Recorder`, the keys and bytes a distributed run records
(``world/node.py``): the Hellos, then per tick the two Senses, the Path, the Abstraction and the
Move, then the End and the Reports, and the summary metadata. The integration tests check the
same tools on recordings of the real three processes.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from protocol import control, keys
from tools.experiments.inprocess import InProcessRobots
from world.episode import (
    Ahead,
    Episode,
    Exchange,
    PairRobots,
    Window,
    fi_equivalent_bits,
    lockstep,
    run_config,
)
from world.mapsource import build_map
from world.node import summary_metadata
from world.recorder import Recorder
from world.scenario import Scenario, load_scenario

from .procs import SMALL_SCENARIO

RUN = "t1"
SMALL = SMALL_SCENARIO
# what tools.runtime.tcpstats reads from the kernel (every counter), above the recorded traffic
# of the small runs (tools.recording.evidence checks both)
REPORTS = {
    "seeker": {
        "bytes_sent": 24321,
        "bytes_acked": 24321,
        "bytes_received": 98765,
        "segs_out": 310,
        "segs_in": 330,
        "connections": 1,
    },
    "supporter": {
        "bytes_sent": 12345,
        "bytes_acked": 12345,
        "bytes_received": 56789,
        "segs_out": 150,
        "segs_in": 170,
        "connections": 1,
    },
}


def small_scenario(tmp: Path) -> Scenario:
    p = tmp / "small.toml"
    p.write_text(SMALL)
    return load_scenario(p)


# the world's recorder cuts a chunk every FLUSH_PERIOD_S of wall time; an in-process episode can
# end within one period (a fast machine, a fast decoder), so the helper also cuts one every
# FLUSH_TICKS ticks: recordings with several chunks whatever the machine's speed
FLUSH_TICKS = 20


class _Recording(PairRobots):
    """Records what the world would: the Supporter's next Sense right after its abstraction."""

    def __init__(self, robots: InProcessRobots, rec: Recorder) -> None:
        self.robots, self.rec = robots, rec
        self.sensed_ahead = -1

    def pair_step(
        self, tick: int, seeker: Window, supporter: Window | None, ahead: Ahead | None = None
    ) -> Exchange:
        r = self.rec
        r.record(
            keys.sense(RUN, "seeker"),
            control.encode(control.Sense(tick, seeker.pos, tuple(seeker.values))),
        )
        if supporter is not None and self.sensed_ahead != tick:
            sense = control.Sense(tick, supporter.pos, tuple(supporter.values))
            r.record(keys.sense(RUN, "supporter"), control.encode(sense))
        ex = self.robots.step(tick, {0: seeker}, {} if supporter is None else {0: supporter}, {})
        if ex.path is not None and ex.abstraction is not None:
            r.record(keys.path(RUN), ex.path)
            r.record(keys.abstraction(RUN), ex.abstraction)
            if ex.fly is not None:  # the scout route: its next cell, then the Sense there
                r.record(keys.fly(RUN), ex.fly)
                if ahead is not None and not isinstance(ahead, Window):
                    ahead = ahead(ex.fly)
            if isinstance(ahead, Window):
                early = control.Sense(tick + 1, ahead.pos, tuple(ahead.values))
                r.record(keys.sense(RUN, "supporter"), control.encode(early))
                self.sensed_ahead = tick + 1
        r.record(keys.move(RUN), control.encode(control.Move(tick, ex.move)))
        if tick and tick % FLUSH_TICKS == 0:
            r.flush()
        return ex


def make_recording(path: Path, scen: Scenario, mode: str = "as") -> tuple[Episode, int]:
    """Record one in-process episode to ``path``; returns it and FI's bits on its trail."""
    cfg = run_config(scen, mode)
    meta = {
        "run_id": RUN,
        "mode": mode,
        "protocol_version": str(control.PROTOCOL_VERSION),
        "scenario": json.dumps(dataclasses.asdict(scen)),
        "commap": "test",
    }
    rec = Recorder(path, meta, np.asarray(build_map(scen.map)))
    roles = ("seeker",) if mode == "u" else ("supporter", "seeker")
    for role in roles:
        rec.record(keys.hello(RUN, role), control.encode(control.Hello(RUN, role, cfg)))
    ep = lockstep(scen, cfg, _Recording(InProcessRobots(cfg), rec))
    rec.record(
        keys.end(RUN), control.encode(control.End(ep.steps - 1, ep.reached, ep.steps, ep.cost))
    )
    reports = {r: REPORTS[r] for r in roles}
    for role in roles:
        rec.record(keys.report(RUN, role), control.encode(control.Report(role, reports[role])))
    fi = fi_equivalent_bits(cfg, ep.trail, ep.messages, supporter=ep.supporter_trail)
    rec.add_metadata("summary", {**summary_metadata(ep, reports), "fi_equivalent_bits": fi})
    rec.finish()
    return ep, fi


Edit = Callable[[int, str, bytes], bytes | None]  # (index, topic, data) -> new data, None = drop


def rewrite(
    src: Path,
    dst: Path,
    edit: Edit = lambda i, topic, data: data,
    metadata: Callable[[str, dict[str, str]], dict[str, str]] = lambda name, d: d,
) -> None:
    """Copy a recording with the standard reader and writer, editing messages or metadata."""
    with open(src, "rb") as fh, open(dst, "wb") as out:
        reader = make_reader(fh)
        header = reader.get_header()
        w = Writer(out, use_chunking=False, compression=CompressionType.NONE)
        w.start(profile=header.profile, library=header.library)
        for m in reader.iter_metadata():
            w.add_metadata(m.name, metadata(m.name, dict(m.metadata)))
        for a in reader.iter_attachments():
            w.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
        channels: dict[str, int] = {}
        for i, (_, ch, msg) in enumerate(reader.iter_messages(log_time_order=False)):
            data = edit(i, ch.topic, msg.data)
            if data is None:
                continue
            if ch.topic not in channels:
                channels[ch.topic] = w.register_channel(ch.topic, ch.message_encoding, 0)
            w.add_message(channels[ch.topic], msg.log_time, data, msg.publish_time, msg.sequence)
        w.finish()
