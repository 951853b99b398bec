"""A contact filter: the hole's place from a sequence of probes, read with the robot's pose.

Why: under a tilt (of the hole, or of the peg in the gripper) the flat face touches at one edge
point, so one quasi-static wrench reports the tilt, not the offset (results/VARIANTS.md, "where
the peg rests"). What the probes still carry, once combined: the contact height (the GAC holds
Fz, so the measured flange z of a converged probe is the surface height under the contact point
plus a constant), the support point (centre of pressure) moving onto the hole's edge when the
lowest edge point of the face comes over the hole, and every probe that did not insert.

The filter keeps particles over the episode's unknowns, each a vector (SI units):

| index | unknown | unit |
|---|---|---|
| 0-1 | o: the reset's commanded pose minus the taught pose, x y | m |
| 2-3 | a: hole tilt vector (the bore's axis leans by |a| toward a's direction) | rad |
| 4-5 | g: grasp tilt vector (the peg's axis, tip to sensor, leans toward g) | rad |
| 6-7 | grasp offset: the peg's top centre off the sensor axis, x y | m |
| 8 | soft wrist: 1 if the wrist's rotation is soft (< 1000 N·m/rad), else 0 | 1 |
| 9 | re-grasped: 1 if the grasp changed since the pose was taught, else 0 | 1 |
| 10 | a compliant model's only: compliance 1/(k + k_x L²), 0 if stiff | rad/(N·m) |

The tip's place over the hole at the reset's pose is u0 = o + (re-grasped) · tip shift: a
grasp present when the pose was taught moved the taught pose with it (the env's taught
pose), a re-grasp did not.

(the tip sits off the sensor axis by the grasp offset less L·sin g, which moves the measured
support point), and weighs them with a geometric contact model (`contact_model`): the face
is a disc of the CAD radius R, the plate a plane with a hole of the CAD radius R_h, both
tilted (small angles);
the peg, rotation held, descends until the lowest face point outside the hole (or the hole's
edge under the face) touches. A few constants the geometry cannot give (the height offset of
the flange over the contact, the noise of each reading, how a near-flat contact spreads its
pressure) are fitted by `ContactFilterModel.fit` from training probes whose labels give the
true state. Nothing privileged is read at test time: the policy sees the wrench and the
robot's own pose (`episode.observe_pose`).
"""

from learners.data.probe_sequences import NUISANCE_KEYS, POSE_SIZE, collect_sequences
from learners.policies.contact_filter.belief import (
    ESS_FRACTION,
    RAMP_HOLD_READINGS,
    RISK_PLAUSIBLE,
    RISK_POSTERIOR,
    RISK_PRIOR,
    SHRINK_SHARES,
    STATE_DIM,
    ContactFilter,
    Prior,
)
from learners.policies.contact_filter.geometry import (
    ContactPrediction,
    Geometry,
    LeverTable,
    contact_model,
    tip_shift,
    variant_state,
)
from learners.policies.contact_filter.measurement import (
    SOFT_WRIST_NM_PER_RAD,
    ContactFilterModel,
    Reading,
    read_probe,
    support_noise_m,
    support_sensor_std_m,
)
from learners.policies.contact_filter.policy import (
    ContactFilterPolicy,
    fit_filter,
    recipe_config,
)

__all__ = [
    "NUISANCE_KEYS",
    "POSE_SIZE",
    "collect_sequences",
    "ESS_FRACTION",
    "RAMP_HOLD_READINGS",
    "RISK_PLAUSIBLE",
    "RISK_POSTERIOR",
    "RISK_PRIOR",
    "SHRINK_SHARES",
    "STATE_DIM",
    "ContactFilter",
    "Prior",
    "ContactPrediction",
    "Geometry",
    "LeverTable",
    "contact_model",
    "tip_shift",
    "variant_state",
    "SOFT_WRIST_NM_PER_RAD",
    "ContactFilterModel",
    "Reading",
    "read_probe",
    "support_noise_m",
    "support_sensor_std_m",
    "ContactFilterPolicy",
    "fit_filter",
    "recipe_config",
]
