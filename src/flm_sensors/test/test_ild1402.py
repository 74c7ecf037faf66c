"""The ILD1402's binary output: codes to ranges, error codes to REP-117, resynchronisation."""

from __future__ import annotations

import math
import random

import pytest

from flm_sensors.ild1402 import CodeDecoder, Ild1402Range, encode_code

RANGE = Ild1402Range()


@pytest.mark.parametrize(("code", "expected"), [
    (16370, math.inf), (16372, -math.inf), (16374, math.inf), (16376, math.nan),
    (100, math.nan), (16300, math.nan),
])
def test_error_and_invalid_codes(code: int, expected: float) -> None:
    got = RANGE.range_of(code)
    assert (math.isnan(got) and math.isnan(expected)) or got == expected


@pytest.mark.parametrize("range_m", [0.0505, 0.075, 0.1, 0.125, 0.1495])
def test_codes_to_distances(range_m: float) -> None:
    code = RANGE.code_of(range_m)
    assert CodeDecoder().feed(encode_code(code)) == [code]
    # one code is 100 mm / 16368 * 1.02 = 6.2 um
    assert RANGE.range_of(code) == pytest.approx(range_m, abs=7e-6)


def test_the_formula_of_the_manual() -> None:
    # x = (code * 1.02 / 16368 - 0.01) * MR from the start of the range
    assert RANGE.range_of(8184) == pytest.approx(0.050 + (8184 * 1.02 / 16368 - 0.01) * 0.1)


@pytest.mark.parametrize("seed", range(4))
def test_lost_bytes_cost_one_value_never_a_wrong_one(seed: int) -> None:
    rng = random.Random(seed)
    codes = [rng.randrange(161, 16208) for _ in range(500)]
    stream = bytearray()
    kept = []
    previous_intact = True
    for code in codes:
        data = encode_code(code)
        # one of its two bytes lost. (A lost low byte followed at once by a lost high byte
        # pairs two values' halves: the format cannot tell, so that case is not tested.)
        if previous_intact and rng.random() < 0.1:
            stream += data[rng.randrange(2):][:1]
            previous_intact = False
        else:
            stream += data
            kept.append(code)
            previous_intact = True
    decoder = CodeDecoder()
    got = []
    for i in range(0, len(stream), 5):
        got += decoder.feed(bytes(stream[i:i + 5]))
    assert got == kept
    assert decoder.skipped_bytes == len(codes) - len(kept)
