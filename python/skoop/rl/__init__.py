"""SKooP on rsl-rl-lib: variants, the PPO subclass owning the Koopman trainer,
the runner and ``skoop train``."""

from skoop.rl.config import VARIANTS, PPOConfig, TrainConfig, Variant, apply_overrides, default_config
from skoop.rl.ppo import KoopmanCritic, SkoopPPO

__all__ = [
    "VARIANTS",
    "KoopmanCritic",
    "PPOConfig",
    "SkoopPPO",
    "TrainConfig",
    "Variant",
    "apply_overrides",
    "default_config",
]
