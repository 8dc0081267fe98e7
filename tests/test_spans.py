"""The in-place decoder (archive/spans.py): the same frames as the general decoder on canonical messages lying
between arbitrary bytes, and None (never a wrong frame) for anything it does not vouch for."""

from __future__ import annotations

import json
import random
from pathlib import Path

import numpy as np
import pytest

from sgim_repro.archive import columns, spans
from sgim_repro.archive.reader import ArchiveError
from sgim_repro.config import canonical_json
from sgim_repro.events import (
    Decision,
    Demonstration,
    EpisodeCompetence,
    Evaluation,
    InterestUpdate,
    Movement,
    RegionSplit,
    RunStarted,
    message_fields,
)


def _vec(rng: random.Random) -> tuple[float, ...]:
    pick = [lambda: rng.uniform(-3, 3), lambda: float(rng.randint(-5, 5)), lambda: -0.0, lambda: 5e-324]
    return tuple(rng.choice(pick)() for _ in range(rng.choice([0, 1, 2, 3, 10])))


def _events(rng: random.Random, cls: type, n: int) -> list:
    out = []
    for i in range(n):
        big = rng.choice([0, 7, 10**17, -(10**17) + 3, 999999999999999000])  # 18 digits at most (+ i)
        kind = rng.choice(["throw", "place", "", "a b ~!#$%&'()*+,-./:;<=>?@[]^_`{|}"])
        if cls is Movement:
            out.append(Movement(index=i + big, episode=-i, policy=_vec(rng), kind=kind, value=_vec(rng)))
        elif cls is Decision:
            out.append(
                Decision(
                    episode=i,
                    movement=big,
                    mode="p1",
                    region=rng.randint(0, 99),
                    strategy=rng.choice(["autonomous", "mimicry-2"]),
                    method="m",
                    teacher=rng.choice([None, 0, 3, -1]),
                    kind=kind,
                    goal=_vec(rng),
                )
            )
        else:
            out.append(
                Demonstration(
                    episode=i,
                    movement=i,
                    teacher=2,
                    request="emulation",
                    index=big,
                    kind=kind,
                    outcome=_vec(rng),
                    policy=_vec(rng),
                )
            )
    return out


