"""Typed training configuration, the six variants, and key=value overrides.

A variant is configuration, never a test on a run's name: ``VARIANTS`` says
which networks and which Koopman model each one uses, ``REFERENCE_PPO`` the
learning rate and widths the reference used per task and variant family.
"""

from __future__ import annotations

import dataclasses
import math
import re
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from skoop.envs import LeggedConfig, task_config, task_entry
from skoop.koopman import KoopmanConfig


@dataclass
class PPOConfig:
    """rsl-rl-lib's PPO, with the reference's settings (METHOD.md section 4)."""

    num_steps_per_env: int = 24
    num_learning_epochs: int = 5
    num_mini_batches: int = 4
    clip_param: float = 0.2
    gamma: float = 0.99
    lam: float = 0.95
    value_loss_coef: float = 1.0
    use_clipped_value_loss: bool = True
    entropy_coef: float = 0.01
    learning_rate: float = 1e-4
    max_grad_norm: float = 1.0
    schedule: Literal["fixed", "adaptive"] = "fixed"
    desired_kl: float = 0.01  # used by the adaptive schedule only
    init_noise_std: float = 1.0


@dataclass
class ModelConfig:
    hidden_dims: tuple[int, ...] = (512, 256, 128)
    activation: str = "elu"


@dataclass(frozen=True)
class Variant:
    symmetric: bool  # EMLP actor with tied std, invariant critic
    koopman: Literal["cdae", "ecdae"] | None  # the autoencoder whose latent the critic gets
    predict: bool  # critic latent z_{k+1} = A f(x_k) + B u_k ("Pred") rather than z_k

    @property
    def family(self) -> str:
        """Whose reference learning rate and widths it takes (REFERENCE_PPO):
        every Koopman variant SKooP's, else the equivariant or the plain PPO's."""
        return "skoop" if self.koopman is not None else "ppo-eqic" if self.symmetric else "ppo"


VARIANTS: dict[str, Variant] = {
    "ppo": Variant(symmetric=False, koopman=None, predict=False),
    "ppo-eqic": Variant(symmetric=True, koopman=None, predict=False),
    "skoop-nosym-nopred": Variant(symmetric=False, koopman="cdae", predict=False),
    "skoop-nosym": Variant(symmetric=False, koopman="cdae", predict=True),
    "skoop-nopred": Variant(symmetric=True, koopman="ecdae", predict=False),
    "skoop": Variant(symmetric=True, koopman="ecdae", predict=True),
}

#: (learning rate, hidden widths) of the reference per task and family
REFERENCE_PPO: dict[tuple[str, str], tuple[float, tuple[int, ...]]] = {
    ("stand-dance", "ppo"): (1e-4, (512, 256, 128)),
    ("stand-dance", "ppo-eqic"): (6e-5, (512, 256, 128)),
    ("stand-dance", "skoop"): (1e-4, (512, 256, 128)),
    ("walk-slope", "ppo"): (6e-5, (512, 256, 128)),
    ("walk-slope", "ppo-eqic"): (6e-5, (512, 256, 128)),
    ("walk-slope", "skoop"): (1e-4, (512, 256, 128)),
    ("push-door", "ppo"): (2.5e-4, (256, 256, 256)),
    ("push-door", "ppo-eqic"): (2.5e-4, (256, 256, 256)),
    ("push-door", "skoop"): (1e-4, (512, 256, 128)),
    # not a task of the reference: legged_gym's learning rate (its adaptive schedule is the CPU preset's)
    ("walk-flat", "ppo"): (1e-3, (512, 256, 128)),
    ("walk-flat", "ppo-eqic"): (1e-3, (512, 256, 128)),
    ("walk-flat", "skoop"): (1e-3, (512, 256, 128)),
}


