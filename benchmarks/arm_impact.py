"""The arm's landing spike (issue 22): what a sensor low-pass and a slower landing do to it.

`python -m benchmarks.arm_impact` runs probes at 12 offsets (4 mm from the hole, every 30°)
with the hole at the region's corner (-60, -50) mm and at its centre, on the Panda (the spike
depends on where in a 280 Hz tick the peg lands, so one probe says little), under: the
defaults; the
sensor's first-order low-pass (`sensor.lowpass_cutoff_hz`) at 100 and 30 Hz; and a landing at
half the GAC's reference velocity with half its gain K_a (v (1 - γ) / K_a, the steady 5 N, is
unchanged). It prints, over the 12 probes, the peak force the sensor reported (what
`info["peak_force"]` and the episode records hold: median, max, share above 20 N), the mean
converged |F_lateral| and Fz and the mean probe duration. The low-pass changes
the reading, not the contact; the slower landing changes the contact.
"""

from __future__ import annotations

import numpy as np

from peg_env.diagnostics import run_probe
from peg_env.env import PegInHoleEnv

CASES = {
    "default": {},
    "low-pass 100 Hz": {"lowpass_cutoff_hz": 100.0},
    "low-pass 30 Hz": {"lowpass_cutoff_hz": 30.0},
    "half speed, half K_a": {"approach_speed_m_per_s": 0.01,
                             "accommodation_gain_m_per_n_s": 0.001},
}
HOLES_M = ((-0.06, -0.05), (0.0, 0.0))
OFFSETS_M = [(0.004 * np.cos(a), 0.004 * np.sin(a)) for a in np.radians(np.arange(0, 360, 30))]
SPIKE_N = 20.0  # N: a reading above this is a landing spike (the steady force is 5 N)


def main() -> None:
    print("| case | hole x, y mm | peak N median (max) | peaks > 20 N | lateral F N | Fz N | "
          "probe s |")
    print("|---|---|---|---|---|---|---|")
    for name, overrides in CASES.items():
        env = PegInHoleEnv(mode="hover", embodiment="panda", **overrides)
        for hole in HOLES_M:
            runs = [run_probe(env, offset, hole_xy=hole) for offset in OFFSETS_M]
            peaks = np.array([r.peak_force_n for r in runs])
            w = np.array([r.wrench for r in runs])
            print(f"| {name} | {1e3 * hole[0]:+.0f}, {1e3 * hole[1]:+.0f} | "
                  f"{np.median(peaks):.1f} ({peaks.max():.1f}) | "
                  f"{int((peaks > SPIKE_N).sum())}/{len(runs)} | "
                  f"{np.linalg.norm(w[:, :2], axis=1).mean():.3f} | {w[:, 2].mean():.3f} | "
                  f"{np.mean([r.duration_s for r in runs]):.2f} |", flush=True)
        env.close()


if __name__ == "__main__":
    main()
