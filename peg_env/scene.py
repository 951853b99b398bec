"""MJCF generation for the peg-in-hole scene from the configuration (never a hand-edited XML).

MuJoCo collides convex shapes only, so the bore is assembled from `ring_segments` convex wedge
meshes whose inner faces form a regular polygon with apothem = hole radius (the polygon's corners
lie r (1/cos(π/N) - 1) further out: 24 µm for r = 11 mm, N = 48). A box closes the bottom. The
hole is a mocap body, so reset can move it without recompiling. The wrist is a Cartesian 6-DoF
chain (three slides, three hinges) driven by position actuators whose gains are the stiffness
controller's K_s and critical damping; the peg hangs below the F/T sensor site.

Two contact models (`contact.model`) share everything but the hole's collision geometry:

- "reference": the peg cylinder collides with the wedges themselves. With multi-CCD, a peg face
  resting on the rim touches each wedge under it at the corners of the wedge-top/peg-face
  overlap: on each wedge boundary, at the polygon corner and where the boundary leaves the peg
  (about 68 contacts from 19 general convex pairs).
- "fast": the wedges are drawn but do not collide. Along each wedge boundary lies a capsule
  "spoke" of radius `SPOKE_RADIUS_M` whose top is the top surface (z = 0) and whose inner cap
  ends at the polygon corner: a peg face on it gets the same two contact points per boundary
  (half the duplicates, about 34 contacts from 17 capsule pairs). The bore wall is a ring of
  thin boxes whose inner faces are the polygon's sides, recessed `EDGE_RECESS_M` below the top
  surface so the peg face resting on the spokes never touches them; they catch the peg's rim
  when it overhangs the edge by less than the corners (capture radius) and guide it in the bore.
  Measured equivalence to "reference": results/CONTACT_EQUIVALENCE.md.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .config import PegInHoleConfig

FT_SITE = "ft_sensor"
PEG_BODY = "peg"
HOLE_BODY = "hole"
PEG_GEOM = "peg"
JOINTS = ("slide_x", "slide_y", "slide_z", "hinge_x", "hinge_y", "hinge_z")
SPOKE_RADIUS_M = 2e-5  # m, fast model: spoke capsule radius (50 µm gave worse moment equivalence)
EDGE_RECESS_M = 5e-6  # m, fast model: bore boxes' top below the surface (>> resting penetration)
EDGE_THICKNESS_M = 5e-4  # m, fast model: half-thickness of a bore box, radially
# Drawing only (no physics): the camera's azimuth (deg, MuJoCo's free-camera convention) and the
# sector of the plate facing it, drawn translucent so that the bore and the peg in it show.
VIEW_AZIMUTH_DEG = 135.0
CUTAWAY_HALF_ANGLE_RAD = math.radians(90.0)
TOOL_VISUAL_BODY = "tool_visual"


def polygon_radius_error_m(radius_m: float, segments: int) -> float:
    """How far the polygon's corners lie outside its inscribed circle."""
    return radius_m * (1.0 / math.cos(math.pi / segments) - 1.0)


def wedge_vertices(config: PegInHoleConfig, index: int) -> np.ndarray:
    """Vertices of one convex wall segment, in the hole frame (top surface at z = 0)."""
    g = config.geometry
    n = g.ring_segments
    half = math.pi / n
    centre = 2.0 * math.pi * index / n
    inner = g.hole_radius_m / math.cos(half)  # corner radius of the inner polygon
    outer = g.surface_outer_radius_m / math.cos(half)
    bevel = (g.hole_radius_m + g.chamfer_m) / math.cos(half)
    verts = []
    for angle in (centre - half, centre + half):
        c, s = math.cos(angle), math.sin(angle)
        rings = [(outer, 0.0), (outer, -g.hole_depth_m), (inner, -g.hole_depth_m)]
        if g.chamfer_m > 0:
            rings += [(inner, -g.chamfer_m), (bevel, 0.0)]
        else:
            rings += [(inner, 0.0)]
        verts += [(r * c, r * s, z) for r, z in rings]
    return np.array(verts)