@dataclass
class TrainConfig:
    task: str = "stand-dance"
    algo: str = "skoop"
    robot: str = "cyberdog2"
    num_envs: int = 64  # small CPU default; configs/paper/*.yaml use 8192
    iterations: int = 100  # total learning iterations of the run (resume continues to this)
    seed: int = 0
    device: str = "cpu"  # the policy's and learner's; physics always runs on CPU threads
    torch_threads: int = 1  # explicit: torch on contended cores slows down badly with more
    save_interval: int = 50
    run_dir: str | None = None
    env: LeggedConfig = field(default_factory=LeggedConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    koopman: KoopmanConfig = field(default_factory=KoopmanConfig)

    @property
    def variant(self) -> Variant:
        return VARIANTS[self.algo]

    def sync_env(self) -> None:
        """The env section's copies of the run's env count and seed follow the run's."""
        self.env.num_envs, self.env.seed = self.num_envs, self.seed


def validate(cfg: TrainConfig) -> TrainConfig:
    """What a field set one at a time (an override, a CLI flag) can get past the
    dataclasses' own checks: raise a ValueError naming the setting."""
    counts = {name: getattr(cfg, name) for name in ("num_envs", "iterations", "save_interval", "torch_threads")}
    counts |= {
        f"ppo.{name}": getattr(cfg.ppo, name)
        for name in ("num_steps_per_env", "num_learning_epochs", "num_mini_batches")
    }
    counts["env.control.decimation"] = cfg.env.control.decimation
    for name, value in counts.items():
        if value < 1:
            raise ValueError(f"{name} must be at least 1, got {value}")
    positive = {
        f"ppo.{name}": getattr(cfg.ppo, name)
        for name in ("clip_param", "max_grad_norm", "learning_rate", "desired_kl", "init_noise_std")
    }
    positive |= {
        "env.episode_length_s": cfg.env.episode_length_s,
        "env.control.action_clip": cfg.env.control.action_clip,
    }
    for name, value in positive.items():
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a positive number, got {value}")
    for name in ("gamma", "lam"):
        if not 0 < getattr(cfg.ppo, name) <= 1:
            raise ValueError(f"ppo.{name} must be in (0, 1], got {getattr(cfg.ppo, name)}")
    for name, value in (("ppo.value_loss_coef", cfg.ppo.value_loss_coef), ("ppo.entropy_coef", cfg.ppo.entropy_coef)):
        if not (math.isfinite(value) and value >= 0):
            raise ValueError(f"{name} must be a number >= 0, got {value}")
    if not cfg.model.hidden_dims or min(cfg.model.hidden_dims) < 1:
        raise ValueError(
            f"model.hidden_dims must be one or more widths >= 1, e.g. 256,128,64; got {list(cfg.model.hidden_dims)}"
        )
    if cfg.env.sim_threads < 0:
        raise ValueError(f"env.sim_threads must be at least 0 (0: all cores), got {cfg.env.sim_threads}")
    if not re.fullmatch(r"cpu|cuda(:\d+)?", cfg.device):
        raise ValueError(f"device must be cpu, cuda or cuda:N, got {cfg.device!r}")
    if cfg.algo not in VARIANTS:
        raise KeyError(f"unknown algorithm {cfg.algo!r}; variants: {sorted(VARIANTS)}")
    cfg.koopman.__post_init__()
    return cfg


def default_config(task: str = "stand-dance", algo: str = "skoop") -> TrainConfig:
    """The variant's configuration with the reference's per-task learning rate and widths."""
    env = task_config(task)
    if algo not in VARIANTS:
        raise KeyError(f"unknown algorithm {algo!r}; variants: {sorted(VARIANTS)}")
    v = VARIANTS[algo]
    lr, hidden = REFERENCE_PPO[(task, v.family)]
    cfg = TrainConfig(
        task=task, algo=algo, env=env, ppo=PPOConfig(learning_rate=lr), model=ModelConfig(hidden_dims=hidden)
    )
    if v.koopman is not None:
        cfg.koopman = KoopmanConfig(kind=v.koopman)
    # The small CPU default starts the penalties at 0.1 x their weight (the spec:
    # 0.6): with 64 envs the clipped reward otherwise stays at 0 for ~40
    # iterations; the curriculum raises them as the policy improves.
    # configs/paper/*.yaml restore 0.6 together with the paper's scale.
    cfg.env.reward_curriculum.initial = 0.1
    return cfg


def read_settings(path: Path, what: str, allow_empty: bool = False) -> dict:
    """The nested settings in a YAML file (a preset, a run's config.yaml), or a
    ValueError naming the file: broken YAML, a list or a scalar at the top,
    or (unless `allow_empty`) nothing at all."""
    import yaml

    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise ValueError(f"{what} {path} is not valid YAML: {e}") from None
    if data is None and allow_empty:
        return {}
    if not isinstance(data, dict) or not data:
        found = "nothing" if data is None or data == {} else f"a value of type {type(data).__name__}"
        raise ValueError(f"{what} {path} must hold settings as key: value lines, found {found}")
    return data


def flatten(preset: dict, prefix: str = "") -> list[str]:
    """A nested preset (from YAML) as key=value overrides."""
    out = []
    for key, value in preset.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out += flatten(value, f"{name}.")
        elif isinstance(value, (list, tuple)):
            out.append(f"{name}={','.join(str(v) for v in value)}")
        else:
            out.append(f"{name}={value}")
    return out


def preset_overrides(path: Path) -> list[str]:
    """A --config preset (nested settings, as in a run's config.yaml) as key=value overrides."""
    return flatten(read_settings(path, "--config", allow_empty=True))


# ---------------------------------------------------------------- overrides


def _convert(text: str, tp: Any, key: str) -> Any:
    """Parse `text` as a value of type `tp` (the field's annotation)."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if text.lower() in ("none", "null") and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _convert(text, a, key)
            except ValueError as e:
                errors.append(str(e))
        raise ValueError("; ".join(errors))
    if origin is Literal:
        if text not in args:
            raise ValueError(f"{key} must be one of {list(args)}, got {text!r}")
        return text
    if origin is tuple:
        parts = [p for p in text.strip("()[] ").split(",") if p.strip()]
        inner = args[0] if args else str
        return tuple(_convert(p.strip(), inner, key) for p in parts)
    if tp is bool:
        if text.lower() in ("true", "1", "yes", "on"):
            return True
        if text.lower() in ("false", "0", "no", "off"):
            return False
        raise ValueError(f"{key} must be true or false, got {text!r}")
    if tp in (int, float, str):
        try:
            return tp(text)
        except ValueError:
            raise ValueError(f"{key} must be {tp.__name__}, got {text!r}") from None
    raise ValueError(f"{key} cannot be set from the command line (type {tp})")


def apply_overrides(cfg: TrainConfig, overrides: list[str]) -> TrainConfig:
    """Set fields by dotted path, e.g. ``ppo.learning_rate=3e-4`` or
    ``env.randomization.enabled=false``; unknown keys and bad values raise."""
    for item in overrides:
        key, sep, text = item.partition("=")
        if not sep:
            raise ValueError(f"override {item!r} is not key=value")
        *path, name = key.strip().split(".")
        target = cfg
        for part in path:
            if not dataclasses.is_dataclass(target) or part not in {f.name for f in dataclasses.fields(target)}:
                raise KeyError(f"unknown setting {key!r}: no {part!r} in {type(target).__name__}")
            target = getattr(target, part)
        fields = {f.name: f for f in dataclasses.fields(target)} if dataclasses.is_dataclass(target) else {}
        if name not in fields:
            raise KeyError(f"unknown setting {key!r}; {type(target).__name__} has {sorted(fields)}")
        hints = typing.get_type_hints(type(target))
        if dataclasses.is_dataclass(hints[name]):
            raise ValueError(
                f"{key} is a section; set one of its fields, e.g. {key}.{dataclasses.fields(hints[name])[0].name}=..."
            )
        if target is cfg.env and name in ("num_envs", "seed"):
            raise KeyError(f"set {name}, the run's, not {key}: the env takes it from there")
        setattr(target, name, _convert(text.strip(), hints[name], key))
    return validate(cfg)


# ---------------------------------------------------------------- (de)serialisation


def to_dict(cfg: Any) -> Any:
    if dataclasses.is_dataclass(cfg):
        return {f.name: to_dict(getattr(cfg, f.name)) for f in dataclasses.fields(cfg)}
    if isinstance(cfg, tuple):
        return [to_dict(v) for v in cfg]
    return cfg


def _from_dict(tp: Any, data: Any) -> Any:
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        hints = typing.get_type_hints(tp)
        known = {f.name for f in dataclasses.fields(tp) if f.init}
        unknown = set(data) - known
        if unknown:
            raise KeyError(f"{tp.__name__} has no settings {sorted(unknown)}")
        return tp(**{k: _from_dict(hints[k], v) for k, v in data.items()})
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is tuple and data is not None:
        inner = args[0] if args else Any
        return tuple(_from_dict(inner, v) for v in data)
    if origin in (typing.Union, types.UnionType) and data is not None:
        for a in args:
            if a is not type(None) and (dataclasses.is_dataclass(a) or typing.get_origin(a) is tuple):
                return _from_dict(a, data)
    return data


def from_dict(data: dict) -> TrainConfig:
    """Rebuild a TrainConfig (with the task's own env config class) from to_dict's output."""
    data = dict(data)
    env = data.pop("env")
    cfg = _from_dict(TrainConfig, data)
    cfg.env = _from_dict(task_entry(cfg.task)[1], env)
    return cfg
