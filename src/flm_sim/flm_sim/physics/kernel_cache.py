"""The twin's compiled physics kernels (flm_sim.physics.chain_kernels: numba,
``cache=True``): whether they are compiled on this machine, and compiling them ahead of first
use, so that a first ``twin`` or ``flm simulate`` does not sit silent for half a minute.

numba keeps the compiled code in ``__pycache__`` beside chain_kernels.py when that folder is
writable (a venv, a colcon install in the user's workspace), else in the user's cache folder
(``~/.cache/numba``, or ``NUMBA_CACHE_DIR`` when set). ``make env`` and the colcon build of
flm_sim run :func:`precompile` (``python -m flm_sim.physics.kernel_cache``). No rclpy."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable

__all__ = ["COMPILE_S", "announce", "ensure_compiled", "kernels_cached", "main", "precompile"]

#: about how long a compile of every kernel takes on the project's 2-core machines [s]
COMPILE_S = 30


def _dispatchers() -> list[object]:
    from numba.core.registry import CPUDispatcher

    from flm_sim.physics import chain_kernels

    # an inlined kernel is compiled into its callers, never on its own: it has no cache entry
    return [f for f in vars(chain_kernels).values() if isinstance(f, CPUDispatcher)
            and f.targetoptions.get("inline", "never") == "never"]


def kernels_cached() -> bool:
    """True when numba finds every kernel in its on-disk cache: the first use loads instead
    of compiling. Numba's own test: each kernel's index holds entries stamped with a hash of
    the source's content (numba.core.caching), so a source whose time changed (a checkout, a
    copied install) but whose content did not is still cached."""
    try:
        files = [f._cache._cache_file for f in _dispatchers()]  # type: ignore[attr-defined]
        return all(bool(file._load_index()) for file in files)
    except (AttributeError, OSError, EOFError, ValueError):  # another numba's layout: cannot tell
        return False


def announce(say: Callable[[str], None]) -> bool:
    """One line before a compile starts, when one will; True if so."""
    if kernels_cached():
        return False
    say(f"compiling the twin's physics kernels for this machine (once, about {COMPILE_S} s; "
        "`make env` or the colcon build of flm_sim does it ahead) ...")
    return True


def precompile(say: Callable[[str], None] = print) -> float:
    """Compile (or load) every kernel; the seconds it took."""
    from flm_sim.physics.chain import warm_up

    start = time.perf_counter()
    compiling = announce(say)
    warm_up()
    seconds = time.perf_counter() - start
    if compiling:
        say(f"compiled in {seconds:.1f} s")
    return seconds


def ensure_compiled() -> None:
    """For a command about to simulate: say so on stderr if a compile comes, and do it now."""
    if announce(lambda text: print(f"flm: {text}", file=sys.stderr, flush=True)):
        precompile(lambda text: None)


def main() -> int:
    """Compile the kernels ahead (``python -m flm_sim.physics.kernel_cache``); the exit status."""
    precompile(lambda text: print(f"flm_sim: {text}", flush=True))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
