"""Evaluation of trained runs: the paper's metrics, ``skoop eval``, ``analyze``,
``sim2sim``, ``sweep``, ``report`` and ``play``."""

from skoop.eval.metrics import cost_of_transport, gait_metrics, half_period_steps, mean_std, phase_mae, symmetry_index

__all__ = ["cost_of_transport", "gait_metrics", "half_period_steps", "mean_std", "phase_mae", "symmetry_index"]
