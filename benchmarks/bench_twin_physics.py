"""The twin's physics against the MuJoCo peer, side by side in one run.

Scenario (the peer's `bench`): the 45 deg / 1 s move plus 1 s of settling, N = 10, 20, 40, one
and two pairs. Each engine's error is the largest deviation of its tip and mid-link (x = l/2)
deflection from a fine-step reference of its own model, relative to the reference's peak; its
real-time factor is simulated time over wall time (single thread). For each case the peer's
fastest stable step is set against the twin's fastest step with no larger error.
Target (N = 20): the twin at least 5x the peer's real-time factor.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile

import numpy as np
from common import PEER_DIR, median_wall, peer_python, save

from flm_sim.physics.chain import ChainModel, warm_up
from flm_sim.physics.config import preset
from flm_sim.physics.references import PAPER_MOVE

T_END = 2.0
#: RK4 reference steps, well inside its stability limit 2.8 / omega_max
REFERENCE_DT = {10: 4e-5, 20: 1e-5, 40: 2.5e-6}
TWIN_STEPS = (1e-3, 2e-3, 2.5e-3, 1 / 350, 1 / 300, 1 / 275, 1 / 250, 1 / 225, 5e-3)
TARGET_RATIO = 5.0


def peer_rows(segments: list[int], pairs: int) -> list[dict]:
    with tempfile.NamedTemporaryFile(suffix=".json") as out:
        subprocess.run([str(peer_python()), str(PEER_DIR / "flm_mujoco.py"), "bench", "--Ns",
                        *map(str, segments), "--npairs", str(pairs), "--integrators", "Euler",
                        "--json", out.name], check=True, capture_output=True, text=True)
        return json.load(open(out.name))


def twin_rows(segments: int, pairs: int) -> list[dict]:
    # the peer's model damps each joint with the paper's 0.01 N m s/rad: the twin as well, for
    # the same physics (its default, stiffness-proportional damping makes the highest modes of
    # N = 40 too stiff for the explicit RK4 reference at its step)
    cfg = preset("nominal", {"cables.pairs": pairs, "link.segments": segments,
                             "damping.mode": "joint"})
    model = ChainModel(cfg, sensor_x=[cfg.link.length, cfg.link.length / 2])
    ref = model.simulate(PAPER_MOVE, T_END, output_rate=10000.0, integrator="rk4",
                         dt=REFERENCE_DT[segments])
    rows = []
    for dt in TWIN_STEPS:
        # like the peer's rollout figure, the integration with its sensor outputs (the
        # deflections at the two points); `full` adds the twin's other outputs (motor torque,
        # every cable's tension, the axial force along the link), which the peer has not
        runs = [model.simulate(PAPER_MOVE, T_END, output_rate=1.0 / dt, dt=dt)
                for _ in range(6)][1:]
        integration = float(np.median([r.stats["wall_s"] for r in runs]))
        full, res = median_wall(lambda dt=dt: model.simulate(PAPER_MOVE, T_END,
                                                             output_rate=1.0 / dt, dt=dt),
                                repeats=3)
        errs = []
        for c in range(2):
            y_ref = np.interp(res.t, ref.t, ref.sensor_deflection[:, c])
            errs.append(float(np.abs(res.sensor_deflection[:, c] - y_ref).max()
                              / np.abs(ref.sensor_deflection[:, c]).max()))
        rows.append({"N": segments, "pairs": pairs, "dt": dt, "rtf": T_END / integration,
                     "rtf_with_all_outputs": T_END / full, "err_tip": errs[0],
                     "err_mid": errs[1]})
    return rows


def main() -> int:
    warm_up()
    segments = [10, 20, 40]
    table = []
    for pairs in (1, 2):
        peers = peer_rows(segments, pairs)
        for n in segments:
            stable = [r for r in peers if r["N"] == n and r.get("stable") and "rtf" in r]
            best = max(stable, key=lambda r: r["rtf"])
            peer_err = max(best["err_tip"], best["err_mid"])
            twins = twin_rows(n, pairs)
            ok = [r for r in twins if max(r["err_tip"], r["err_mid"]) <= peer_err]
            twin = max(ok, key=lambda r: r["rtf"]) if ok else None
            row = {"N": n, "pairs": pairs, "peer_dt": best["dt"], "peer_rtf": best["rtf"],
                   "peer_err": peer_err, "twin_dt": twin["dt"] if twin else None,
                   "twin_rtf": twin["rtf"] if twin else None,
                   "twin_err": max(twin["err_tip"], twin["err_mid"]) if twin else None,
                   "ratio": twin["rtf"] / best["rtf"] if twin else 0.0,
                   "twin_ladder": twins}
            table.append(row)
    print(f"{'N':>3} {'pairs':>5} | {'peer dt':>8} {'peer RTF':>9} {'peer err':>9} | "
          f"{'twin dt':>8} {'twin RTF':>9} {'twin err':>9} | {'ratio':>6} | "
          f"{'RTF, all outputs':>16}")
    for r in table:
        twin = (f"{r['twin_dt']:8.2e} {r['twin_rtf']:9.1f} {100 * r['twin_err']:8.4f}%"
                if r["twin_dt"] else f"{'none at that error':>28}")
        best = next((x for x in r["twin_ladder"] if x["dt"] == r["twin_dt"]), None)
        full = f"{best['rtf_with_all_outputs']:16.1f}" if best else f"{'':>16}"
        print(f"{r['N']:>3} {r['pairs']:>5} | {r['peer_dt']:8.2e} {r['peer_rtf']:9.1f} "
              f"{100 * r['peer_err']:8.4f}% | {twin} | {r['ratio']:5.1f}x | {full}")
    n20 = [r for r in table if r["N"] == 20]
    passed = all(r["ratio"] >= TARGET_RATIO for r in n20)
    ratios = ", ".join(f"{r['ratio']:.1f}x with {r['pairs']} pair(s)" for r in n20)
    print(f"target at N = 20: twin >= {TARGET_RATIO:g}x the peer's real-time factor at equal "
          f"or smaller error: {'met' if passed else 'NOT met'} ({ratios})")
    save("twin_physics", {"rows": table, "target_met": passed})
    return 0


if __name__ == "__main__":
    sys.exit(main())