def drawn_parts(config: PegInHoleConfig) -> dict[str, str]:
    """The MJCF snippets that are drawn only, none of which changes a number of the
    simulation: the headlight, the sky, the tool above the sensor, the plate's ghosted sector
    (its rgba). Without them (every value "") `build_mjcf` is the physics scene exactly as
    before issue 21 (tests/test_fast_contact.py holds its hash)."""
    return {
        "visual": '\n    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5"/>',
        "asset": ('<texture name="sky" type="skybox" builtin="gradient" rgb1="0.93 0.94 0.96" '
                  'rgb2="0.62 0.66 0.72" width="64" height="64"/>\n    '),
        "tool": "\n        " + _tool_visual(config),
        "cutaway": ' rgba="0.55 0.6 0.65 0.07"',
    }


def _in_cutaway(index: int, segments: int) -> bool:
    """Whether wedge `index` lies in the plate's sector facing the camera. The free camera looks
    along azimuth `VIEW_AZIMUTH_DEG`, so it stands on the opposite side of the hole."""
    facing = math.radians(VIEW_AZIMUTH_DEG) + math.pi
    centre = 2.0 * math.pi * index / segments
    return abs(math.remainder(centre - facing, 2.0 * math.pi)) < CUTAWAY_HALF_ANGLE_RAD


def _tool_visual(config: PegInHoleConfig) -> str:
    """The F/T sensor and the robot's flange above it, drawn only: a child body of the peg
    welded to it, every geom massless (mass 0, so the peg body's inertia, computed from its
    one geom, is unchanged) and colliding with nothing (contype = conaffinity = 0). Sizes are
    of the order of a cobot wrist sensor (75 mm across), not any datasheet's. The sensor is
    drawn translucent so that the moment arrow at its site shows through."""
    geoms = [  # (name, radius m, bottom z m, top z m, rgba)
        ("sensor_body", 0.0375, 0.002, 0.0375, "0.25 0.3 0.38 0.35"),
        ("flange_plate", 0.0315, 0.0375, 0.0475, "0.75 0.75 0.78 1"),
        ("arm_stub", 0.03, 0.0475, 0.09, "0.9 0.9 0.92 1"),
    ]
    parts = [f'<body name="{TOOL_VISUAL_BODY}" pos="0 0 0">']
    for name, radius, bottom, top, rgba in geoms:
        parts.append(f'<geom name="{name}" type="cylinder" size="{radius:.6g} '
                     f'{(top - bottom) / 2:.6g}" pos="0 0 {(top + bottom) / 2:.6g}" mass="0" '
                     f'contype="0" conaffinity="0" group="2" rgba="{rgba}"/>')
    parts.append("</body>")
    return " ".join(parts)


def build_mjcf(config: PegInHoleConfig) -> str:
    """The whole scene with the Cartesian wrist, as an MJCF string. What is drawn only
    (`drawn_parts`) changes no number of the simulation: tests/test_rendering.py runs an
    episode against the scene without it."""
    g, w = config.geometry, config.wrist
    kx, ky, kz = w.stiffness_n_per_m
    peg_inertia = _peg_inertia_about_top(g.peg_mass_kg, g.peg_radius_m, g.peg_length_m)
    flange_inertia = 1e-4  # kg·m², a small disc; the arm's rotational inertia is the armature
    moving_mass = w.flange_mass_kg + g.peg_mass_kg
    rot_inertia = peg_inertia + flange_inertia + w.rotational_armature_kg_m2

    def damping(k: float, m: float) -> float:
        return 2.0 * w.damping_ratio * math.sqrt(k * m)

    kr = w.rotational_stiffness_nm_per_rad
    gains = [(kx, damping(kx, moving_mass)), (ky, damping(ky, moving_mass)),
             (kz, damping(kz, moving_mass))] + [(kr, damping(kr, rot_inertia))] * 3
    joints = []
    for name in JOINTS:
        kind = "slide" if name.startswith("slide") else "hinge"
        axis = {"x": "1 0 0", "y": "0 1 0", "z": "0 0 1"}[name[-1]]
        armature = 0.0 if kind == "slide" else w.rotational_armature_kg_m2
        joints.append(f'<joint name="{name}" type="{kind}" axis="{axis}" '
                      f'armature="{armature:.6g}"/>')
    actuators = [f'<position name="{name}" joint="{name}" kp="{kp:.9g}" kv="{kv:.9g}"/>'
                 for name, (kp, kv) in zip(JOINTS, gains, strict=True)]
    wrist = f"""<body name="flange" pos="0 0 0" gravcomp="1">
      {' '.join(joints)}
      <inertial pos="0 0 0.01" mass="{w.flange_mass_kg:.6g}"
                diaginertia="{flange_inertia:.3g} {flange_inertia:.3g} {flange_inertia:.3g}"/>
      {peg_body_xml(config)}
    </body>"""
    return compose_mjcf(config, robot=wrist, actuators=" ".join(actuators))


