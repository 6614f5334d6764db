"""The robot runtime's inbox and serve loop, without a network (fake channels and nodes)."""

from __future__ import annotations

import queue
import time
from dataclasses import dataclass, field

from protocol import control
from tools.runtime.greeting import Greeter
from tools.runtime.robot import EXIT_ERROR, EXIT_OK, Inbox, _serve


@dataclass
class Payload:
    data: bytes

    def to_bytes(self) -> bytes:
        return self.data


@dataclass
class Sample:
    payload: Payload


@dataclass
class Channel:
    """A Zenoh FIFO channel's try_recv, over a list."""

    items: list[bytes] = field(default_factory=list)

    def try_recv(self) -> Sample | None:
        return Sample(Payload(self.items.pop(0))) if self.items else None


def inbox_with(**channels: Channel) -> tuple[Inbox, queue.Queue[tuple[str, object]]]:
    events: queue.Queue[tuple[str, object]] = queue.Queue()
    inbox = Inbox(events)
    inbox.channels = list(channels.items())  # type: ignore[arg-type]
    return inbox, events


def no_idle() -> bool:
    return False


def test_control_first_then_channels_in_order() -> None:
    a, b = Channel([b"a1", b"a2"]), Channel([b"b1"])
    inbox, events = inbox_with(a=a, b=b)
    events.put(("abort", b"x"))
    got = [inbox.next(no_idle, 1.0) for _ in range(4)]
    assert got == [
        ("abort", b"x", None),
        ("a", b"a1", None),
        ("a", b"a2", None),
        ("b", b"b1", None),
    ]


def test_idle_work_runs_until_a_message_comes() -> None:
    """One unit of idle work per empty poll; the message is taken right after the unit during
    which it arrived, and the rest of the work waits for the next call."""
    ch = Channel()
    inbox, _ = inbox_with(path=ch)
    units: list[int] = []

    def idle() -> bool:
        units.append(len(units))
        if len(units) == 3:
            ch.items.append(b"p")  # arrives during the third unit
        return len(units) < 10

    assert inbox.next(idle, 5.0) == ("path", b"p", None)
    assert len(units) == 3
    assert inbox.next(lambda: False, 0.01) is None  # nothing left: times out


def test_times_out_when_nothing_comes() -> None:
    inbox, _ = inbox_with(path=Channel())
    t0 = time.monotonic()
    assert inbox.next(no_idle, 0.2) is None
    assert time.monotonic() - t0 >= 0.2


class FailingNode:
    role, inputs = "supporter", ("path",)

    out_tick = -1

    def on_message(
        self, topic: str, payload: bytes, tick: int | None = None
    ) -> list[tuple[str, bytes]]:
        return []

    def idle(self) -> bool:
        raise ValueError("a bug in speculation")


class QuietNode(FailingNode):
    def idle(self) -> bool:
        return False


class _Probe:
    """A world's router that never answers: the test's world speaks only through the inbox."""

    answered = 0.0

    def maybe_send(self, quiet_since: float) -> None:
        pass


def _world() -> tuple[float, Greeter, _Probe]:
    """_serve's peer timeout, greeter and probe for a world that is there (60 s, as the CLI)."""
    return 60.0, Greeter("supporter", None, queue.Queue(), lambda line: None), _Probe()


def test_failing_idle_work_aborts_the_run() -> None:
    """An error in idle work is a bug: the robot publishes an abort naming it and exits 1."""
    inbox, _ = inbox_with(path=Channel())
    sent: list[tuple[str, bytes]] = []
    code = _serve("supporter", FailingNode(), inbox, lambda k, p, t: sent.append((k, p)), *_world())
    assert code == EXIT_ERROR
    ((key, payload),) = sent
    abort = control.decode(payload)
    assert key == "abort" and isinstance(abort, control.Abort)
    assert "idle work" in abort.reason and "a bug in speculation" in abort.reason


def test_end_reports_and_exits_0() -> None:
    inbox, events = inbox_with(path=Channel())
    events.put(("end", b""))
    sent: list[tuple[str, bytes]] = []
    publish = lambda k, p, t: sent.append((k, p))  # noqa: E731
    assert _serve("supporter", QuietNode(), inbox, publish, *_world()) == EXIT_OK
    assert [k for k, _ in sent] == ["report/supporter"]
