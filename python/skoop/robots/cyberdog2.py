"""Xiaomi Cyberdog 2, authored from its published figures.

No MJCF of the Cyberdog 2 ships on a registry and its public URDF carries no
licence, so the model is built here from the numbers alone (masses, offsets,
joint limits, foot spheres; TASKS.md "Robot"). Figures marked [spec] are
published; [est] marks modelling estimates (link sizes, centres of mass,
inertia tensors, which no source gives).

The shipped file ``assets/cyberdog2.xml`` is this module's output;
``python -m skoop.robots.cyberdog2`` rewrites it, and a test checks the two
agree. Left/right mirror symmetry holds by construction: each leg comes from
one template whose y coordinates are multiplied by +1 (left) or -1 (right), and
all axes are equal on both sides, so the reflection swaps FL<->FR, RL<->RR and
negates the hip (abduction) joints.

Conventions: base x forward, y left, z up; hip axes +x; thigh and calf axes -y
(with thigh -45 deg and calf +70 deg the foot sits under the hip with the knee
behind it, and the rear thigh range [-pi, 0.977] lets the rear legs swing back
far enough for the two-legged tasks). Rotor-inertia links (3 x 0.0567 kg per
leg) are folded into their parents: the abduction rotor into the trunk at the
hip joint, the thigh rotor into the hip link, the knee rotor into the thigh at
the thigh joint (its motor is coaxial with it); their reflected inertia is what
the armature stands for. Robot geoms collide with terrain only (contype 2,
conaffinity 1; terrain uses 1 and 2), never with each other.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

from skoop.robots.inertia import add_inertia, box_inertia, cylinder_inertia, point_inertia
from skoop.robots.mjcf import actuators, collision_defaults, num, sensors, vec
from skoop.robots.spec import RobotSpec

# --- published figures [spec]
M_TRUNK = 4.03
M_HIP, M_THIGH, M_CALF, M_FOOT = 0.354, 0.482, 0.116, 0.06
M_ROTOR = 0.0567  # each of three rotor-inertia links per leg
HIP_X, HIP_Y = 0.164, 0.042  # abduction joint offset from the trunk
THIGH_Y = 0.094  # thigh joint offset from the abduction joint
CALF_Z = -0.12  # calf joint below the thigh joint
FOOT = (-0.0055, 0.0, -0.17391)  # foot centre from the calf joint
R_FOOT = 0.019
HIP_LIMIT = 0.6807
THIGH_LIMITS = {"F": (-2.7925, 1.3265), "R": (-3.1416, 0.9774)}
CALF_LIMITS = (0.5236, 2.5307)
EFFORT = 12.0  # N m
KP, KD = 30.0, 3.0
ARMATURE = 0.005  # MuJoCo needs > 0 (TASKS.md); the reference trained with 0 in Isaac Gym
# nominal joint damping / friction loss: centres of the randomisation ranges
DAMPING, FRICTIONLOSS = 0.04, 0.055

# --- modelling estimates [est]
TRUNK_BOX = (0.40, 0.12, 0.10)  # collision box, full sizes
TRUNK_INERTIA_BOX = (0.38, 0.10, 0.09)  # uniform box standing in for the trunk's inertia
HEAD_POS, HEAD_HALF = (0.24, 0.0, 0.04), (0.04, 0.05, 0.04)  # collision only
HIP_R, HIP_L, HIP_CY = 0.045, 0.05, 0.06  # thigh-motor cylinder (axis y) on the hip link
THIGH_INERTIA_BOX = (0.04, 0.035, 0.12)
THIGH_COM_Z = -0.03  # the knee motor sits near the hip
THIGH_R, CALF_R = 0.02, 0.012  # capsule radii
CALF_CAPSULE_LEN = 0.14  # ends short of the foot sphere
ROTOR_R, ROTOR_H = 0.03, 0.015  # rotor discs

LEGS = ("FL", "FR", "RL", "RR")
MJCF = Path(__file__).parent / "assets" / "cyberdog2.xml"

CYBERDOG2 = RobotSpec(
    name="cyberdog2",
    mjcf=MJCF,
    default_pose={"hip": 0.0, "thigh": math.radians(-45), "calf": math.radians(70)},
    sit_pose={"hip": 0.0, "thigh": math.radians(-80), "calf": math.radians(135)},
    kp=KP,
    kd=KD,
    torque_limit=EFFORT,
    action_scale=0.25,
    foot_radius=R_FOOT,
)


# trunk plus the four abduction rotors at the hip joints (symmetric: COM at the origin)
M_BASE = M_TRUNK + 4 * M_ROTOR
I_BASE: tuple[float, ...] = box_inertia(M_TRUNK, *TRUNK_INERTIA_BOX)
for _sx in (1, -1):
    for _sy in (1, -1):
        I_BASE = add_inertia(
            I_BASE,
            cylinder_inertia(M_ROTOR, ROTOR_R, ROTOR_H, 0),
            point_inertia(M_ROTOR, (_sx * HIP_X, _sy * HIP_Y, 0)),
        )
# hip link plus the thigh-motor rotor: one cylinder coaxial with the thigh joint
M_HIP_LINK = M_HIP + M_ROTOR
I_HIP_LINK = cylinder_inertia(M_HIP_LINK, HIP_R, HIP_L, 1)
# thigh plus the knee-motor rotor at the thigh joint
M_THIGH_LINK = M_THIGH + M_ROTOR
Z_THIGH_COM = M_THIGH * THIGH_COM_Z / M_THIGH_LINK
I_THIGH_LINK = add_inertia(
    box_inertia(M_THIGH, *THIGH_INERTIA_BOX),
    point_inertia(M_THIGH, (0, 0, THIGH_COM_Z - Z_THIGH_COM)),
    cylinder_inertia(M_ROTOR, ROTOR_R, ROTOR_H, 1),
    point_inertia(M_ROTOR, (0, 0, -Z_THIGH_COM)),
)
# calf: a thin rod from knee to foot (its 1.8 deg tilt ignored); foot: solid sphere
L_CALF = math.hypot(FOOT[0], FOOT[2])
I_CALF = cylinder_inertia(M_CALF, CALF_R, L_CALF, 2)
I_FOOT = (0.4 * M_FOOT * R_FOOT**2,) * 3
TOTAL_MASS = M_BASE + 4 * (M_HIP_LINK + M_THIGH_LINK + M_CALF + M_FOOT)


def _leg(name: str) -> str:
    sx = 1 if name[0] == "F" else -1
    sy = 1 if name[1] == "L" else -1
    lo, hi = THIGH_LIMITS[name[0]]
    end = tuple(c * CALF_CAPSULE_LEN / L_CALF for c in FOOT)
    hip_fromto = vec(0, sy * (HIP_CY - HIP_L / 2), 0, 0, sy * (HIP_CY + HIP_L / 2), 0)
    thigh_fromto = vec(0, 0, 0, 0, 0, CALF_Z)
    calf_fromto = vec(0, 0, 0, *end)
    return f"""
      <body name="{name}_hip" pos="{vec(sx * HIP_X, sy * HIP_Y, 0)}">
        <inertial pos="{vec(0, sy * HIP_CY, 0)}" mass="{num(M_HIP_LINK)}" diaginertia="{vec(*I_HIP_LINK)}"/>
        <joint name="{name}_hip" class="hip"/>
        <geom name="{name}_hip" class="collision" type="cylinder" size="{num(HIP_R)}" fromto="{hip_fromto}"/>
        <body name="{name}_thigh" pos="{vec(0, sy * THIGH_Y, 0)}">
          <inertial pos="{vec(0, 0, Z_THIGH_COM)}" mass="{num(M_THIGH_LINK)}" diaginertia="{vec(*I_THIGH_LINK)}"/>
          <joint name="{name}_thigh" class="thigh" range="{vec(lo, hi)}"/>
          <geom name="{name}_thigh" class="collision" type="capsule" size="{num(THIGH_R)}" fromto="{thigh_fromto}"/>
          <body name="{name}_calf" pos="{vec(0, 0, CALF_Z)}">
            <inertial pos="{vec(FOOT[0] / 2, 0, FOOT[2] / 2)}" mass="{num(M_CALF)}" diaginertia="{vec(*I_CALF)}"/>
            <joint name="{name}_calf" class="calf"/>
            <geom name="{name}_calf" class="collision" type="capsule" size="{num(CALF_R)}" fromto="{calf_fromto}"/>
            <body name="{name}_foot" pos="{vec(*FOOT)}">
              <inertial pos="0 0 0" mass="{num(M_FOOT)}" diaginertia="{vec(*I_FOOT)}"/>
              <geom name="{name}_foot" class="foot"/>
              <site name="{name}_foot" size="0.005"/>
            </body>
          </body>
        </body>
      </body>"""


def mjcf() -> str:
    """The robot's MJCF (no terrain, lights or keyframes: the tasks add those)."""
    return f"""<!-- Xiaomi Cyberdog 2 for skoop, generated by skoop/robots/cyberdog2.py from the
     robot's published figures; edit that module, not this file. Total mass {num(TOTAL_MASS)} kg. -->
<mujoco model="cyberdog2">
  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>
  <!-- dt 0.005 [spec]; implicitfast integrates the actuators' kv (Kd) implicitly: with Kd 3 and a calf
       inertia near 0.008 kg m^2 (armature included) explicit Euler sits at its stability edge -->
  <option timestep="0.005" integrator="implicitfast" solver="Newton" cone="pyramidal" \
iterations="10" ls_iterations="10"/>
  <default>
    <joint armature="{num(ARMATURE)}" damping="{num(DAMPING)}" frictionloss="{num(FRICTIONLOSS)}"/>
    <!-- PD Kp {num(KP)}, Kd {num(KD)}, torque limit {num(EFFORT)} N m [spec]; targets are not clipped -->
    <position kp="{num(KP)}" kv="{num(KD)}" forcerange="{vec(-EFFORT, EFFORT)}"/>
    <default class="hip">
      <joint axis="1 0 0" range="{vec(-HIP_LIMIT, HIP_LIMIT)}"/>
    </default>
    <default class="thigh">
      <joint axis="0 -1 0"/>
    </default>
    <default class="calf">
      <joint axis="0 -1 0" range="{vec(*CALF_LIMITS)}"/>
    </default>
{collision_defaults(R_FOOT, "0.75 0.55 0.2 1")}
  </default>
  <worldbody>
    <body name="base" pos="0 0 0.3">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="{num(M_BASE)}" diaginertia="{vec(*I_BASE)}"/>
      <geom name="base" class="collision" type="box" size="{vec(*(s / 2 for s in TRUNK_BOX))}"/>
      <geom name="head" class="collision" type="box" pos="{vec(*HEAD_POS)}" size="{vec(*HEAD_HALF)}"/>
      <site name="imu" size="0.01"/>{"".join(_leg(n) for n in LEGS)}
    </body>
  </worldbody>
  <actuator>
{actuators(CYBERDOG2)}
  </actuator>
  <sensor>
{sensors(CYBERDOG2)}
  </sensor>
</mujoco>
"""


def write_mjcf() -> None:
    """Regenerate the shipped file (scripts/generate-robot-mjcf calls this)."""
    MJCF.write_text(mjcf())
    print(f"wrote {MJCF} (total mass {TOTAL_MASS:.4f} kg)", file=sys.stderr)
