"""Small controlled systems with known structure, shared by the Koopman tests."""

import numpy as np

from skoop.symmetry import C2, Rep

THETA = 0.3
A_TRUE = 0.95 * np.array([[np.cos(THETA), -np.sin(THETA)], [np.sin(THETA), np.cos(THETA)]])
B_TRUE = np.array([[0.0], [0.5]])


def lift(s):
    """A known invertible nonlinearity: x = s + 0.2 s^3 per coordinate."""
    return s + 0.2 * s**3


def linear_step(s, u):
    return s @ A_TRUE.T + u @ B_TRUE.T


STATE_REP = Rep.signed_perm(C2, {"sagittal": ([0, 1], [1, -1])}, "state")
ACTION_REP = Rep.signed_perm(C2, {"sagittal": ([0], [-1])}, "action")


def symmetric_step(s, u):
    """A C2-equivariant nonlinear system: f(rho s, rho u) = rho f(s, u) with rho = diag(1, -1), u -> -u."""
    return np.stack(
        [0.9 * s[:, 0] + 0.2 * s[:, 1] ** 2 - 0.1, 0.8 * s[:, 1] + 0.3 * u[:, 0] + 0.1 * s[:, 0] * s[:, 1]], 1
    )


class Rollouts:
    """N envs of a system with random actions and fixed-length episodes, fed to a
    trainer (if one is given) step by step; env 0 is also recorded as a
    trajectory for evaluation."""

    def __init__(self, trainer, step, observe, num_envs, episode_length, seed, init, actions):
        self.trainer, self.f, self.observe = trainer, step, observe
        self.rng = np.random.default_rng(seed)
        self.n, self.length, self.init, self.actions = num_envs, episode_length, init, actions
        self.s = self.init(self.rng, num_envs)
        self.t = np.zeros(num_envs, int)
        self.record = []

    def step(self, count=1):
        for _ in range(count):
            u = self.actions(self.rng, self.n)
            x, starts = self.observe(self.s), self.t == 0
            if self.trainer is not None:
                self.trainer.add(x, u, starts)
            self.record.append((x[0], u[0], starts[0]))
            self.s = self.f(self.s, u)
            self.t += 1
            done = self.t >= self.length
            self.s[done] = self.init(self.rng, int(done.sum()))
            self.t[done] = 0

    def trajectory(self):
        x, u, s = zip(*self.record, strict=True)
        return np.array(x), np.array(u), np.array(s)
