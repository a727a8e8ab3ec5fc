"""Domain randomisation of the robot's physics (TASKS.md "Domain
randomisation"): the per-env parameters drawn when the envs are made, fixed
for their lives as in the reference, written into MuJoCo's per-env model, and
mirrored for the symmetry check. Kp/Kd factors (redrawn at each reset), pushes
and task objects' parameters stay with the task."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from skoop.envs.config import LeggedConfig
from skoop.envs.mirroring import FLIP_Y
from skoop.envs.sim import BatchedSim


def uniform_or_midpoint(
    rng: np.random.Generator, lo_hi: tuple[float, float], size: tuple[int, ...], enabled: bool
) -> np.ndarray:
    """Values uniform in lo_hi, or its midpoint with randomisation off."""
    lo, hi = lo_hi
    return rng.uniform(lo, hi, size) if enabled else np.full(size, (lo + hi) / 2)


@dataclass
class PhysicalParameters:
    """Per env: ground friction, restitution, mass added to the base, the
    base's centre-of-mass offset, joint friction and damping per joint, and the
    mass added to each contact body (RobotSpec.contact_bodies order)."""

    friction: np.ndarray  # (N,)
    restitution: np.ndarray  # (N,)
    added_mass: np.ndarray  # (N,) kg
    com_offset: np.ndarray  # (N, 3) m, y always 0
    joint_friction: np.ndarray  # (N, joints)
    joint_damping: np.ndarray  # (N, joints)
    link_mass_offset: np.ndarray  # (N, contact bodies) kg

    @classmethod
    def draw(
        cls, cfg: LeggedConfig, rng: np.random.Generator, model: mujoco.MjModel, bodies: list[str], base: str, nj: int
    ) -> PhysicalParameters:
        """From cfg.randomization (the midpoints with it off) and the
        robustness overrides (cfg.friction, cfg.added_mass)."""
        dr, n = cfg.randomization, cfg.num_envs
        on = dr.enabled

        def draw(lo_hi: tuple[float, float], shape: tuple[int, ...] = ()) -> np.ndarray:
            return uniform_or_midpoint(rng, lo_hi, (n,) + shape, on)

        friction = np.full(n, cfg.friction) if cfg.friction is not None else draw(dr.friction)
        restitution = draw(dr.restitution) if on else np.zeros(n)
        if cfg.added_mass is not None:
            added_mass = np.full(n, cfg.added_mass)
        else:
            added_mass = draw(dr.added_mass) if on else np.zeros(n)
        com_offset = np.zeros((n, 3))
        if on and not cfg.eval_mode:  # the reference evaluates with the CoM where it belongs
            com_offset[:, [0, 2]] = rng.uniform(*dr.com_offset_xz, (n, 2))
        joint_friction = draw(dr.joint_friction, (nj,))
        joint_damping = draw(dr.joint_damping, (nj,))
        link_mass_offset = np.zeros((n, len(bodies)))
        if on and dr.link_masses:
            for i, name in enumerate(bodies):
                link = name.split("_")[-1]
                if name == base:
                    # the base has added_mass instead; its empty range still draws,
                    # which keeps the random stream of earlier versions
                    lo, hi = 0.0, 0.0
                elif hasattr(dr.link_mass, link):
                    lo, hi = getattr(dr.link_mass, link)
                else:
                    raise ValueError(f"randomization.link_mass has no range for the robot's link {link!r}")
                link_mass_offset[:, i] = rng.uniform(max(lo, -model.body(name).mass[0] / 2), hi, n)
        return cls(friction, restitution, added_mass, com_offset, joint_friction, joint_damping, link_mass_offset)

    def apply(self, sim: BatchedSim, bodies: list[str], base_id: int, nj: int) -> np.ndarray:
        """Write them into the per-env model; returns each env's robot mass.
        The caller recomputes the derived constants (sim.set_const) after its own."""
        m = sim.model
        friction = sim.expand("geom_friction")
        friction[:, :, 0] = self.friction[:, None]  # robot and terrain alike: contacts use the max
        # restitution as the contact damping ratio z of MuJoCo's soft contacts,
        # from e = exp(-pi z / sqrt(1 - z^2)): e = 0 -> z = 1 (no bounce). Unlike
        # the reference's PhysX, which bounces only impacts above its threshold
        # (0.5 m/s), this softens resting contacts too, and a high-gain stance on
        # point feet feels it (docs/bipedal-tasks.md, 2026-12-22)
        solref = sim.expand("geom_solref")
        e = np.clip(self.restitution, 1e-6, 0.99)
        z = np.where(self.restitution <= 1e-6, 1.0, -np.log(e) / np.sqrt(np.pi**2 + np.log(e) ** 2))
        # on every geom of the env: MuJoCo averages the two geoms' solref in a
        # contact, so a robot-only value would be halfway to the floor's z = 1
        solref[:, :, 1] = z[:, None]
        mass = sim.expand("body_mass")
        for i, name in enumerate(bodies):
            mass[:, m.body(name).id] = m.body(name).mass[0] + self.link_mass_offset[:, i]
        mass[:, base_id] += self.added_mass
        sim.expand("body_ipos")[:, base_id] = m.body_ipos[base_id] + self.com_offset
        sim.expand("dof_frictionloss")[:, 6 : 6 + nj] = self.joint_friction
        sim.expand("dof_damping")[:, 6 : 6 + nj] = self.joint_damping
        return mass[:, m.body_rootid == base_id].sum(axis=1)

    def mirror(self, src: np.ndarray, dst: np.ndarray, joint_perm: np.ndarray, body_perm: np.ndarray) -> None:
        """Make envs `dst`'s parameters the sagittal mirror of envs `src`'s."""
        for scalar in (self.friction, self.restitution, self.added_mass):
            scalar[dst] = scalar[src]
        self.com_offset[dst] = self.com_offset[src] * FLIP_Y
        for per_joint in (self.joint_friction, self.joint_damping):
            per_joint[dst] = per_joint[src][:, joint_perm]
        self.link_mass_offset[dst] = self.link_mass_offset[src][:, body_perm]
