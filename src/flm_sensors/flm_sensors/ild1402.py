"""The opto-NCDT 1402's binary RS422 output: decoding with resynchronisation, and the codes'
meaning (ILD1402 operating manual, docs/sources.md, section 5). Pure.

The format's one blind spot: a lost low byte followed at once by a lost high byte joins two
values' halves into one plausible code. Isolated losses are caught and cost one value.

Each measurement is two bytes: high byte ``1 D13..D7``, low byte ``0 D6..D0``; the top bit
tells them apart, so a lost byte costs one value, not the stream. Codes 161-16207 are the
measuring range, x = (code * 1.02 / 16368 - 0.01) * MR from the start of the range; 16370 no
object (REP-117: +inf, nothing within range), 16372 too close (-inf), 16374 too far (+inf),
16376 not evaluable (NaN). Any other code is invalid (NaN).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["ERROR_CODES", "ERROR_NAMES", "CodeDecoder", "Ild1402Range", "encode_code"]

CODE_MIN, CODE_MAX = 161, 16207
ERROR_CODES = {16370: math.inf, 16372: -math.inf, 16374: math.inf, 16376: math.nan}
ERROR_NAMES = {16370: "no object", 16372: "too close", 16374: "too far",
               16376: "not evaluable"}


@dataclass(frozen=True)
class Ild1402Range:
    """The sensor's measuring range: ILD1402-100 starts at 50 mm and spans 100 mm."""

    start_m: float = 0.050
    span_m: float = 0.100

    def range_of(self, code: int) -> float:
        """The range [m] of one code, with REP-117's special values."""
        if code in ERROR_CODES:
            return ERROR_CODES[code]
        if not CODE_MIN <= code <= CODE_MAX:
            return math.nan
        return self.start_m + (code * 1.02 / 16368 - 0.01) * self.span_m

    def code_of(self, range_m: float) -> int:
        """The code that reads as ``range_m`` (emulators and tests)."""
        return round(((range_m - self.start_m) / self.span_m + 0.01) * 16368 / 1.02)


def encode_code(code: int) -> bytes:
    """The ILD1402's three bytes of a 14-bit measurement ``code`` (sources.md section 5)."""
    if not 0 <= code < 1 << 14:
        raise ValueError(f"a code has 14 bits, got {code}")
    return bytes([0x80 | (code >> 7), code & 0x7F])


class CodeDecoder:
    """Feed bytes; get codes. A low byte without its high byte is skipped and counted."""

    def __init__(self) -> None:
        self._high: int | None = None
        self.skipped_bytes = 0
        self.codes = 0

    def feed(self, data: bytes) -> list[int]:
        """The measurement codes in the bytes so far (resynchronised on the flag bits)."""
        out = []
        high = self._high
        for byte in data:
            if byte & 0x80:
                if high is not None:
                    self.skipped_bytes += 1  # a high byte whose low byte was lost
                high = byte & 0x7F
            elif high is None:
                self.skipped_bytes += 1
            else:
                out.append((high << 7) | byte)
                high = None
        self._high = high
        self.codes += len(out)
        return out
