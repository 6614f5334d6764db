"""What ``commap info`` prints: the figures of :class:`tools.recording.info.Info` as lines."""

from __future__ import annotations

from .. import summary
from .info import Info


def summary_lines(i: Info) -> list[str]:
    """The lines ``commap demo`` prints for a run (``tools.cli.format_summary``), from ``i``."""
    if i.reached or i.outcome == "stopped at the step cap":
        outcome = "reached the goal" if i.reached else "stopped at the step cap"
        head = f"{outcome} in {i.steps} steps"
    else:  # aborted or cut off: not a line the demo prints
        head = f"{i.outcome}, after {i.steps} steps"
    return summary.summary_lines(
        head,
        i.cost,
        i.abstractions,
        i.paper_bits,
        i.payload_bytes,
        i.path_bits,
        i.path_bytes,
        i.fi_bits,
        i.steps,
        i.tcp,
    )


def _framework_rows(i: Info) -> list[str]:
    """Σ n_θ, padded payload bits and r_bits of this run's framework, of FI and of U."""

    def row(name: str, msgs: int, bits: int, nbytes: int) -> str:
        r = f"{bits / i.fi_route_bits:.3f}" if i.fi_route_bits else "-"
        return f"  {name:<18}{msgs:>9}{bits:>9}{8 * nbytes:>14}{8 * nbytes - bits:>9}{r:>8}"

    head = f"  {'framework':<18}{'messages':>9}{'Σ n_θ':>9}{'payload bits':>14}{'padding':>9}"
    rows = [
        head + f"{'r_bits':>8}",
        row(f"{i.mode.upper()} (recorded)", i.abstractions, i.paper_bits, i.payload_bytes),
    ]
    if i.mode != "fi":
        rows.append(row("FI (same trail)", i.fi_route_messages, i.fi_route_bits, i.fi_route_bytes))
    if i.mode != "u":
        rows.append(row("U", 0, 0, 0))
    return rows


def _robot_rows(i: Info) -> list[str]:
    sends = {
        "world": "hello, sense, end",
        "seeker": "path, move, report",
        "supporter": "abstraction, report",
    }
    link = {
        "seeker": f"{i.path_bits} (paths)",
        "supporter": f"{i.paper_bits} (Σ n_θ)",
        "world": "-",
    }
    rows = [
        f"  {'robot':<10}{'publishes':<21}{'messages':>9}{'bytes':>9}  {'link bits':<16}"
        f"{'TCP sent':>9}{'received':>10}"
    ]
    for role, r in i.robots.items():
        tcp = i.tcp.get(role, {})
        sent, got = tcp.get("bytes_sent"), tcp.get("bytes_received")
        rows.append(
            f"  {role:<10}{sends[role]:<21}{r['messages']:>9}{r['bytes']:>9}  {link[role]:<16}"
            f"{'-' if sent is None else sent:>9}{'-' if got is None else got:>10}"
        )
    return rows


def _topic_rows(i: Info) -> list[str]:
    """The topics table, its first column as wide as the longest topic name."""
    w = max([len("topic"), *(len(t.topic) for t in i.topics)]) + 2
    total = sum(t.bytes for t in i.topics)
    rows = [f"  {'topic':<{w}}{'messages':>9}{'bytes':>9}{'share':>7}{'rate':>10}  encoding"]
    rows += [
        f"  {t.topic:<{w}}{t.messages:>9}{t.bytes:>9}{t.bytes / total if total else 0:>7.1%}"
        f"{f'{t.rate_hz:.1f} Hz':>10}  {t.encoding}"
        for t in i.topics
    ]
    rows.append(f"  {'all topics':<{w}}{i.messages:>9}{total:>9}")
    return rows


def format_info(i: Info) -> list[str]:
    versions = ", ".join(f"{k} {v}" for k, v in i.versions.items())
    state = "finished by its writer" if i.complete else f"NOT finished: {i.stop}"
    c = i.chunks
    ratio = c["uncompressed_bytes"] / c["compressed_bytes"] if c["compressed_bytes"] else 1.0
    atts = ", ".join(f"{a['name']} ({a['media_type']}, {a['bytes']} B)" for a in i.attachments)
    metas = ", ".join(f"{k} ({n} keys)" for k, n in i.metadata.items())
    out = [f"WARNING: {w}" for w in i.warnings]
    out += [
        f"run {i.run_id} · scenario {i.scenario} · mode {i.mode.upper()} · protocol "
        f"{i.protocol_version} · {versions}",
        f"file {i.file}: {i.file_bytes} B, {state}",
        f"  {c['count']} chunk{'' if c['count'] == 1 else 's'} ({', '.join(c['compression']) or 'none'}): "
        f"{c['uncompressed_bytes']} B of records in {c['compressed_bytes']} B ({ratio:.1f}×); "
        f"{i.crcs_checked} CRCs checked, all match",
        f"  attachments: {atts or 'none'}",
        f"  metadata: {metas or 'none'}",
    ]
    if i.selection is not None:
        sel = i.selection
        out.append(
            f"  a copy made by `commap filter` of {sel.get('source', '?')}: "
            f"{sel.get('kept', '?')} messages kept, {sel.get('dropped', '?')} dropped"
        )
    if i.partial:
        return out + [
            f"from {i.start} to {i.end} (UTC) · duration {i.duration_s:.3f} s · {i.messages} "
            "messages",
            "",
            f"{i.outcome}: not a whole run from tick 0, so no accounting here (the trail, the "
            "cost and the bits need every message from tick 0); `commap info` on the source has "
            "it, `commap cat` decodes these messages one by one",
            "",
            "topics:",
            *_topic_rows(i),
        ]
    out += [
        f"from {i.start} to {i.end} (UTC) · duration {i.duration_s:.3f} s · {i.ticks} ticks · "
        f"{i.messages} messages · {i.outcome}",
        "",
        "summary (as `commap demo` prints it; recomputed from the recorded bytes):",
        *(f"  {line}" for line in summary_lines(i)),
    ]
    if i.summary_agrees is not None:
        out.append(
            "  the writer's summary metadata agrees"
            if i.summary_agrees
            else "  WARNING: the writer's summary metadata differs from these figures"
        )
    out += ["", "topics (share: of the message bytes):", *_topic_rows(i)]
    out += ["", "supporter → seeker bits by framework, on this run's trail:", *_framework_rows(i)]
    if i.theta_histogram:
        top = max(i.theta_histogram.values())
        out += ["", f"θ histogram ({i.abstractions} abstractions):"]
        out += [
            f"  {k:<16}{v:>5}  {'█' * max(1, round(30 * v / top))}"
            for k, v in i.theta_histogram.items()
        ]
    out += ["", "by robot (payloads published; TCP bytes as the robot's kernel counted them):"]
    out += _robot_rows(i)
    out += [
        "",
        f"Path messages: {i.paths}, {i.path_bits} bits, {i.path_bytes} B "
        f"({8 * i.path_bytes - i.path_bits} padding bits)",
    ]
    return out