def peg_body_xml(config: PegInHoleConfig, pos: str = "0 0 0", quat: str = "") -> str:
    """The peg body: the F/T sensor site at its top-face centre (the body frame) and the
    cylinder hanging below along the body's -z; `pos`/`quat` place it in its parent."""
    g = config.geometry
    orientation = f' quat="{quat}"' if quat else ""
    return f"""<body name="{PEG_BODY}" pos="{pos}"{orientation} gravcomp="1">
        <site name="{FT_SITE}" pos="0 0 0" size="0.003"/>
        <geom name="{PEG_GEOM}" type="cylinder" size="{g.peg_radius_m:.9g} {g.peg_length_m / 2:.9g}"
              pos="0 0 {-g.peg_length_m / 2:.9g}" mass="{g.peg_mass_kg:.6g}"
              rgba="0.85 0.55 0.2 1"/>{drawn_parts(config)["tool"]}
      </body>"""


def compose_mjcf(config: PegInHoleConfig, robot: str, actuators: str, assets: str = "",
                 defaults: str = "", world: str = "", tendons: str = "") -> str:
    """The scene around a robot: options, the hole (a mocap body, top surface at z = 0), the
    robot's body tree (which must hold `peg_body_xml`), its actuators and the F/T sensor. The
    other arguments add the robot's assets, default classes, static world geoms and tendons."""
    g, w, ct = config.geometry, config.wrist, config.contact
    drawn = drawn_parts(config)
    meshes = []
    wall_geoms = []
    collides = "" if ct.model == "reference" else ' contype="0" conaffinity="0"'  # fast: drawn only
    for i in range(g.ring_segments):
        verts = " ".join(f"{v:.9g}" for v in wedge_vertices(config, i).ravel())
        meshes.append(f'<mesh name="wall{i}" vertex="{verts}"/>')
        cut = drawn["cutaway"] if _in_cutaway(i, g.ring_segments) else ""
        wall_geoms.append(f'<geom name="wall{i}" type="mesh" mesh="wall{i}" '
                          f'class="hole"{collides}{cut}/>')
    if ct.model == "fast":  # drawn wedges in a child body: out of the broad phase (+15 % free)
        wall_geoms = (['<body name="hole_visual">'] + wall_geoms + ["</body>"]
                      + _fast_hole_geoms(config))
    floor_half = g.surface_outer_radius_m
    friction = f"{g.friction:.6g} 0.005 0.0001"
    solref = f"{ct.solref_timeconst_s:.6g} {ct.solref_dampratio:.6g}"
    solimp = " ".join(f"{v:.6g}" for v in ct.solimp)
    cam_dist = 6 * g.surface_outer_radius_m
    tendon_block = f"\n  <tendon>\n    {tendons}\n  </tendon>" if tendons else ""
    return f"""
<mujoco model="peg_in_hole">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{w.timestep_s:.9g}" integrator="implicitfast" cone="elliptic"
          impratio="{ct.impratio:.6g}" gravity="0 0 -9.81"
          ccd_tolerance="{ct.ccd_tolerance:.6g}" ccd_iterations="{ct.ccd_iterations}"/>
  <visual><global offwidth="640" offheight="480"/>{drawn["visual"]}</visual>
  <statistic center="0 0 0.02" extent="{cam_dist:.4g}"/>
  <asset>
    {drawn["asset"]}{' '.join(meshes)}{assets}
  </asset>
  <default>
    <geom solref="{solref}" solimp="{solimp}" friction="{friction}" condim="3"
          margin="{ct.margin_m:.6g}"/>
    <default class="hole"><geom rgba="0.55 0.6 0.65 1"/></default>{defaults}
  </default>
  <worldbody>
    <light pos="0 0 0.5" dir="0 0 -1" directional="true"/>{world}
    <body name="{HOLE_BODY}" mocap="true" pos="0 0 0">
      {' '.join(wall_geoms)}
      <geom name="hole_floor" type="box" class="hole"
            size="{floor_half:.6g} {floor_half:.6g} 0.005"
            pos="0 0 {-g.hole_depth_m - 0.005:.9g}"/>
    </body>
    {robot}
  </worldbody>{tendon_block}
  <actuator>
    {actuators}
  </actuator>
  <sensor>
    <force name="ft_force" site="{FT_SITE}"/>
    <torque name="ft_torque" site="{FT_SITE}"/>
  </sensor>
</mujoco>
"""


