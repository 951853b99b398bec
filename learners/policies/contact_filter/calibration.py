"""The grasp calibrated across episodes: what the inserted episodes since the last re-grasp
say about the grasp, carried into the next episode's prior (`Prior.grasp`).

Why: on a cell whose grasp does not change between episodes (a fixed calibration error, the
grasp-offset and grasp-shift rows), each episode's filter starts from the randomized prior over
the grasp, and at a far start one reading cannot tell a far face resting on the plate (which
needs the grasp's one tilt and offset) from a near crossing contact (which many grasps give):
the filter prefers the near one and the first move diverges (results/CONTACT_FILTER.md,
"grasp-offset's far starts"). The robot knows when it re-grasps; an insertion it has made
pins the hole's place, and with it the grasp, which stays for the next episode.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

# Floors on the calibration's spread (rad for the grasp tilt's components, m for the grasp
# offset's). Why: one inserted episode's posterior can be confidently wrong about a nuisance
# that another one trades against (a grasp tilt against a hole tilt); a floor keeps the next
# episodes able to correct it.
TILT_FLOOR_RAD, OFFSET_FLOOR_M = float(np.radians(0.2)), 2e-4


# Bounds on the share of episodes' hypotheses in which a grasp tilt or offset is present. Why:
# the nominal rows hold the grasp exactly square (the prior's spike at zero, `Prior.sample`),
# the grasp-offset row exactly 2° and 3 mm; neither hypothesis is let die out entirely.
PRESENT_BOUNDS = (0.05, 0.95)


@dataclass(frozen=True)
class GraspCalibration:
    """The grasp's belief carried into the next episode: for the grasp tilt and the grasp
    offset (particle components 4-5, rad, and 6-7, m) the share `present` of hypotheses in
    which each is not zero, and a Gaussian (`mean`, `std`, per component) over it when it is.
    Component 9 (re-grasped since the pose was taught) is not in it: a cell that does not
    re-grasp holds the grasp its pose was taught with (and no episode could tell: the start's
    error o absorbs the tip's shift)."""

    present: tuple[float, float]
    mean: NDArray[np.float64]
    std: NDArray[np.float64]

    def log_density(self, grasp: NDArray[np.float64], free: NDArray[np.bool_]
                    ) -> NDArray[np.float64]:
        """Log density (up to a constant) of grasp vectors (P, 4) where present (`free`,
        P x 4)."""
        z = ((grasp - self.mean) / self.std) ** 2
        return -0.5 * np.where(free, z, 0.0).sum(axis=1)

    def sample(self, n: int, rng: np.random.Generator, always: bool = False
               ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """`n` grasp vectors (P, 4) and which components are present (`always`: both groups,
        the proposal of a group switched on)."""
        values = self.mean + self.std * rng.normal(size=(n, 4))
        share = np.ones(2) if always else np.array(self.present)
        free = np.repeat(rng.random((n, 2)) < share, 2, axis=1)
        return np.where(free, values, 0.0), free


def calibrate_from_insertion(particles: NDArray[np.float64], free: NDArray[np.bool_],
                             weights: NDArray[np.float64], inserted_here: NDArray[np.bool_]
                             ) -> GraspCalibration | None:
    """The grasp's posterior given that the last probe inserted: the filter's weighted
    particles (`free`: which components each has) kept where they put the hole under that
    probe (`inserted_here`). Per group, the weighted share present and the present ones'
    weighted mean and spread (floored). None when no particle predicted the insertion (the
    belief then says nothing it can be trusted with)."""
    w = weights * inserted_here
    if w.sum() <= 0:
        return None
    w = w / w.sum()
    grasp, on = particles[:, 4:8], free[:, 4:8]
    present, mean, std = [], np.zeros(4), np.zeros(4)
    floors = (TILT_FLOOR_RAD, OFFSET_FLOOR_M)
    for group, k in enumerate((0, 2)):
        share = float(w @ on[:, k])
        present.append(min(max(share, PRESENT_BOUNDS[0]), PRESENT_BOUNDS[1]))
        wk = w * on[:, k]
        if wk.sum() > 0:
            wk = wk / wk.sum()
            mean[k:k + 2] = wk @ grasp[:, k:k + 2]
            std[k:k + 2] = np.sqrt(wk @ (grasp[:, k:k + 2] - mean[k:k + 2]) ** 2)
        std[k:k + 2] = np.maximum(std[k:k + 2], floors[group])
    return GraspCalibration((present[0], present[1]), mean, std)
