"""Golden wire vectors: committed bytes beside their expected decoding (tests/data/golden/).

The files are written once by ``tests/data/make_golden.py`` and never regenerated here: each test
decodes the committed bytes, compares with the committed expectation, then re-encodes the
expectation and compares the bytes. ``docs/protocol.md`` quotes some of them; the last test checks
that every hex example on that page is the golden vector it names.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import msgpack
import numpy as np
import pytest

from protocol import control
from protocol.codebook import (
    Codebook,
    codebook_from_dict,
    full_resolution,
    load_codebook,
    with_nothing,
)
from protocol.config import RunConfig, SeekerSpec
from protocol.errors import DecodeError
from protocol.messages import (
    MAX_PATH_MOVES,
    Abstraction,
    decode_abstraction,
    decode_cells,
    decode_path,
    encode_abstraction,
    encode_cells,
    encode_path,
    path_bits,
)
from protocol.messages import Path as PathMessage
from protocol.quantize import half_step, levels, quantize

REPO = Path(__file__).resolve().parents[1]
GOLDEN = REPO / "tests" / "data" / "golden"
SPEC = REPO / "docs" / "protocol.md"
CASES = {p.stem: json.loads(p.read_text()) for p in sorted(GOLDEN.glob("*.json"))}


def _of(kind: str) -> list[str]:
    return [name for name, case in CASES.items() if case["message"] == kind]


def payload(case: dict[str, Any]) -> bytes:
    if "hex_segments" in case:
        return b"".join(bytes.fromhex(h) * times for h, times in case["hex_segments"])
    return bytes.fromhex(case["hex"])


def _codebook(ctx: dict[str, Any]) -> Codebook:
    if ctx["codebook"] == "default":
        return load_codebook("default")
    if ctx["codebook"] == "default+nothing":  # the route-aware encoder's codebook
        return with_nothing(load_codebook("default"))
    assert ctx["codebook"] == "full_resolution"
    return full_resolution(ctx["window"])


def test_the_cases_cover_the_protocol() -> None:
    names = set(CASES)
    default = load_codebook("default")
    for theta, t in enumerate(default.templates):  # every template, at an interior position
        assert f"abstraction_{theta}_{t.name}_interior" in names
    assert {"abstraction_1_blocks2_corner", "abstraction_3_rows_border", "cells_border"} <= names
    all_known = CASES["abstraction_all_known"]
    assert all_known["expected"]["k"] == 0 and len(payload(all_known)) == 1
    assert payload(CASES["cells_all_known"]) == b""
    assert {"path_empty", "path_typical", "path_max"} <= names
    sim_types = {CASES[n]["expected"]["t"] for n in _of("sim")}
    assert sim_types == {"hello", "sense", "move", "fly", "end", "abort", "report"}
    nothing = CASES["abstraction_10_nothing_interior"]  # the route-aware encoder's "send nothing"
    assert nothing["bits"] == 4 and nothing["expected"]["k"] == 0 and len(payload(nothing)) == 1
    route = control.decode(payload(CASES["sim_hello_route"]))
    assert isinstance(route, control.Hello) and route.config.method == "route"
    assert route.config.walls == "paper" and route.config.codebook.templates[-1].blocks == ()
    scout = control.decode(payload(CASES["sim_hello_scout"]))
    assert isinstance(scout, control.Hello) and (scout.config.route, scout.config.speed) == (
        "scout",
        2,
    )
    assert "route" not in CASES["sim_hello"]["expected"]["config"]  # a fixed Hello keeps its bytes
    team = control.decode(payload(CASES["sim_hello_team"]))
    assert isinstance(team, control.Hello) and team.role == "supporter/1" and team.config.team
    assert [s.start for s in team.config.seekers] == [(1, 1), (10, 1)]
    assert team.config.routes[1] == ((8, 2), (8, 3), (8, 4))
    # a pair's hello has neither team field: its bytes are those of a hello before teams
    assert "more_seekers" not in CASES["sim_hello"]["expected"]["config"]


@pytest.mark.parametrize("name", _of("abstraction") + _of("cells"))
def test_abstraction_vector(name: str) -> None:
    case = CASES[name]
    ctx, exp, data = case["context"], case["expected"], payload(case)
    cb = _codebook(ctx)
    shape, center, n_i, n_m = tuple(ctx["shape"]), tuple(ctx["center"]), ctx["n_i"], ctx["n_m"]
    assert (n_i, ctx["n_templates"]) == (cb.index_bits, len(cb))
    known = np.zeros(shape[0] * shape[1], dtype=bool)
    for r, c in ctx["known"]:
        known[r * shape[1] + c] = True

    def k_of(theta: int) -> int:
        return len(cb.sent_blocks(theta, center, shape, known))

    m = decode_abstraction(data, n_i, n_m, len(cb), k_of)
    assert m == Abstraction(exp["theta"], tuple(exp["levels"]))
    assert cb.templates[m.theta].name == exp["template"]
    # the size law: n_θ = k_θ·n_m + n_i bits, ceil(n_θ / 8) bytes
    assert case["bits"] == exp["k"] * n_m + n_i and len(data) == math.ceil(case["bits"] / 8)
    # the blocks sent, in template order, and their levels: the quantized means of the map
    blocks = cb.sent_blocks(m.theta, center, shape, known)
    assert [[[int(i) // shape[1], int(i) % shape[1]] for i in b] for b in blocks] == exp["blocks"]
    truth = np.asarray(ctx["map"], dtype=np.float64).ravel()
    means = np.array([truth[b].mean() for b in blocks])
    assert means.tolist() == exp["means"]
    assert quantize(means, n_m).tolist() == exp["levels"]
    # the decoder's interval; a tie sits on its boundary, up to float rounding
    error = np.abs(means - np.asarray(exp["levels"]) / levels(n_m))
    assert np.all(error <= half_step(n_m) + 1e-12)
    assert encode_abstraction(m, n_i, n_m, len(cb)) == (data, case["bits"])
    if case["message"] == "cells":
        assert decode_cells(data, n_m, exp["k"]) == m.levels
        assert encode_cells(m.levels, n_m) == (data, case["bits"])


def _moves(exp: dict[str, Any]) -> list[int]:
    if "moves_segments" in exp:
        return [mv for pattern, times in exp["moves_segments"] for mv in pattern * times]
    return list(exp["moves"])


@pytest.mark.parametrize("name", _of("path"))
def test_path_vector(name: str) -> None:
    case = CASES[name]
    shape, data = tuple(case["context"]["shape"]), payload(case)
    expected = PathMessage(tuple(case["expected"]["start"]), tuple(_moves(case["expected"])))
    assert decode_path(data, shape) == expected
    assert encode_path(expected, shape) == (data, case["bits"])
    assert path_bits(expected, shape) == case["bits"] and len(data) == math.ceil(case["bits"] / 8)


def test_the_longest_path_is_golden() -> None:
    assert len(_moves(CASES["path_max"]["expected"])) == MAX_PATH_MOVES


def _message(doc: dict[str, Any]) -> control.SimMessage:
    """The message a golden document describes, built field by field (independently of decode)."""
    kind = doc["t"]
    if kind == "hello":
        c = doc["config"]
        cfg = RunConfig(
            shape=tuple(c["shape"]), mode=c["mode"], seeker_start=tuple(c["seeker_start"]),
            goal=tuple(c["goal"]), seeker_window=c["seeker_window"],
            supporter_route=tuple(tuple(p) for p in c["supporter_route"]),
            supporter_window=c["supporter_window"], a=c["a"], epsilon=c["epsilon"],
            sigma=c["sigma"], n_m=c["n_m"], lambda0=c["lambda0"],
            codebook=codebook_from_dict(c["codebook"]),
            walls=c.get("walls", "measured"), method=c.get("method", "paper"),
            route=c.get("route", "fixed"), speed=c.get("speed", 1),
            more_seekers=tuple(
                SeekerSpec(tuple(s["start"]), tuple(s["goal"]), s["window"])
                for s in c.get("more_seekers", [])
            ),
            more_routes=tuple(
                tuple(tuple(p) for p in r) for r in c.get("more_routes", [])
            ),
        )  # fmt: skip
        return control.Hello(doc["run"], doc["role"], cfg, doc["v"])
    if kind == "sense":
        return control.Sense(doc["tick"], tuple(doc["pos"]), tuple(doc["values"]))
    if kind == "move":
        return control.Move(doc["tick"], doc["move"])
    if kind == "fly":
        return control.Fly(doc["tick"], tuple(doc["pos"]))
    if kind == "end":
        return control.End(doc["tick"], doc["reached"], doc["steps"], doc["cost"])
    if kind == "abort":
        return control.Abort(doc["reason"])
    assert kind == "report"
    return control.Report(doc["role"], doc["tcp"])


@pytest.mark.parametrize("name", _of("sim"))
def test_sim_vector(name: str) -> None:
    case = CASES[name]
    data, ctx = payload(case), case["context"]
    assert msgpack.unpackb(data, raw=False) == case["expected"]
    expected = _message(case["expected"])
    window = {"shape": tuple(ctx["shape"]), "window": ctx["window"]} if "window" in ctx else {}
    assert control.decode(data, **window) == expected
    assert control.encode(expected) == data


def test_golden_hello_carries_the_default_codebook() -> None:
    m = control.decode(payload(CASES["sim_hello"]))
    assert isinstance(m, control.Hello) and m.config.codebook == load_codebook("default")


@pytest.mark.parametrize("name", _of("reject"))
def test_reject_vector(name: str) -> None:
    case = CASES[name]
    ctx, data = case["context"], payload(case)
    with pytest.raises(DecodeError, match=re.escape(case["expected"]["error"])):
        if ctx["decoder"] == "abstraction":
            decode_abstraction(
                data, ctx["n_i"], ctx["n_m"], ctx["n_templates"], lambda _t: ctx["k"]
            )
        elif ctx["decoder"] == "path":
            decode_path(data, tuple(ctx["shape"]))
        else:
            control.decode(data)


# "Golden vector `name.json` (text without a code fence):" then a ```text block whose "hex" line
# quotes the payload
_EXAMPLE = re.compile(
    r"Golden vector `([a-z0-9_]+)\.json`(?:(?!```|Golden vector).)*```text\n(.*?)```", re.S
)


def test_the_specification_quotes_the_golden_vectors() -> None:
    examples = _EXAMPLE.findall(SPEC.read_text())
    assert len(examples) >= 8
    for name, block in examples:
        hex_line = next(line for line in block.splitlines() if line.startswith("hex"))
        quoted = bytes.fromhex(hex_line.removeprefix("hex").split("#")[0].replace(" ", ""))
        assert quoted == payload(CASES[name]), name
