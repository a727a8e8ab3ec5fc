"""A second physics engine for sim-to-sim evaluation: the task's robot in
PyBullet (Bullet's Featherstone multibody with its own rigid contact model),
behind BatchedSim's interface, so that a task runs on it unchanged
(``env.engine=bullet``; the optional extra ``pip install 'skoop[bullet]'``).

The MuJoCo model stays the single description of the robot: each env's
Bullet body is written as a URDF from the model's arrays (links, inertias,
hinges, limits, collision primitives) and that env's parameters (masses,
centre of mass). The semantics the tasks rely on are kept:

- qpos/qvel in MuJoCo's layout: the free joint's origin position and
  world-frame velocity, its orientation (w, x, y, z) and body-frame angular
  velocity, then the hinges in model order. Writing into them (a reset, a
  push) moves the Bullet bodies before the next step.
- Actuators: MuJoCo's affine position law gain * ctrl + bias (Kp, Kd from
  the per-env gains the task writes), clipped to the force range, plus the
  joints' passive damping; joint friction loss as a velocity motor of that
  strength holding the joint still (Bullet's form of dry friction).
- Sensors of the model's kinds that the tasks read: per-body contact
  ("found", net force; its norm is what tasks use; world frame here), and
  site position, linear and angular velocity (world frame).
- Contact friction is MuJoCo's max of the two geoms' (Bullet multiplies:
  the plane gets 1, a link the larger of its own and the floor's);
  restitution from the damping ratio MuJoCo's solref carries.

What differs, on purpose (the reason for a second engine): Bullet's rigid
contacts with its sequential-impulse solver instead of MuJoCo's soft convex
ones; no joint armature (the reference trained with none in Isaac Gym);
the PD law evaluated explicitly at each Bullet step (``pd_rate_hz``, default
5 kHz, which an explicit Kd needs on these light links), where MuJoCo
integrates its velocity term implicitly at its own timestep; sensors read
after a physics step rather than at its start, and contact forces zero until
the first step after a reset (Bullet's solver computes them while stepping).
Scenes: the robot and flat planes only (stand dance); one Bullet world per
env, stepped in turn (Bullet's Python API is single-threaded per world).
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import tempfile

import mujoco
import numpy as np

from skoop.envs.sim import BatchedSim

#: the model fields a task may edit per env (BatchedSim.expand) that this engine models
PER_ENV_FIELDS = (
    "geom_friction",
    "geom_solref",
    "body_mass",
    "body_ipos",
    "dof_frictionloss",
    "dof_damping",
    "actuator_gainprm",
    "actuator_biasprm",
)
# keyed by int: MuJoCo's enums do not hash as the model arrays' integers
_GEOM_TYPES = {
    int(mujoco.mjtGeom.mjGEOM_BOX): "box",
    int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
}


@contextlib.contextmanager
def _quiet_stdout():
    """Bullet's C code prints to the process's stdout as each world is made."""
    sys.stdout.flush()
    saved = os.dup(1)
    with open(os.devnull, "w") as devnull:
        os.dup2(devnull.fileno(), 1)
    try:
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def _import_pybullet():
    try:
        import pybullet
        from pybullet_utils import bullet_client
    except ImportError as e:
        raise ImportError("env.engine=bullet needs PyBullet: pip install 'skoop[bullet]'") from e
    return pybullet, bullet_client


def _xyzw(wxyz: np.ndarray) -> list[float]:
    w, x, y, z = (float(v) for v in wxyz)
    return [x, y, z, w]


def _wxyz(xyzw) -> np.ndarray:
    x, y, z, w = xyzw
    return np.array([w, x, y, z])


def robot_root(model: mujoco.MjModel) -> int:
    """The body carrying the model's one free joint (the robot's base)."""
    free = [j for j in range(model.njnt) if model.jnt_type[j] == int(mujoco.mjtJoint.mjJNT_FREE)]
    if len(free) != 1:
        raise ValueError(f"the bullet engine needs one free joint (the robot's base); the model has {len(free)}")
    return int(model.jnt_bodyid[free[0]])


def robot_bodies(model: mujoco.MjModel, root: int) -> list[int]:
    """The robot's bodies, the root first, each after its parent (MuJoCo's order)."""
    return [b for b in range(model.nbody) if model.body_rootid[b] == root]


def urdf(model: mujoco.MjModel, body_mass: np.ndarray, body_ipos: np.ndarray) -> str:
    """The robot subtree of `model` as a URDF, with these masses and centres of
    mass (one env's). A body's URDF link frame is its MuJoCo body frame."""
    pybullet, _ = _import_pybullet()
    root = robot_root(model)
    # URDF's fixed-axis roll, pitch, yaw of a MuJoCo (w, x, y, z) rotation
    rpy = lambda wxyz: " ".join(f"{v:.17g}" for v in pybullet.getEulerFromQuaternion(_xyzw(wxyz)))  # noqa: E731
    xyz = lambda v: " ".join(f"{float(c):.17g}" for c in v)  # noqa: E731
    lines = [f'<robot name="{model.body(root).name}">']
    for b in robot_bodies(model, root):
        name = model.body(b).name
        inertia = model.body_inertia[b]
        lines += [
            f'<link name="{name}"><inertial><origin xyz="{xyz(body_ipos[b])}" rpy="{rpy(model.body_iquat[b])}"/>',
            f'<mass value="{body_mass[b]:.17g}"/><inertia ixx="{inertia[0]:.17g}" iyy="{inertia[1]:.17g}" '
            f'izz="{inertia[2]:.17g}" ixy="0" ixz="0" iyz="0"/></inertial>',
        ]
        for g in np.flatnonzero(model.geom_bodyid == b):
            if not (model.geom_contype[g] or model.geom_conaffinity[g]):
                continue  # visual only
            kind = _GEOM_TYPES.get(int(model.geom_type[g]))
            if kind is None:
                raise ValueError(f"the bullet engine has no counterpart of geom {model.geom(g).name!r}'s type")
            s = model.geom_size[g]
            shape = {
                "box": f'<box size="{xyz(2 * s)}"/>',
                "sphere": f'<sphere radius="{s[0]:.17g}"/>',
                "capsule": f'<capsule radius="{s[0]:.17g}" length="{2 * s[1]:.17g}"/>',
                "cylinder": f'<cylinder radius="{s[0]:.17g}" length="{2 * s[1]:.17g}"/>',
            }[kind]
            lines.append(
                f'<collision><origin xyz="{xyz(model.geom_pos[g])}" rpy="{rpy(model.geom_quat[g])}"/>'
                f"<geometry>{shape}</geometry></collision>"
            )
        lines.append("</link>")
        if b == root:
            continue
        origin = f'<origin xyz="{xyz(model.body_pos[b])}" rpy="{rpy(model.body_quat[b])}"/>'
        parent = model.body(model.body_parentid[b]).name
        if model.body_jntnum[b] == 0:
            ends = f'<parent link="{parent}"/><child link="{name}"/>'
            lines.append(f'<joint name="{name}_weld" type="fixed">{origin}{ends}</joint>')
            continue
        j = int(model.body_jntadr[b])
        if (
            model.body_jntnum[b] != 1
            or model.jnt_type[j] != int(mujoco.mjtJoint.mjJNT_HINGE)
            or np.any(model.jnt_pos[j])
        ):
            raise ValueError(f"the bullet engine takes one hinge at each body's origin; body {name!r} has other joints")
        lo, hi = model.jnt_range[j] if model.jnt_limited[j] else (-1e9, 1e9)
        lines.append(
            f'<joint name="{model.joint(j).name}" type="{"revolute" if model.jnt_limited[j] else "continuous"}">'
            f'{origin}<parent link="{parent}"/><child link="{name}"/><axis xyz="{xyz(model.jnt_axis[j])}"/>'
            f'<limit lower="{lo:.17g}" upper="{hi:.17g}" effort="1e9" velocity="1e9"/></joint>'
        )
    lines.append("</robot>")
    return "\n".join(lines)


def restitution_of(damping_ratio: np.ndarray) -> np.ndarray:
    """The coefficient of restitution of a soft contact with this damping ratio
    (the inverse of the map randomisation writes into solref)."""
    z = np.clip(damping_ratio, 0.0, 1.0)
    return np.where(z >= 1.0, 0.0, np.exp(-np.pi * z / np.sqrt(np.maximum(1.0 - z * z, 1e-12))))


class BulletSim:
    """N copies of the task's robot on a plane, one PyBullet world each,
    behind BatchedSim's interface (see the module's docstring). `nthread` is
    accepted for that interface; the worlds step in turn on one thread."""

    def __init__(self, model: mujoco.MjModel, num_envs: int, nthread: int = 0, pd_rate_hz: float = 5000.0):
        pybullet, bullet_client = _import_pybullet()
        if num_envs < 1:
            raise ValueError(f"num_envs must be at least 1, got {num_envs}")
        if not pd_rate_hz > 0:
            raise ValueError(f"pd_rate_hz must be positive, got {pd_rate_hz}")
        self.p = pybullet
        self.model = model
        self.num_envs = num_envs
        m = model
        self.root = robot_root(m)
        self.bodies = robot_bodies(m, self.root)
        self._check_scene()
        # Bullet steps per MuJoCo step: the PD law is explicit here (MuJoCo integrates
        # its velocity term implicitly), and Kd = 3 on these light links (effective
        # inertia ~4e-4 kg m^2 at a free calf) is stable only at ~5 kHz
        self.substeps = max(1, math.ceil(m.opt.timestep * pd_rate_hz - 1e-9))
        self.hinges = [j for j in range(m.njnt) if m.jnt_bodyid[j] != self.root]
        self.qadr = np.array([m.jnt_qposadr[j] for j in self.hinges])
        self.dadr = np.array([m.jnt_dofadr[j] for j in self.hinges])
        # each actuator drives a hinge (a joint transmission)
        if np.any(m.actuator_trntype != int(mujoco.mjtTrn.mjTRN_JOINT)):
            raise ValueError("the bullet engine drives joint actuators only")
        self.act_joint = [self.hinges.index(int(j)) for j in m.actuator_trnid[:, 0]]
        n = num_envs
        self.qpos = np.tile(m.qpos0, (n, 1)).astype(np.float64)
        self.qvel = np.zeros((n, m.nv))
        self.ctrl = np.zeros((n, m.nu))
        self.sensordata = np.zeros((n, m.nsensordata))
        self.actuator_force = np.zeros((n, m.nu))
        self.xfrc_applied = np.zeros((n, m.nbody, 6))
        self.xipos = np.zeros((n, m.nbody, 3))  # the robot's bodies' centres of mass (world)
        self.mocap_pos = self.mocap_quat = None
        self._fields = {f: np.repeat(np.array(getattr(m, f))[None], n, axis=0) for f in PER_ENV_FIELDS}
        self._sensors = self._index_sensors()
        with _quiet_stdout():
            self.clients = [bullet_client.BulletClient(connection_mode=pybullet.DIRECT) for _ in range(n)]
        self.robots = [-1] * n
        self._built: list[tuple[np.ndarray, np.ndarray] | None] = [None] * n
        self._synced: list[tuple[np.ndarray, np.ndarray] | None] = [None] * n  # qpos, qvel as Bullet has them
        for c in self.clients:
            c.setGravity(*m.opt.gravity)
            c.setTimeStep(m.opt.timestep / self.substeps)
            plane = c.createMultiBody(0, c.createCollisionShape(pybullet.GEOM_PLANE))
            c.changeDynamics(plane, -1, lateralFriction=1.0, restitution=1.0)  # products with the links' values
        self.set_const()

    # ------------------------------------------------------------------ the scene

    def _check_scene(self) -> None:
        m = self.model
        others = [b for b in range(1, m.nbody) if m.body_rootid[b] != self.root]
        if others or m.nmocap:
            name = m.body(others[0]).name if others else "a mocap body"
            raise ValueError(f"the bullet engine simulates the robot on a plane only; this scene also has {name!r}")
        world = [g for g in range(m.ngeom) if m.geom_bodyid[g] == 0]
        planes = [g for g in world if m.geom_type[g] == int(mujoco.mjtGeom.mjGEOM_PLANE)]
        if len(planes) != len(world) or not planes:
            raise ValueError("the bullet engine simulates the robot on a plane only (a floor and no other terrain)")
        if any(np.any(m.geom_pos[g]) or np.any(m.geom_quat[g] != [1, 0, 0, 0]) for g in planes):
            raise ValueError("the bullet engine's floor is the plane z = 0; the model's plane is moved or tilted")
        self._floor_geoms = planes

    def _index_sensors(self) -> list[tuple[str, int, int]]:
        """(kind, address, object) of each sensor; kinds the tasks use only."""
        m = self.model
        out = []
        frames = {
            int(mujoco.mjtSensor.mjSENS_FRAMEPOS): "pos",
            int(mujoco.mjtSensor.mjSENS_FRAMELINVEL): "linvel",
            int(mujoco.mjtSensor.mjSENS_FRAMEANGVEL): "angvel",
        }
        for s in range(m.nsensor):
            t, adr, obj = int(m.sensor_type[s]), int(m.sensor_adr[s]), int(m.sensor_objid[s])
            objtype, reftype = int(m.sensor_objtype[s]), int(m.sensor_reftype[s])
            if t == mujoco.mjtSensor.mjSENS_CONTACT and objtype == mujoco.mjtObj.mjOBJ_BODY:
                if m.sensor_dim[s] != 4:
                    raise ValueError(f"contact sensor {m.sensor(s).name!r}: the bullet engine reports found + force")
                kind = "contact"
            elif t in frames:
                if objtype != mujoco.mjtObj.mjOBJ_SITE or reftype != mujoco.mjtObj.mjOBJ_UNKNOWN:
                    raise ValueError(f"sensor {m.sensor(s).name!r}: the bullet engine reads sites in the world frame")
                kind = frames[t]
            else:
                raise ValueError(f"the bullet engine has no counterpart of sensor {m.sensor(s).name!r}")
            out.append((kind, adr, obj))
        return out

    sensor_slice = BatchedSim.sensor_slice  # it reads the model only

    def expand(self, field: str) -> np.ndarray:
        """A (num_envs, ...) array of a model field with per-env values, read at
        set_const (masses, centres of mass, friction, restitution) or at every
        step (gains, damping, friction loss)."""
        if field not in self._fields:
            raise ValueError(f"the bullet engine does not model per-env {field}; it models {', '.join(PER_ENV_FIELDS)}")
        return self._fields[field]

    def set_const(self) -> None:
        """Apply the per-env parameters: an env whose masses or centres of
        mass changed gets a new body (its state kept), every env its contact
        properties and joint friction."""
        mass, ipos = self._fields["body_mass"], self._fields["body_ipos"]
        for i in range(self.num_envs):
            built = self._built[i]
            if built is None or not (np.array_equal(built[0], mass[i]) and np.array_equal(built[1], ipos[i])):
                self._build(i)
            self._apply_contact_properties(i)
        self._sync(range(self.num_envs))

    def _build(self, i: int) -> None:
        c, p = self.clients[i], self.p
        if self.robots[i] >= 0:
            c.removeBody(self.robots[i])
        text = urdf(self.model, self._fields["body_mass"][i], self._fields["body_ipos"][i])
        with tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False) as f:
            f.write(text)
        try:
            flags = p.URDF_USE_INERTIA_FROM_FILE
            robot = c.loadURDF(f.name, useFixedBase=False, flags=flags)
        finally:
            os.unlink(f.name)
        self.robots[i] = robot
        names = {c.getJointInfo(robot, k)[12].decode(): k for k in range(c.getNumJoints(robot))}
        self.link_of_body = {self.root: -1} | {b: names[self.model.body(b).name] for b in self.bodies[1:]}
        self.joint_ids = [names[self.model.body(self.model.jnt_bodyid[j]).name] for j in self.hinges]
        for link in self.link_of_body.values():
            c.changeDynamics(robot, link, linearDamping=0.0, angularDamping=0.0)
        self._built[i] = (self._fields["body_mass"][i].copy(), self._fields["body_ipos"][i].copy())
        self._synced[i] = None  # the new body takes the arrays' state at the next sync

    def _apply_contact_properties(self, i: int) -> None:
        c, robot, m = self.clients[i], self.robots[i], self.model
        friction, solref = self._fields["geom_friction"][i], self._fields["geom_solref"][i]
        floor_mu = max(float(friction[g, 0]) for g in self._floor_geoms)
        floor_z = np.mean([solref[g, 1] for g in self._floor_geoms])
        for b, link in self.link_of_body.items():
            geoms = np.flatnonzero(m.geom_bodyid == b)
            if len(geoms) == 0:
                continue
            mu = max(floor_mu, float(friction[geoms, 0].max()))
            # MuJoCo averages the two geoms' solref in a contact
            e = float(restitution_of(np.array((solref[geoms, 1].mean() + floor_z) / 2)))
            c.changeDynamics(robot, link, lateralFriction=mu, restitution=e)

    # ------------------------------------------------------------------ state

    def _push(self, i: int) -> None:
        """Write env i's qpos/qvel into Bullet where they differ from what it holds."""
        synced = self._synced[i]
        q, v = self.qpos[i], self.qvel[i]
        if synced is not None and np.array_equal(synced[0], q) and np.array_equal(synced[1], v):
            return
        c, robot = self.clients[i], self.robots[i]
        inertial_pos, inertial_orn = c.getDynamicsInfo(robot, -1)[3:5]
        body_orn = _xyzw(q[3:7])
        com, com_orn = c.multiplyTransforms(q[0:3].tolist(), body_orn, inertial_pos, inertial_orn)
        c.resetBasePositionAndOrientation(robot, com, com_orn)
        rot = self._matrix(body_orn)
        omega = rot @ v[3:6]  # MuJoCo: body frame; Bullet: world
        v_com = v[0:3] + np.cross(omega, rot @ np.asarray(inertial_pos))
        c.resetBaseVelocity(robot, v_com.tolist(), omega.tolist())
        for k, jid in enumerate(self.joint_ids):
            c.resetJointState(robot, jid, float(q[self.qadr[k]]), float(v[self.dadr[k]]))
        self._synced[i] = (q.copy(), v.copy())

    def _pull(self, i: int) -> None:
        """Read env i's state and sensors from Bullet into the arrays."""
        c, robot, m = self.clients[i], self.robots[i], self.model
        inertial_pos, inertial_orn = c.getDynamicsInfo(robot, -1)[3:5]
        com, com_orn = c.getBasePositionAndOrientation(robot)
        inv_pos, inv_orn = c.invertTransform(inertial_pos, inertial_orn)
        origin, orn = c.multiplyTransforms(com, com_orn, inv_pos, inv_orn)
        v_com, omega = (np.asarray(x) for x in c.getBaseVelocity(robot))
        rot = self._matrix(orn)
        q, v = self.qpos[i], self.qvel[i]
        q[0:3], q[3:7] = origin, _wxyz(orn)
        v[0:3] = v_com - np.cross(omega, rot @ np.asarray(inertial_pos))
        v[3:6] = rot.T @ omega
        states = c.getJointStates(robot, self.joint_ids)
        q[self.qadr] = [s[0] for s in states]
        v[self.dadr] = [s[1] for s in states]
        self._synced[i] = (q.copy(), v.copy())
        links = [self.link_of_body[b] for b in self.bodies[1:]]
        self.xipos[i, self.bodies[0]] = com  # Bullet reports the base's and each link's centre of mass
        self.xipos[i, self.bodies[1:]] = [s[0] for s in c.getLinkStates(robot, links)]
        frames: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}

        def frame(body: int):
            """World position, rotation, linear velocity of the body origin, angular velocity."""
            if body not in frames:
                link = self.link_of_body[body]
                if link == -1:
                    frames[body] = (np.asarray(origin), rot, v[0:3].copy(), omega)
                else:
                    s = c.getLinkState(robot, link, computeLinkVelocity=1, computeForwardKinematics=1)
                    w = np.asarray(s[7])
                    pos = np.asarray(s[4])
                    frames[body] = (pos, self._matrix(s[5]), np.asarray(s[6]) + np.cross(w, pos - np.asarray(s[0])), w)
            return frames[body]

        sd = self.sensordata[i]
        # net contact force on each touching link: normal force along the normal,
        # the two friction forces along their directions (the norm is what tasks read)
        contacts: dict[int, np.ndarray] = {}
        for pt in c.getContactPoints(bodyA=robot):
            f = pt[9] * np.asarray(pt[7]) + pt[10] * np.asarray(pt[11]) + pt[12] * np.asarray(pt[13])
            contacts[pt[3]] = contacts.get(pt[3], np.zeros(3)) + f
        for kind, adr, obj in self._sensors:
            if kind == "contact":
                force = contacts.get(self.link_of_body[obj])
                sd[adr : adr + 4] = (0.0, 0.0, 0.0, 0.0) if force is None else (1.0, *force)
                continue
            body = int(m.site_bodyid[obj])
            pos, r, lin, w = frame(body)
            offset = r @ m.site_pos[obj]
            sd[adr : adr + 3] = {"pos": pos + offset, "linvel": lin + np.cross(w, offset), "angvel": w}[kind]

    def _sync(self, ids) -> None:
        """Bullet takes envs `ids`' arrays, and the arrays its state and sensors."""
        for i in ids:
            self._push(int(i))
            self._pull(int(i))

    def _matrix(self, xyzw) -> np.ndarray:
        return np.reshape(self.p.getMatrixFromQuaternion(xyzw), (3, 3))

    def set_state(self, ids: np.ndarray, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Reset envs `ids` to the given state."""
        if len(ids) == 0:
            return
        self.qpos[ids] = qpos
        self.qvel[ids] = qvel
        self._sync(ids)

    # ------------------------------------------------------------------ stepping

    def step(self, controls: np.ndarray) -> None:
        """One MuJoCo timestep per entry of controls (num_envs, nstep, nu)."""
        p, m = self.p, self.model
        gain, bias = self._fields["actuator_gainprm"], self._fields["actuator_biasprm"]
        damping = self._fields["dof_damping"][:, self.dadr]
        frictionloss = self._fields["dof_frictionloss"][:, self.dadr]
        lo, hi = m.actuator_forcerange.T
        limited = m.actuator_forcelimited.astype(bool)
        for i, c in enumerate(self.clients):
            self._push(i)
            robot, joints = self.robots[i], self.joint_ids
            # dry friction: a velocity motor of the friction loss's strength holding each joint
            c.setJointMotorControlArray(
                robot, joints, p.VELOCITY_CONTROL, targetVelocities=[0.0] * len(joints), forces=frictionloss[i].tolist()
            )
            wrench = self.xfrc_applied[i]
            pushed = [b for b in self.bodies if np.any(wrench[b])]
            for ctrl in controls[i]:
                for _ in range(self.substeps):
                    states = c.getJointStates(robot, joints)
                    q = np.array([s[0] for s in states])
                    qd = np.array([s[1] for s in states])
                    qa, qda = q[self.act_joint], qd[self.act_joint]
                    force = gain[i, :, 0] * ctrl + bias[i, :, 0] + bias[i, :, 1] * qa + bias[i, :, 2] * qda
                    force = np.where(limited, np.clip(force, lo, hi), force)
                    torque = -damping[i] * qd  # passive, beside the actuators
                    np.add.at(torque, self.act_joint, force)
                    c.setJointMotorControlArray(robot, joints, p.TORQUE_CONTROL, forces=torque.tolist())
                    for b in pushed:  # xfrc_applied: force and torque at the body's centre of mass, world frame
                        link = self.link_of_body[b]
                        com = (c.getBasePositionAndOrientation(robot) if link == -1 else c.getLinkState(robot, link))[0]
                        c.applyExternalForce(robot, link, wrench[b, :3].tolist(), com, p.WORLD_FRAME)
                        c.applyExternalTorque(robot, link, wrench[b, 3:].tolist(), p.WORLD_FRAME)
                    c.stepSimulation()
                self.actuator_force[i] = force
                self.ctrl[i] = ctrl
            self._pull(i)
