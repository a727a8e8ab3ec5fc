"""N independent copies of one compiled scene, stepped by MuJoCo in C threads.

A thin layer over ``mujoco.batch.Batch`` (MuJoCo >= 4): live numpy views of
the state, per-env model parameters, and sub-step control sequences. Derived
quantities (sensors: contacts, foot frames) describe the state at the start
of the last physics sub-step, as MuJoCo computes them during ``mj_step``;
qpos and qvel are current.
"""

from __future__ import annotations

import copy

import mujoco
import numpy as np

try:
    import mujoco.batch as _batch
except ImportError as e:  # pragma: no cover - depends on the installed MuJoCo
    raise ImportError("skoop's environments need MuJoCo >= 4 (mujoco.batch); pip install 'mujoco>=4'") from e


class BatchedSim:
    def __init__(self, model: mujoco.MjModel, num_envs: int, nthread: int = 0):
        if num_envs < 1:
            raise ValueError(f"num_envs must be at least 1, got {num_envs}")
        self.model = model
        self.num_envs = num_envs
        self.batch = _batch.Batch(model, num_envs, nthread)
        self._expanded: set[str] = set()  # the fields given per-env values
        self._derived_per_env = False  # set_const has derived constants from them
        # bind outputs before the first call: a field bound later reads 0 until the next call
        self.qpos, self.qvel, self.ctrl = (self.batch.bind(f) for f in ("qpos", "qvel", "ctrl"))
        self.sensordata = self.batch.bind("sensordata")
        self.actuator_force = self.batch.bind("actuator_force")
        self.xipos = self.batch.bind("xipos")  # bodies' centres of mass, as the sensors' instant
        # an input, held over the sub-steps of a call (training aids push the trunk with it)
        self.xfrc_applied = self.batch.bind("xfrc_applied")
        # mocap poses are task state (e.g. per-env terrain), kept across resets
        self.mocap_pos = self.batch.bind("mocap_pos") if model.nmocap else None
        self.mocap_quat = self.batch.bind("mocap_quat") if model.nmocap else None
        self.batch.reset()

    def sensor_slice(self, name: str) -> slice:
        s = self.model.sensor(name)
        return slice(int(s.adr[0]), int(s.adr[0] + s.dim[0]))

    def expand(self, field: str) -> np.ndarray:
        """A live (num_envs, ...) view of a model field with per-env values."""
        self._expanded.add(field)
        return self.batch.expand(field)

    def env_model(self, env: int) -> mujoco.MjModel:
        """A copy of the model with env `env`'s per-env values: its physics, for
        analysis outside the batch (linearisation, inverse dynamics)."""
        if not 0 <= env < self.num_envs:
            raise IndexError(f"env {env} is outside the batch of {self.num_envs}")
        model = copy.deepcopy(self.model)
        for field in self._expanded:
            owner, _, name = field.rpartition(".")  # "opt.gravity": an MjOption field
            getattr(model.opt if owner == "opt" else model, name)[:] = self.batch.expand(field)[env]
        if self._derived_per_env:
            # the batch derived its constants (subtree masses, the constraints'
            # inverse weights, ...) from env's values: so must the copy
            mujoco.mj_setConst(model, mujoco.MjData(model))
        return model

    def set_const(self) -> None:
        """Recompute derived constants after editing masses or inertias."""
        self.batch.set_const()
        self._derived_per_env = True

    def set_state(self, ids: np.ndarray, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Reset envs `ids` (sorted) to the given state (mocap poses kept), clearing their warm start."""
        if len(ids) == 0:
            return
        pos, quat = self.mocap_pos, self.mocap_quat
        mocap = None if pos is None or quat is None else (pos[ids].copy(), quat[ids].copy())
        self.batch.reset(ids=ids, stage=mujoco.mjtStage.mjSTAGE_NONE)
        self.qpos[ids] = qpos
        self.qvel[ids] = qvel
        if pos is not None and quat is not None and mocap is not None:
            pos[ids], quat[ids] = mocap
        self.batch.forward(ids=ids)

    def step(self, controls: np.ndarray) -> None:
        """One sub-step per entry of controls (num_envs, nstep, nu), in C threads."""
        self.batch.rollout(controls.shape[1], control=controls, record=())
