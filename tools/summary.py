"""The run summary ``commap demo`` / ``commap world`` print and ``commap info`` reproduces."""

from __future__ import annotations

ZENOH_FRAMING_BYTES = 16  # measured on loopback per unbatched small message (DESIGN.md §5)


def framing_messages(steps: int, abstractions: int) -> int:
    """Link crossings of a run: sense + move per tick; per abstraction tick the Supporter's
    sense, and the path and the abstraction twice each (robot → router → robot)."""
    return 2 * steps + 5 * abstractions


def summary_lines(
    head: str,
    cost: float,
    abstractions: int,
    paper_bits: int,
    payload_bytes: int,
    path_bits: int,
    path_bytes: int,
    fi_bits: int,
    steps: int,
    tcp: dict[str, dict[str, int]],
) -> list[str]:
    """The summary lines of one run (``head`` says how it ended)."""
    lines = [
        f"{head}; accumulated cost {cost:.3f}",
        f"supporter → seeker: {abstractions} abstractions, {paper_bits} paper bits (Σ n_θ), "
        f"{payload_bytes} payload bytes",
        f"seeker → supporter: {path_bits} path bits, {path_bytes} payload bytes",
    ]
    if fi_bits:
        lines.append(
            f"r_bits {paper_bits / fi_bits:.3f} (FI would have sent {fi_bits} bits on this run)"
        )
    n = framing_messages(steps, abstractions)
    lines.append(
        f"zenoh framing estimate: ~{ZENOH_FRAMING_BYTES} B x {n} link crossings = "
        f"{ZENOH_FRAMING_BYTES * n} B"
    )
    lines.append(
        "(a Sense and a Move cross one link, a Path and an Abstraction two: robot → the "
        "world's router → robot; the recording holds each message once)"
    )
    for role, counters in sorted(tcp.items()):
        if counters:
            lines.append(
                f"measured TCP ({role}, from ss): sent {counters.get('bytes_sent', 0)} B, "
                f"received {counters.get('bytes_received', 0)} B over {counters.get('connections', 0)} connection(s)"
            )
    return lines
