"""Unitree Go2, authored from its published figures.

The figures (masses, centres of mass, inertia tensors, link offsets, joint
ranges, torque limits, foot spheres) are those of Unitree's Go2 model as
MuJoCo Menagerie publishes it (`unitree_go2/go2.xml` and
`go2_mjx.xml`, BSD-3); the model here is rebuilt from the numbers with
primitive collision geoms, in the layout RobotSpec asks for (a foot body per
leg carrying the foot sphere, contact and foot sensors). The PD gains are
those Unitree trains its Go2 policies with (Kp 20, Kd 0.5, unitree_rl_gym);
Menagerie's MJX variant (Kp 50 with Kd 0.5) kicks the folded legs so hard
under the initial random policy that most episodes end in the first steps by
the tasks' joint-jump and lifted-rear-foot terminations.

Left/right mirror symmetry holds by construction: every leg comes from the
front-left figures, reflected in y for the right legs and, for the hip link's
centre of mass and inertia, in x for the rear legs (as the source has them).
Two source figures that would break the mirror are replaced: the trunk's
products of inertia Ixy (1.2e-4) and Iyz (-3.1e-5 kg m^2, against 0.024 to
0.107 on the diagonal) are 0, and the right calves' collision shapes are the
left ones mirrored (the source's differ by 1-2 mm). Joint axes are the source's
(hip +x, thigh and knee +y), so a standing leg is thigh 0.9, knee -1.8 rad
(its "home" keyframe) where the Cyberdog 2's is -45 deg, +70 deg: the tasks
take both from the spec.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

from skoop.robots import cyberdog2
from skoop.robots.mjcf import actuators, collision_defaults, num, sensors, vec
from skoop.robots.spec import RobotSpec

# --- published figures (front-left leg); inertia tensors as ixx iyy izz ixy ixz iyz about the COM:
# the source's principal moments and axes written out as full tensors (rounded to 4-5 digits)
M_TRUNK = 6.921
TRUNK_COM = (0.021112, 0.0, -0.005366)
TRUNK_I = (0.02448, 0.098077, 0.107, 0.0, 0.0014849, 0.0)
HIP_X, HIP_Y = 0.1934, 0.0465  # abduction joint from the trunk
M_HIP, HIP_COM = 0.678, (-0.0054, 0.00194, -0.000105)
HIP_I = (0.00048, 0.000884, 0.000596, -3.01e-06, 1.11e-06, -1.42e-06)
THIGH_Y = 0.0955  # thigh joint from the abduction joint
M_THIGH, THIGH_COM = 1.152, (-0.00374, -0.0223, -0.0327)
THIGH_I = (0.00584, 0.0058, 0.00103, 8.72e-05, -0.000289, 0.000808)
CALF_Z = -0.213  # knee below the thigh joint
M_CALF, CALF_COM = 0.241352, (0.00629595, -0.000622121, -0.141417)  # the foot's mass included
CALF_I = (0.0014635, 0.00149, 5.3269e-05, 2.175e-07, 5.967e-06, 1.2248e-05)
FOOT, R_FOOT = (-0.002, 0.0, -0.213), 0.022  # foot sphere centre from the knee
HIP_LIMIT = 1.0472
THIGH_LIMITS = {"F": (-1.5708, 3.4907), "R": (-0.5236, 4.5379)}
CALF_LIMITS = (-2.7227, -0.83776)
EFFORT = {"hip": 23.7, "thigh": 23.7, "calf": 45.43}  # N m (go2.xml)
KP, KD = 20.0, 0.5  # position gains of Unitree's RL training set-up for the Go2 (unitree_rl_gym)
ARMATURE = 0.01
# nominal joint damping / friction loss: the tasks' randomisation ranges' centres, as the Cyberdog 2's
DAMPING, FRICTIONLOSS = 0.04, 0.055

# --- collision primitives (the source's shapes, front-left)
TRUNK_HALF = (0.1881, 0.04675, 0.057)  # box
HEAD_CYL_POS, HEAD_CYL = (0.285, 0.0, 0.01), (0.05, 0.045)  # cylinder along z: radius, half-length
HEAD_BALL_POS, HEAD_BALL = (0.293, 0.0, -0.06), 0.047
HIP_CYL_Y, HIP_CYL = 0.08, (0.046, 0.02)  # cylinder along y, centred this far out from the joint
THIGH_HALF = (0.017, 0.01225, 0.1065)  # box hanging from the thigh joint
# calf: two capsules (the source's cylinders): centre, tilt about y (rad), radius, half-length
CALF_SEGMENTS = (((0.008, 0.0, -0.06), -0.2100, 0.012, 0.06), ((0.02, 0.0, -0.148), 0.0500, 0.011, 0.0325))

LEGS = ("FL", "FR", "RL", "RR")
MJCF = Path(__file__).parent / "assets" / "go2.xml"


def _upright_reach(hip_x: float, thigh: float, foot: tuple[float, float, float]) -> float:
    """Hip offset plus rear-leg length: how high the base can stand on its rear legs."""
    return hip_x + abs(thigh) + math.hypot(foot[0], foot[2])


# the paper tuned the two-legged tasks' heights for the Cyberdog 2: take them in proportion
SIZE_VS_CYBERDOG2 = _upright_reach(HIP_X, CALF_Z, FOOT) / _upright_reach(
    cyberdog2.HIP_X, cyberdog2.CALF_Z, cyberdog2.FOOT
)

GO2 = RobotSpec(
    name="go2",
    mjcf=MJCF,
    default_pose={"hip": 0.0, "thigh": 0.9, "calf": -1.8},
    # lying down: the Cyberdog 2's sit pose in this robot's joint signs (an estimate; no source gives one)
    sit_pose={"hip": 0.0, "thigh": math.radians(80), "calf": math.radians(-135)},
    kp=KP,
    kd=KD,
    torque_limit=EFFORT,
    action_scale=0.25,
    foot_radius=R_FOOT,
    upright=cyberdog2.CYBERDOG2.upright.scaled(SIZE_VS_CYBERDOG2),
)


def _mirror(v: tuple[float, ...], sx: int, sy: int) -> tuple[float, ...]:
    """A position (3) or inertia tensor (6: ixx iyy izz ixy ixz iyz) reflected in x and/or y."""
    if len(v) == 3:
        return (sx * v[0], sy * v[1], v[2])
    ixx, iyy, izz, ixy, ixz, iyz = v
    return (ixx, iyy, izz, sx * sy * ixy, sx * ixz, sy * iyz)


def _inertial(mass: float, com: tuple[float, ...], tensor: tuple[float, ...], sx: int = 1, sy: int = 1) -> str:
    pos, full = vec(*_mirror(com, sx, sy)), vec(*_mirror(tensor, sx, sy))
    return f'<inertial pos="{pos}" mass="{num(mass)}" fullinertia="{full}"/>'


def _calf_geoms(name: str, sy: int) -> str:
    lines = []
    for k, ((x, y, z), tilt, r, half) in enumerate(CALF_SEGMENTS):
        dx, dz = half * math.sin(tilt), half * math.cos(tilt)
        fromto = vec(x - dx, sy * y, z - dz, x + dx, sy * y, z + dz)
        lines.append(
            f'<geom name="{name}_calf{k}" class="collision" type="capsule" size="{num(r)}" fromto="{fromto}"/>'
        )
    return "\n            ".join(lines)


def _leg(name: str) -> str:
    sx = 1 if name[0] == "F" else -1
    sy = 1 if name[1] == "L" else -1
    lo, hi = THIGH_LIMITS[name[0]]
    hip_fromto = vec(0, sy * (HIP_CYL_Y - HIP_CYL[1]), 0, 0, sy * (HIP_CYL_Y + HIP_CYL[1]), 0)
    return f"""
      <body name="{name}_hip" pos="{vec(sx * HIP_X, sy * HIP_Y, 0)}">
        {_inertial(M_HIP, HIP_COM, HIP_I, sx, sy)}
        <joint name="{name}_hip" class="hip"/>
        <geom name="{name}_hip" class="collision" type="cylinder" size="{num(HIP_CYL[0])}" fromto="{hip_fromto}"/>
        <body name="{name}_thigh" pos="{vec(0, sy * THIGH_Y, 0)}">
          {_inertial(M_THIGH, THIGH_COM, THIGH_I, 1, sy)}
          <joint name="{name}_thigh" class="thigh" range="{vec(lo, hi)}"/>
          <geom name="{name}_thigh" class="collision" type="box" pos="{vec(0, 0, -THIGH_HALF[2])}" \