# -- task variants: the pose of the hole, the grasp, the wrist's rotational gains ---------------
# Applied to the compiled model in place at reset (see `peg_env.physics.PegPhysics.apply_variant`),
# so a per-episode draw never recompiles; `build_mjcf` always compiles the nominal scene.


def tilt_quat(tilt_xy_rad: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit quaternion (w, x, y, z) that leans the z axis by |t| toward azimuth atan2(t_y, t_x):
    a rotation by |t| about the horizontal axis (-t_y, t_x, 0)/|t|, so that z becomes
    (sin|t| cos φ, sin|t| sin φ, cos|t|). The tilt vector t = α (cos φ, sin φ) (rad)."""
    tx, ty = float(tilt_xy_rad[0]), float(tilt_xy_rad[1])
    angle = math.hypot(tx, ty)
    if angle == 0.0:
        return np.array([1.0, 0.0, 0.0, 0.0])
    s = math.sin(angle / 2) / angle
    return np.array([math.cos(angle / 2), -ty * s, tx * s, 0.0])


def tilt_flange_shift(tilt_rad: NDArray[np.float64], length_m: float) -> NDArray[np.float64]:
    """Where the flange sits, x y relative to the nominal tip (`length_m` below it), with the
    wrist turned by hinge_x = rx then hinge_y = ry (rad; `episode.tilt_action`): the tip of
    R_x(rx) R_y(ry) (0, 0, -L) lies at (-L sin ry, L cos ry sin rx) from the flange (m)."""
    rx, ry = float(tilt_rad[0]), float(tilt_rad[1])
    return np.array([length_m * np.sin(ry), -length_m * np.cos(ry) * np.sin(rx)])


def tilt_vector(angle_rad: float, direction_rad: float) -> NDArray[np.float64]:
    """The tilt vector α (cos φ, sin φ) of a tilt by α toward azimuth φ (rad)."""
    return angle_rad * np.array([math.cos(direction_rad), math.sin(direction_rad)])


def quat_rotate(quat: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotate the 3-vector v by the unit quaternion (w, x, y, z)."""
    w, u = quat[0], np.asarray(quat[1:], dtype=float)
    v = np.asarray(v, dtype=float)
    return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)


