"""Compact storage of poses records: every record comes back exactly as it was logged."""

from __future__ import annotations

import itertools
import json
import math
import random
import sqlite3
import zlib

import pytest

from patriot.board.codec import (
    KEYFRAME_EVERY,
    BlockMember,
    block_index,
    block_members,
    decode_block,
    decode_delta,
    delta_body,
    encode_delta,
    pack,
    pack_block,
    pack_delta,
    record_text,
    unpack,
    unpack_delta,
)
from patriot.board.log_blocks import CODEC_BLOCK, CODEC_DELTA, CODEC_KEYFRAME, CODEC_PACKED_DELTA
from patriot.board.store import EventStore
from tests.board.conftest import pose, record

ODD_NUMBERS = [0.0, -0.0, 1e-300, -1e300, 0.1 + 0.2, 1 / 3, 2**53 + 1.0, 5e-324, 123456.789012345678]


def _identical(a, b) -> bool:
    """Equal, with the same types, floats bit for bit: the reference for "exact"."""
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True) and _bits(a) == _bits(b)


def _bits(value):
    if isinstance(value, float):
        return ("f", value.hex())
    if isinstance(value, dict):
        return {k: _bits(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_bits(v) for v in value]
    return (type(value).__name__, value)


def _random_record(rng: random.Random, frame: int, ids: list[str]) -> dict:
    """A record with random assets drawn from ``ids`` (some left out, order shuffled), numbers at
    tracker precision, odd floats, and optional fields that come and go."""
    present = [i for i in ids if rng.random() < 0.85]
    rng.shuffle(present) if rng.random() < 0.2 else None
    assets = []
    for asset_id in present:
        number = rng.choice(
            [round(rng.uniform(-300, 300), 4), rng.uniform(-300, 300), rng.choice(ODD_NUMBERS)]
        )
        asset = {
            "id": asset_id,
            "class": rng.choice(["fa18", "person", "tow_tractor"]),
            "x": number,
            "y": round(rng.uniform(-40, 40), rng.choice([0, 2, 4, 7])),
            "yaw_deg": rng.choice([None, round(rng.uniform(-180, 180), 4), -0.0]),
            "confidence": rng.choice([1.0, 0.99, round(rng.random(), 4), 1]),
            "state": rng.choice(["confirmed", "coasting", None]),
            "predicted": rng.choice([True, False, None, 0]),
            "last_seen_t": rng.choice([None, frame * 0.1, round(frame * 0.1, 6)]),
        }
        if rng.random() < 0.3:
            asset["wings"] = rng.choice(["spread", "folded"])
        assets.append(asset)
    body = {"frame": frame + rng.choice([0, 1, 1, 1, 7]), "t": frame * 0.1, "camera": None, "assets": assets}
    if rng.random() < 0.7:
        body["capture_t"] = 1.7e9 + frame * 0.1 + rng.random()
        cameras = rng.choice([2, 3])
        body["cameras"] = [
            {
                "name": f"cam{c}",
                "stale": rng.random() < 0.2,
                "age_s": rng.choice([None, round(rng.random(), 3)]),
            }
            for c in range(cameras)
        ]
    if rng.random() < 0.1:
        body["camera"] = "pano_1"
    return body


@pytest.mark.parametrize("seed", range(8))
def test_random_records_round_trip_bit_for_bit(seed):
    rng = random.Random(seed)
    ids = [f"T{i}" for i in range(12)]
    previous = _random_record(rng, 0, ids)
    for frame in range(1, 120):
        current = _random_record(rng, frame, ids)
        delta = encode_delta(previous, current)
        for stored in (unpack(pack(delta)), unpack_delta(pack_delta(delta))):  # both stored forms
            assert _identical(stored, delta)
            assert _identical(decode_delta(stored, previous), current), (previous, current)
        previous = current


def test_packed_columns_keep_integers_of_every_width():
    column = [4, 0, 1, -1, 127, -128, 128, -32769, 2**31, -(2**63) + 1, 2**63 - 1]
    delta = {"f": {"frame": [0, 1]}, "ids": ["T1", "T2"], "a": {"x": column, "y": [2, [1.5], 3, []]}}
    assert _identical(unpack_delta(pack_delta(delta)), delta)
    small = {"a": {"x": [4, *range(-100, 100)]}}  # a byte a number, where JSON text takes up to five
    assert len(zlib.decompress(pack_delta(small))) < len(json.dumps(small)) / 2


def test_an_unchanged_record_is_a_tiny_delta():
    body = record(0, 0.0, pose("T1", 100.25, 3.5), pose("T2", 200.0, -7.125))
    later = record(0, 0.0, pose("T1", 100.25, 3.5), pose("T2", 200.0, -7.125))
    assert encode_delta(body, later) == {}
    moved = record(1, 0.1, pose("T1", 100.2501, 3.5), pose("T2", 200.0, -7.125))
    assert encode_delta(body, moved) == {"f": {"frame": [0, 1], "t": [1, 1]}, "a": {"x": [4, 1, 0]}}


def test_the_store_gives_back_every_record_across_keyframes(tmp_path):
    """More than two keyframe intervals of records, read whole, from the middle and singly."""
    rng = random.Random(7)
    store = EventStore(tmp_path / "board.sqlite3")
    run = store.add_run("r1", started_wall=1.7e9).key
    ids = [f"T{i}" for i in range(8)]
    logged = []
    for frame in range(2 * KEYFRAME_EVERY + 30):
        body = _random_record(rng, frame, ids)  # the store keeps any JSON record
        logged.append((store.append("poses", body, t=body["t"], run=run), body))
        if frame % 37 == 0:
            store.append("label", {"id": "T1", "side_number": str(frame)}, t=body["t"], run=run)
    rows = store._db.execute("SELECT codec, span FROM events WHERE kind = 'poses' ORDER BY seq").fetchall()
    # two finished keyframe intervals folded into blocks, the third still a keyframe and its deltas
    assert (
        rows == [(CODEC_BLOCK, KEYFRAME_EVERY)] * 2 + [(CODEC_KEYFRAME, 1)] + [(CODEC_PACKED_DELTA, 1)] * 29
    )
    assert len(store) == len(logged) + 7 and store.extent(run).records == len(logged)
    poses = [e for e in store.events(run) if e.kind == "poses"]
    assert all(
        _identical(e.payload, body) and e.seq == seq for e, (seq, body) in zip(poses, logged, strict=True)
    )
    middle = logged[KEYFRAME_EVERY + 17][0]
    tail = [e for e in store.events(run, after_seq=middle) if e.kind == "poses"]
    assert [e.seq for e in tail] == [seq for seq, _ in logged if seq > middle]
    assert all(
        _identical(e.payload, body) for e, (_, body) in zip(tail, logged[KEYFRAME_EVERY + 18 :], strict=True)
    )
    for seq, body in (logged[-5], logged[KEYFRAME_EVERY - 1], logged[KEYFRAME_EVERY + 42]):
        (only,) = store.events(run, after_seq=seq - 1, until_seq=seq)  # in the open interval, in a block
        assert _identical(only.payload, body)
    for seq, body in logged[40:45]:  # the last event up to a record's time, inside a block
        later_labels = [e.seq for e in store.events(run) if e.kind == "label" and e.t <= body["t"]]
        assert store.last_seq_at(run, body["t"]) == max([seq, *later_labels])
    store.close()
    reopened = EventStore(tmp_path / "board.sqlite3")  # the next record after a restart: still exact
    body = _random_record(rng, 999, ids)
    seq = reopened.append("poses", body, t=body["t"], run=run)
    (again,) = reopened.events(run, after_seq=seq - 1)
    assert _identical(again.payload, body)
    reopened.close()


def test_odd_floats_are_kept_not_approximated():
    previous = record(0, 0.0, pose("T1", 0.1 + 0.2, 1.0))
    for value in ODD_NUMBERS:
        current = record(1, 0.1, pose("T1", value, 1.0))
        decoded = decode_delta(encode_delta(previous, current), previous)["assets"][0]["x"]
        assert decoded.hex() == value.hex() and math.copysign(1, decoded) == math.copysign(1, value)


def test_deltas_stored_as_json_by_an_older_board_still_read(tmp_path):
    path = tmp_path / "board.sqlite3"
    store = EventStore(path)
    run = store.add_run("r1", started_wall=1.7e9).key
    rng = random.Random(3)
    logged = [_random_record(rng, frame, [f"T{i}" for i in range(6)]) for frame in range(40)]
    for body in logged:
        store.append("poses", body, t=body["t"], run=run)
    rows = store._db.execute(
        "SELECT seq, payload FROM events WHERE codec = ?", (CODEC_PACKED_DELTA,)
    ).fetchall()
    with store._db:  # rewrite as the JSON deltas an older board wrote
        for seq, blob in rows:
            store._db.execute(
                "UPDATE events SET codec = ?, payload = ? WHERE seq = ?",
                (CODEC_DELTA, pack(unpack_delta(blob)), seq),
            )
    store.close()
    reopened = EventStore(path)
    assert len(rows) == len(logged) - 1
    assert all(_identical(e.payload, body) for e, body in zip(reopened.events(run), logged, strict=True))
    reopened.close()


def test_blocks_of_interleaved_runs_read_back_in_log_order(tmp_path):
    """Two runs fed in turns, with labels between: their blocks' records interleave in seq."""
    rng = random.Random(11)
    store = EventStore(tmp_path / "board.sqlite3")
    runs = [store.add_run(f"r{n}", started_wall=1.7e9).key for n in range(2)]
    logged = {}
    for frame in range(KEYFRAME_EVERY * 2 + 3):
        for run in runs:
            body = _random_record(rng, frame, ["T1", "T2", "T3"])
            logged[store.append("poses", body, t=body["t"], run=run)] = body
            if frame % 50 == 7:
                store.append("label", {"id": "T1", "side_number": str(frame)}, t=body["t"], run=run)
    blocks = store._db.execute("SELECT COUNT(*) FROM events WHERE codec = ?", (CODEC_BLOCK,)).fetchone()[0]
    assert blocks == 4
    every = list(store.events(chunk=7))  # rows read a few at a time: blocks wait across chunks
    assert [e.seq for e in every] == list(range(1, len(every) + 1))
    assert all(_identical(e.payload, logged[e.seq]) for e in every if e.kind == "poses")
    assert len(logged) == sum(e.kind == "poses" for e in every)
    store.close()


def test_a_board_database_from_before_blocks_reads_and_folds_on(tmp_path):
    """A log in the layout before blocks (no span columns, schema 3) opens, reads exactly, and its
    open keyframe interval is folded into a block when the next keyframe comes."""
    path = tmp_path / "board.sqlite3"
    store = EventStore(path)
    run = store.add_run("r1", started_wall=1.7e9).key
    rng = random.Random(5)
    logged = [_random_record(rng, frame, ["T1", "T2"]) for frame in range(KEYFRAME_EVERY + 10)]
    for body in logged[: KEYFRAME_EVERY - 1]:
        store.append("poses", body, t=body["t"], run=run)
    store.close()
    db = sqlite3.connect(path)
    db.execute("DROP INDEX events_rows")
    for column in ("last_t", "last_seq", "span"):
        db.execute(f"ALTER TABLE events DROP COLUMN {column}")
    db.execute("PRAGMA user_version = 3")
    db.commit()
    db.close()
    reopened = EventStore(path)
    assert all(_identical(e.payload, b) for e, b in zip(reopened.events(run), logged, strict=False))
    for body in logged[KEYFRAME_EVERY - 1 :]:
        reopened.append("poses", body, t=body["t"], run=run)
    codecs = [row[0] for row in reopened._db.execute("SELECT codec FROM events ORDER BY seq")]
    assert codecs[:2] == [CODEC_BLOCK, CODEC_KEYFRAME]
    replayed = [e.payload for e in reopened.events(run)]
    assert len(replayed) == len(logged) and all(map(_identical, replayed, logged))
    reopened.close()


def test_a_block_gives_back_its_members_bytes_times_and_records():
    """Records whose columns come and go and change width: the block keeps every byte, every
    seq and time bit for bit, and decodes to the records."""
    rng = random.Random(21)
    records = [_random_record(rng, frame, [f"T{i}" for i in range(9)]) for frame in range(60)]
    bodies = [record_text(records[0])] + [
        delta_body(encode_delta(previous, current)) for previous, current in itertools.pairwise(records)
    ]
    members = [
        BlockMember(seq=40 + 3 * i + i % 2, t=r["t"], wall=1.7e9 + i * 0.1 + rng.random() * 1e-3, body=b)
        for i, (r, b) in enumerate(zip(records, bodies, strict=True))
    ]
    blob = pack_block(members)
    assert block_members(blob) == members
    index = block_index(blob)
    assert [w.hex() for w in index.walls] == [m.wall.hex() for m in members]
    assert index.seqs == [m.seq for m in members] and index.ts == [m.t for m in members]
    decoded = decode_block(blob)
    assert all(_identical(record, r) for (_, record), r in zip(decoded, records, strict=True))
    ((alone, record),) = decode_block(pack_block(members[:1]))  # a block of one record
    assert alone == members[0] and _identical(record, records[0])