size="{vec(*THIGH_HALF)}"/>
          <body name="{name}_calf" pos="{vec(0, 0, CALF_Z)}">
            {_inertial(M_CALF, CALF_COM, CALF_I, 1, sy)}
            <joint name="{name}_calf" class="calf"/>
            {_calf_geoms(name, sy)}
            <body name="{name}_foot" pos="{vec(*FOOT)}">
              <geom name="{name}_foot" class="foot"/>
              <site name="{name}_foot" size="0.005"/>
            </body>
          </body>
        </body>
      </body>"""


def mjcf() -> str:
    """The robot's MJCF (no terrain, lights or keyframes: the tasks add those)."""
    total = M_TRUNK + 4 * (M_HIP + M_THIGH + M_CALF)
    return f"""<!-- Unitree Go2 for skoop, generated by skoop/robots/go2.py from the robot's
     published figures; edit that module, not this file. Total mass {num(total)} kg. -->
<mujoco model="go2">
  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>
  <!-- as the Cyberdog 2: dt 0.005, implicitfast for the actuators' kv, few solver iterations -->
  <option timestep="0.005" integrator="implicitfast" solver="Newton" cone="pyramidal" \
iterations="10" ls_iterations="10"/>
  <default>
    <joint armature="{num(ARMATURE)}" damping="{num(DAMPING)}" frictionloss="{num(FRICTIONLOSS)}"/>
    <!-- PD Kp {num(KP)}, Kd {num(KD)}; torque limits per joint kind; targets are not clipped -->
    <position kp="{num(KP)}" kv="{num(KD)}"/>
    <default class="hip">
      <joint axis="1 0 0" range="{vec(-HIP_LIMIT, HIP_LIMIT)}"/>
      <position forcerange="{vec(-EFFORT["hip"], EFFORT["hip"])}"/>
    </default>
    <default class="thigh">
      <joint axis="0 1 0"/>
      <position forcerange="{vec(-EFFORT["thigh"], EFFORT["thigh"])}"/>
    </default>
    <default class="calf">
      <joint axis="0 1 0" range="{vec(*CALF_LIMITS)}"/>
      <position forcerange="{vec(-EFFORT["calf"], EFFORT["calf"])}"/>
    </default>
{collision_defaults(R_FOOT, "0.35 0.38 0.45 1")}
  </default>
  <worldbody>
    <body name="base" pos="0 0 0.4">
      <freejoint name="root"/>
      {_inertial(M_TRUNK, TRUNK_COM, TRUNK_I)}
      <geom name="base" class="collision" type="box" size="{vec(*TRUNK_HALF)}"/>
      <geom name="head" class="collision" type="cylinder" pos="{vec(*HEAD_CYL_POS)}" size="{vec(*HEAD_CYL)}"/>
      <geom name="chin" class="collision" type="sphere" pos="{vec(*HEAD_BALL_POS)}" size="{num(HEAD_BALL)}"/>
      <site name="imu" size="0.01"/>{"".join(_leg(n) for n in LEGS)}
    </body>
  </worldbody>
  <actuator>
{actuators(GO2, classes={k: k for k in GO2.joint_kinds})}
  </actuator>
  <sensor>
{sensors(GO2)}
  </sensor>
</mujoco>
"""


def write_mjcf() -> None:
    """Regenerate the shipped file (scripts/generate-robot-mjcf calls this)."""
    MJCF.write_text(mjcf())
    print(f"wrote {MJCF}", file=sys.stderr)