def grasp_pose(config: PegInHoleConfig, offset_xy_m: NDArray[np.float64],
               tilt_xy_rad: NDArray[np.float64]
               ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Where the gripper holds the peg, in the frame of the F/T sensor site (= the peg body's
    frame): the peg's top-face centre sits at (offset, 0) and its axis is tilted by `tilt_xy`
    (`tilt_quat`). Returns the peg geom's centre and quaternion and the peg tip's position
    (bottom-face centre), all relative to the site; the centred grasp gives (0, 0, -L/2),
    identity, (0, 0, -L)."""
    length = config.geometry.peg_length_m
    quat = tilt_quat(tilt_xy_rad)
    top = np.array([offset_xy_m[0], offset_xy_m[1], 0.0])
    return (top + quat_rotate(quat, np.array([0.0, 0.0, -length / 2])), quat,
            top + quat_rotate(quat, np.array([0.0, 0.0, -length])))


def rotational_gains(config: PegInHoleConfig, stiffness_nm_per_rad: float) -> tuple[float, float]:
    """(kp, kv) of each rotational position actuator for a rotational stiffness k: kp = k and
    kv = 2 ζ sqrt(k I) with I the rotating inertia, exactly as `build_mjcf` compiles them."""
    g, w = config.geometry, config.wrist
    inertia = (_peg_inertia_about_top(g.peg_mass_kg, g.peg_radius_m, g.peg_length_m) + 1e-4
               + w.rotational_armature_kg_m2)
    return stiffness_nm_per_rad, 2.0 * w.damping_ratio * math.sqrt(stiffness_nm_per_rad * inertia)


def _fast_hole_geoms(config: PegInHoleConfig) -> list[str]:
    """The "fast" model's colliders: a capsule spoke on each wedge boundary (its inner cap's tip
    at the polygon corner, its top at z = 0) and a recessed box on each polygon side (bore)."""
    g = config.geometry
    n = g.ring_segments
    half = math.pi / n
    corner = g.hole_radius_m / math.cos(half)
    w = SPOKE_RADIUS_M
    r_in, r_out = corner + w, g.surface_outer_radius_m - w
    box_half_width = g.hole_radius_m * math.tan(half)
    box_half_height = 0.5 * (g.hole_depth_m - EDGE_RECESS_M)
    box_r = g.hole_radius_m + EDGE_THICKNESS_M
    dmin, dmax, width = config.contact.solimp
    # A spoke's contact stands for the two wedges' coincident contacts of the reference model:
    # double its force per penetration (d/(1-d) -> 2d/(1-d), i.e. dmin -> 2 dmin/(1 + dmin); the
    # stiffness, set by dmax and solref, is unchanged) and let it win the parameter mix.
    spoke_solimp = f"{2 * dmin / (1 + dmin):.9g} {dmax:.9g} {width:.9g}"
    geoms = []
    for i in range(n):
        c, s = math.cos(2 * math.pi * i / n + half), math.sin(2 * math.pi * i / n + half)
        geoms.append(f'<geom name="spoke{i}" type="capsule" size="{w:.6g}" class="hole" '
                     f'priority="1" solimp="{spoke_solimp}" '
                     f'fromto="{r_in * c:.9g} {r_in * s:.9g} {-w:.9g} '
                     f'{r_out * c:.9g} {r_out * s:.9g} {-w:.9g}"/>')
    for i in range(n):
        normal = 2 * math.pi * i / n
        geoms.append(f'<geom name="bore{i}" type="box" class="hole" '
                     f'size="{EDGE_THICKNESS_M:.6g} {box_half_width:.9g} {box_half_height:.9g}" '
                     f'pos="{box_r * math.cos(normal):.9g} {box_r * math.sin(normal):.9g} '
                     f'{-EDGE_RECESS_M - box_half_height:.9g}" euler="0 0 {normal:.9g}"/>')
    return geoms


def _peg_inertia_about_top(mass: float, radius: float, length: float) -> float:
    """Transverse moment of inertia of a solid cylinder about an axis through its top face."""
    return mass * (3 * radius**2 + length**2) / 12.0 + mass * (length / 2) ** 2
