"""Koopman autoencoders with control (cDAE, ecDAE), their online trainer and analysis."""

from skoop.koopman.analysis import (
    InvariantModeAblation,
    PredictionErrors,
    Spectrum,
    controllability,
    invariant_mode_ablation,
    mirror_windows,
    prediction_errors,
    spectrum,
    windows,
)
from skoop.koopman.config import KoopmanConfig, LossConfig
from skoop.koopman.losses import WindowLosses, window_losses
from skoop.koopman.model import KoopmanModel, build_cdae, build_ecdae, build_model
from skoop.koopman.normalizer import RunningNormalizer
from skoop.koopman.trainer import KoopmanTrainer

__all__ = [
    "InvariantModeAblation",
    "KoopmanConfig",
    "KoopmanModel",
    "KoopmanTrainer",
    "LossConfig",
    "PredictionErrors",
    "RunningNormalizer",
    "Spectrum",
    "WindowLosses",
    "build_cdae",
    "build_ecdae",
    "build_model",
    "controllability",
    "invariant_mode_ablation",
    "mirror_windows",
    "prediction_errors",
    "spectrum",
    "window_losses",
    "windows",
]