def _buffer(msgs: list[bytes], rng: random.Random) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The messages between random bytes (as record headers are: quotes, braces and zeros among them)."""
    parts, start, end, at = [], [], [], 0
    for m in msgs:
        junk = bytes(rng.choice(b'"{}:,\\\x00ab') for _ in range(rng.randint(0, 31)))
        parts += [junk, m]
        start.append(at + len(junk))
        at += len(junk) + len(m)
        end.append(at)
    parts.append(b'"' * rng.randint(0, 3))
    return spans.padded(b"".join(parts)), np.array(start, np.int64), np.array(end, np.int64)


@pytest.mark.parametrize("cls", [Movement, Decision, Demonstration])
def test_canonical_messages_decode_as_the_general_decoder_does(cls):
    rng = random.Random(cls.TOPIC)
    msgs = [canonical_json(message_fields(e, 3)).encode() for e in _events(rng, cls, 300)]
    buf, start, end = _buffer(msgs, rng)
    got = spans.decode_spans(buf, start, end, cls, packed=True)
    want = columns.checked_ndjson(msgs, cls, Path("x"), packed=True)
    assert got is not None and got.schema == want.schema and got.equals(want)
    q = spans.quotes(buf)
    assert spans.decode_spans(buf, start[5:9], end[5:9], cls, True, q).equals(want[5:9])


@pytest.mark.parametrize("cls", [Movement, Decision, Demonstration])
def test_a_changed_byte_gives_the_general_decoders_frame_or_none(cls):
    """Single-byte edits anywhere in a message: whatever the in-place decoder accepts, the general decoder reads
    the same (and json agrees); what it refuses is left to the others."""
    rng = random.Random(14)
    events = _events(rng, cls, 40)
    accepted = refused = 0
    for trial in range(400):
        msgs = [canonical_json(message_fields(e, 3)).encode() for e in rng.sample(events, 3)]
        m = bytearray(msgs[1])
        pos = rng.randrange(len(m))
        m[pos] = rng.choice(b'"\\ \n\x80=A-09:,{}n+/.e')
        msgs[1] = bytes(m)
        buf, start, end = _buffer(msgs, rng)
        got = spans.decode_spans(buf, start, end, cls, packed=True)
        if got is None:
            refused += 1
            continue
        accepted += 1
        assert json.loads(msgs[1]) is not None  # what it accepts is JSON
        assert got.equals(columns.checked_ndjson(msgs, cls, Path("x"), packed=True)), (trial, msgs[1])
    assert accepted > 20 and refused > 200  # both branches taken


@pytest.mark.parametrize(
    ("edit", "why"),
    [
        (lambda m: m.replace(b'"index":', b'"index": '), "a space"),
        (lambda m: m.replace(b'"index":5', b'"index":05'), "a leading zero"),
        (lambda m: m.replace(b'"index":5', b'"index":1234567890123456789'), "19 digits"),
        (lambda m: m.replace(b'"kind":"throw"', b'"kind":"thr\\u00f6w"'), "an escape"),
        (lambda m: m.replace(b'"kind":"throw"', '"kind":"thröw"'.encode()), "non-ASCII"),
        (lambda m: m.replace(b'"kind":"throw"', b'"kind":"' + b"x" * 300 + b'"'), "a long string"),
        (lambda m: m.replace(b'"value":"AAAAAAAA8D8="', b'"value":"AAAAAAAA8D8"'), "no padding"),
        (lambda m: m.replace(b'"value":"AAAAAAAA8D8="', b'"value":"AAAAAAAA8D8=="'), "too much padding"),
        (lambda m: m.replace(b'"value":"AAAAAAAA8D8="', b'"value":"AAAA"'), "3 bytes"),
        (lambda m: m.replace(b'"value":"AAAAAAAA8D8="', b'"value":"AAAAAAAA8H8="'), "infinity"),
        (lambda m: m.replace(b'"value":"AAAAAAAA8D8="', b'"value":"AAAAAAA!8D8="'), "not base64"),
        (lambda m: m.replace(b'"value":"AAAAAAAA8D8="', b'"value":"AAAAAAAA8D9="'), "padding bits not zero"),
        (lambda m: m.replace(b'"value":"AAAAAAAA8D8="', b'"value":[1.0]'), "an array"),
        (lambda m: m.replace(b',"value":"AAAAAAAA8D8="', b""), "a missing field"),
        (lambda m: m.replace(b"}", b',"x":1}'), "an extra field"),
        (lambda m: m + b" ", "a trailing space"),
    ],
)
def test_what_it_does_not_vouch_for_is_none(edit, why):
    e = Movement(index=5, episode=0, policy=(0.5, -2.0), kind="throw", value=(1.0,))
    good = canonical_json(message_fields(e, 3)).encode()
    bad = edit(good)
    assert bad != good, why
    buf, start, end = _buffer([good, bad, good], random.Random(0))
    assert spans.decode_spans(buf, start, end, Movement, packed=True) is None, why
    try:  # the caller's other decoders: a frame (the message is JSON after all) or an error naming the archive
        want = columns.decode([good, bad, good], Movement, Path("x"), packed=True)
    except ArchiveError as exc:
        assert str(exc).startswith("x: its movement messages do not match their schema")
    else:
        assert want.height == 3


def test_hand_computed_values():
    msg = b'{"episode":-0,"index":999999999999999999,"kind":"","policy":"","value":"AAAAAAAAAAAAAAAA8AA/wA=="}'
    buf, start, end = _buffer([msg], random.Random(1))
    got = spans.decode_spans(buf, start, end, Movement, packed=True)
    assert got.row(0) == (999999999999999999, 0, [], "", [1.0, -2.0])
    teacher = b'{"episode":1,"goal":"","kind":"k","method":"m","mode":"p1","movement":2,"region":3,"strategy":"s","teacher":%s}'
    for text, value in [(b"null", None), (b"0", 0), (b"-12", -12)]:
        buf, start, end = _buffer([teacher % text], random.Random(2))
        assert spans.decode_spans(buf, start, end, Decision, packed=True)["teacher"].to_list() == [value]


def test_supported_types():
    assert all(spans.supported(c, True) for c in (Movement, Decision, Demonstration))
    assert not any(spans.supported(c, True) for c in (EpisodeCompetence, InterestUpdate, RegionSplit, Evaluation))
    assert not spans.supported(RunStarted, True) and not spans.supported(Movement, False)  # dicts; JSON arrays
