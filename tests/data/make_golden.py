"""Write the golden wire vectors in ``tests/data/golden/`` (run once; the output is committed).

    .venv/bin/python tests/data/make_golden.py

Each case is one JSON file: the context a decoder needs, the payload as hex and the expected
decoding. ``tests/test_golden.py`` never regenerates them: it decodes the committed bytes, compares
with the committed expectation and re-encodes. Regenerate only when the protocol version changes,
and say so in ``docs/protocol.md``.

Layout of a file::

    {"case": name, "message": "abstraction" | "cells" | "path" | "sim" | "reject",
     "description": text, "context": {...}, "hex": "..." (or "hex_segments": [[hex, times], ...]),
     "bits": bits before padding (bit-packed messages), "expected": {...}}
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import msgpack
import numpy as np

from protocol import control
from protocol.bits import BitWriter
from protocol.codebook import Codebook, full_resolution, load_codebook, with_nothing
from protocol.config import RunConfig, SeekerSpec
from protocol.messages import (
    MAX_PATH_MOVES,
    Abstraction,
    encode_abstraction,
    encode_path,
)
from protocol.messages import (
    Path as PathMessage,
)
from protocol.quantize import quantize
from protocol.window import window_cells

OUT = Path(__file__).resolve().parent / "golden"
SHAPE = (12, 12)
# a fixed map of multiples of 1/8 (exact in JSON); drawn once, written into every case
MAP = (np.random.default_rng(20240603).integers(0, 9, size=SHAPE) / 8.0).tolist()


def _cells(flat: np.ndarray, shape: tuple[int, int]) -> list[list[int]]:
    return [[int(i) // shape[1], int(i) % shape[1]] for i in flat]


def _known(cells: list[list[int]], shape: tuple[int, int]) -> np.ndarray:
    known = np.zeros(shape[0] * shape[1], dtype=bool)
    for r, c in cells:
        known[r * shape[1] + c] = True
    return known


def abstraction_case(
    name: str,
    description: str,
    codebook: Codebook,
    codebook_name: str,
    theta: int,
    center: tuple[int, int],
    known_cells: list[list[int]],
    n_m: int = 12,
    shape: tuple[int, int] = SHAPE,
    truth: list[list[float]] = MAP,
) -> dict[str, Any]:
    """An Abstraction (or, for the full-resolution codebook, a Cells message) and its decoding."""
    flat = np.asarray(truth, dtype=np.float64).ravel()
    blocks = codebook.sent_blocks(theta, center, shape, _known(known_cells, shape))
    means = [float(flat[b].mean()) for b in blocks]
    levels = [int(q) for q in quantize(np.asarray(means), n_m)]
    n_i = codebook.index_bits
    payload, bits = encode_abstraction(Abstraction(theta, tuple(levels)), n_i, n_m, len(codebook))
    return {
        "case": name,
        "message": "cells" if codebook_name == "full_resolution" else "abstraction",
        "description": description,
        "context": {
            "codebook": codebook_name,
            "window": codebook.window,
            "n_i": n_i,
            "n_m": n_m,
            "n_templates": len(codebook),
            "shape": list(shape),
            "center": list(center),
            "known": known_cells,
            "map": truth,
        },
        "hex": payload.hex(),
        "bits": bits,
        "expected": {
            "theta": theta,
            "template": codebook.templates[theta].name,
            "k": len(blocks),
            "levels": levels,
            "blocks": [_cells(b, shape) for b in blocks],
            "means": means,
        },
    }


def path_case(
    name: str, description: str, shape: tuple[int, int], start: tuple[int, int], moves: list[int]
) -> dict[str, Any]:
    payload, bits = encode_path(PathMessage(start, tuple(moves)), shape)
    return {
        "case": name,
        "message": "path",
        "description": description,
        "context": {"shape": list(shape)},
        "hex": payload.hex(),
        "bits": bits,
        "expected": {"start": list(start), "moves": moves},
    }


def path_max_case() -> dict[str, Any]:
    """MAX_PATH_MOVES moves, stored as repeated segments (the test expands them)."""
    shape, start = (256, 256), (10, 10)
    pattern = [1, 3, 0, 2]  # DOWN RIGHT UP LEFT: a 4-move loop that stays inside the map
    reps, tail = divmod(MAX_PATH_MOVES, len(pattern))
    moves = pattern * reps + pattern[:tail]
    payload, bits = encode_path(PathMessage(start, tuple(moves)), shape)
    head = 4  # 8 + 8 + 16 header bits: the moves start on a byte boundary
    body = payload[head:-1]
    assert body == bytes([body[0]]) * len(body) and len(body) == reps
    return {
        "case": "path_max",
        "message": "path",
        "description": f"the longest path, MAX_PATH_MOVES = {MAX_PATH_MOVES} moves, on a 256x256 map",
        "context": {"shape": list(shape)},
        "hex_segments": [
            [payload[:head].hex(), 1],
            [body[:1].hex(), reps],
            [payload[-1:].hex(), 1],
        ],
        "bits": bits,
        "expected": {
            "start": list(start),
            "moves_segments": [[pattern, reps], [pattern[:tail], 1]],
        },
    }


def sim_case(name: str, description: str, m: control.SimMessage, **context: Any) -> dict[str, Any]:
    payload = control.encode(m)
    return {
        "case": name,
        "message": "sim",
        "description": description,
        "context": context,
        "hex": payload.hex(),
        "expected": msgpack.unpackb(payload, raw=False),
    }


def reject_case(
    name: str, description: str, payload: bytes, decoder: str, context: dict[str, Any], error: str
) -> dict[str, Any]:
    return {
        "case": name,
        "message": "reject",
        "description": description,
        "context": {"decoder": decoder, **context},
        "hex": payload.hex(),
        "expected": {"error": error},
    }


def _raw_path() -> bytes:
    """Start (1, 0) on a 20x37 map, then UP, UP: bytes no encoder would produce."""
    w = BitWriter()
    for value, width in ((1, 5), (0, 6), (2, 16), (0, 2), (0, 2)):
        w.write(value, width)
    return w.to_bytes()


def sense_case(
    name: str, description: str, tick: int, pos: tuple[int, int], window: int
) -> dict[str, Any]:
    cells = window_cells(pos, window, SHAPE)
    values = tuple(float(v) for v in np.asarray(MAP).ravel()[cells])
    return sim_case(
        name, description, control.Sense(tick, pos, values), shape=list(SHAPE), window=window
    )


def hello_config() -> RunConfig:
    route = tuple((5, c) for c in range(9, 4, -1))  # five cells, moving LEFT
    return RunConfig(
        shape=SHAPE, mode="as", seeker_start=(1, 1), goal=(10, 10), seeker_window=3,
        supporter_route=route, supporter_window=7, a=0.025, epsilon=0.501, sigma=3.33,
        n_m=12, lambda0=0.001, codebook=load_codebook("default"),
    )  # fmt: skip


def cases() -> list[dict[str, Any]]:
    cb, fr = load_codebook("default"), full_resolution(7)
    out = []
    for theta, t in enumerate(cb.templates):
        what = f"template {theta} ({t.name}: {t.description}) at an interior position"
        out.append(
            abstraction_case(
                f"abstraction_{theta}_{t.name}_interior", what, cb, "default", theta, (6, 6), []
            )
        )

    nothing = with_nothing(cb)
    out.append(
        abstraction_case(
            "abstraction_10_nothing_interior",
            "the nothing template of the route-aware encoder's codebook (default + nothing): "
            "no value, n_θ = n_i = 4",
            nothing,
            "default+nothing",
            10,
            (6, 6),
            [],
        )
    )

    def ab(
        name: str, what: str, theta: int, center: tuple[int, int], known: list[list[int]]
    ) -> None:
        out.append(abstraction_case(name, what, cb, "default", theta, center, known))

    def cells(
        name: str, what: str, center: tuple[int, int], known: list[list[int]], **kw: Any
    ) -> None:
        out.append(abstraction_case(name, what, fr, "full_resolution", 0, center, known, **kw))

    def window(center: tuple[int, int], size: int) -> list[list[int]]:
        return _cells(window_cells(center, size, SHAPE), SHAPE)

    everything = _cells(np.arange(SHAPE[0] * SHAPE[1]), SHAPE)
    ab(
        "abstraction_1_blocks2_corner",
        "2x2 blocks at the top-left corner: blocks outside the map "
        "are not sent, partial blocks average their in-map cells",
        1,
        (0, 0),
        [],
    )
    ab(
        "abstraction_3_rows_border",
        "rows at the bottom border: the 3 rows below the map are not sent",
        3,
        (11, 6),
        [],
    )
    ab(
        "abstraction_0_full_corner",
        "full resolution at the bottom-right corner: 16 in-map cells",
        0,
        (11, 11),
        [],
    )
    ab(
        "abstraction_5_fovea_known",
        "fovea over the Seeker's 5x5 window: the known centre 3x3 is "
        "skipped, the partly known ring blocks are sent",
        5,
        (6, 6),
        window((6, 6), 5),
    )
    ab(
        "abstraction_all_known",
        "every cell known: k = 0, the payload is theta alone (1 byte)",
        5,
        (6, 6),
        everything,
    )
    cells(
        "cells_interior",
        "FI Cells: the 49 - 9 cells the Seeker does not know, row-major",
        (6, 6),
        window((6, 7), 3),
    )
    cells("cells_border", "FI Cells with the window at the left border", (4, 1), [])
    cells(
        "cells_all_known",
        "FI Cells when the Seeker knows the whole window: an empty payload",
        (6, 6),
        window((6, 6), 7),
    )
    ties = [[1 / 6, 0.5, 5 / 6], [0.0, 1.0, 0.25], [0.75, 0.4, 0.6]]
    cells(
        "cells_rounding_n_m2",
        "n_m = 2 (levels 0..3): 1/6, 1/2, 5/6 sit on ties and round half to even (0, 2, 2)",
        (1, 1),
        [],
        n_m=2,
        shape=(3, 3),
        truth=ties,
    )

    typical = [1, 1, 3, 3, 3, 1, 1, 1, 2, 1, 3, 3, 0, 3]
    out += [
        path_case("path_empty", "no moves (the Seeker at its goal)", (20, 37), (19, 36), []),
        path_case(
            "path_typical",
            "a plan on a 20x37 map (5 + 6 coordinate bits)",
            (20, 37),
            (3, 4),
            typical,
        ),
        path_case(
            "path_border", "along the top and right borders", (30, 30), (0, 0), [3] * 29 + [1] * 29
        ),
        path_case(
            "path_one_cell_map", "a 1x1 map: coordinates still take 1 bit each", (1, 1), (0, 0), []
        ),
        path_max_case(),
    ]
    counters = {"bytes_sent": 123456, "bytes_received": 7890}
    out += [
        sim_case(
            "sim_hello",
            "hello with the default codebook",
            control.Hello("run-0", "supporter", hello_config()),
        ),
        sense_case(
            "sim_sense_interior", "a 3x3 window in the interior: 9 values, row-major", 4, (5, 5), 3
        ),
        sense_case(
            "sim_sense_corner",
            "a 7x7 window at the top-left corner: 16 in-map values",
            0,
            (0, 0),
            7,
        ),
        sim_case(
            "sim_hello_route",
            "hello of a run with the route-aware encoder (its codebook ends with the nothing "
            "template) and the paper's wall cost: the two optional config fields",
            control.Hello(
                "run-0",
                "supporter",
                dataclasses.replace(
                    hello_config(),
                    codebook=with_nothing(load_codebook("default")),
                    walls="paper",
                    method="route",
                ),
            ),
        ),
        sim_case(
            "sim_hello_scout",
            "hello of a run with the scout route at 2 cells per tick (the optional route and "
            "speed fields; the route is its start held for T_B,max = 5 ticks)",
            control.Hello(
                "run-0",
                "seeker",
                dataclasses.replace(
                    hello_config(), supporter_route=((5, 9),) * 5, route="scout", speed=2
                ),
            ),
        ),
        sim_case(
            "sim_hello_team",
            "hello to supporter/1 of a team of 2 Seekers and 2 Supporters (docs/protocol.md §14):"
            " the optional more_seekers and more_routes fields",
            control.Hello(
                "run-0",
                "supporter/1",
                dataclasses.replace(
                    hello_config(),
                    more_seekers=(SeekerSpec((10, 1), (1, 10), 5),),
                    more_routes=(((8, 2), (8, 3), (8, 4)),),
                ),
            ),
        ),
        sim_case("sim_move", "move RIGHT at tick 7", control.Move(7, 3)),
        sim_case(
            "sim_fly",
            "the scout Supporter's cell (5, 8) for tick 8, sent after its abstraction of tick 7",
            control.Fly(8, (5, 8)),
        ),
        sim_case("sim_end", "the goal reached after 42 steps", control.End(42, True, 42, 12.375)),
        sim_case(
            "sim_abort", "an abort with its reason", control.Abort("supporter liveliness lost")
        ),
        sim_case("sim_report", "a robot's OS byte counters", control.Report("seeker", counters)),
    ]
    ctx = {"n_i": 4, "n_m": 12, "n_templates": 10, "k": 0}
    bad_hello = msgpack.packb({"t": "hello", "v": 2, "run": "r", "role": "seeker", "config": {}})
    out += [
        reject_case(
            "reject_abstraction_padding", "non-zero padding", b"\x51", "abstraction", ctx, "padding"
        ),
        reject_case(
            "reject_abstraction_theta",
            "theta 12 is not in a 10-template codebook",
            b"\xc0",
            "abstraction",
            ctx,
            "outside the codebook",
        ),
        reject_case(
            "reject_abstraction_length",
            "one byte too many",
            b"\x50\x00",
            "abstraction",
            ctx,
            "expected 1 bytes",
        ),
        reject_case(
            "reject_path_leaves_map",
            "from (1, 0) UP, UP: move 1 leaves the map",
            _raw_path(),
            "path",
            {"shape": [20, 37]},
            "path move 1 (UP)",
        ),
        reject_case(
            "reject_sim_fly_tick0",
            "a fly to tick 0: tick 0's cell is the scenario's start, never flown to",
            msgpack.packb({"t": "fly", "tick": 0, "pos": [5, 9]}),
            "sim",
            {},
            "fly.tick = 0",
        ),
        reject_case(
            "reject_sim_version",
            "hello of protocol version 2",
            bad_hello,
            "sim",
            {},
            "protocol version 2",
        ),
    ]
    return out


def _dump(v: Any, depth: int = 0) -> str:
    """JSON with one line per field of the top two levels (readable diffs, compact arrays)."""
    if isinstance(v, dict) and depth < 2 and v:
        pad = " " * (depth + 1)
        items = [f"{pad}{json.dumps(k)}: {_dump(x, depth + 1)}" for k, x in v.items()]
        return "{\n" + ",\n".join(items) + "\n" + " " * depth + "}"
    return json.dumps(v, ensure_ascii=False)


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    for case in cases():
        path = OUT / f"{case['case']}.json"
        path.write_text(_dump(case) + "\n")


if __name__ == "__main__":
    main()
