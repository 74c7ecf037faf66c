"""KEY=VALUE items, as the command lines and the parameter files give them, read in one place."""

from __future__ import annotations

from collections.abc import Iterable

__all__ = ["assignments", "split_assignment"]


def split_assignment(item: str) -> tuple[str, str] | None:
    """``KEY=VALUE`` as (KEY, VALUE), both stripped (VALUE may hold '=' and may be empty); None
    when the item is not one (no '=', or no KEY)."""
    key, sep, value = item.partition("=")
    key = key.strip()
    if not sep or not key:
        return None
    return key, value.strip()


def assignments(items: Iterable[str], option: str, error: type[Exception] = ValueError,
                form: str = "KEY=VALUE") -> dict[str, str]:
    """Every item of ``option`` as a mapping, a later KEY winning; ``error`` names the first item
    that is not ``form``."""
    out: dict[str, str] = {}
    for item in items:
        pair = split_assignment(item)
        if pair is None:
            raise error(f"{option} takes {form}, got {item!r}")
        out[pair[0]] = pair[1]
    return out
