"""`flm modes` at N = 80 (target: under 0.5 s), as a library call and as the command."""

from __future__ import annotations

import subprocess
import sys

from common import executable, median_wall, save

from flm_sim.physics.config import preset
from flm_sim.physics.modes import natural_modes

LIMIT_S = 0.5


def all_cases() -> None:
    cfg = preset("nominal", {"link.segments": 80})
    for pairs in (0, 1, 2):
        for variant in ("taut", "one_cable"):
            natural_modes(cfg.with_overrides({"cables.pairs": pairs}), variant)


def main() -> int:
    library, _ = median_wall(all_cases)
    flm = executable("flm")
    command, _ = median_wall(lambda: subprocess.run([flm, "modes", "--segments", "80"],
                                                    check=True, capture_output=True))
    print(f"flm modes, N = 80, all 5 cable cases: library {1e3 * library:.1f} ms, command "
          f"(process start included) {1e3 * command:.0f} ms; limit {1e3 * LIMIT_S:.0f} ms: "
          f"{'met' if command < LIMIT_S else 'NOT met'}")
    save("modes", {"library_s": library, "command_s": command, "limit_s": LIMIT_S})
    return 0


if __name__ == "__main__":
    sys.exit(main())
