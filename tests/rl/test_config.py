from pathlib import Path

import pytest
import yaml

from skoop.envs import TASKS
from skoop.rl.config import (
    REFERENCE_PPO,
    VARIANTS,
    apply_overrides,
    default_config,
    flatten,
    from_dict,
    to_dict,
    validate,
)


def method_settings(task, algo):
    """METHOD.md section 4's sentence on learning rates and widths, written out
    here rather than read from the table under test."""
    if algo not in ("ppo", "ppo-eqic"):
        return 1e-4, (512, 256, 128)  # every SKooP variant
    if task == "push-door":
        return 2.5e-4, (256, 256, 256)
    if task == "walk-slope" or algo == "ppo-eqic":
        return 6e-5, (512, 256, 128)
    return 1e-4, (512, 256, 128)  # stand dance PPO


@pytest.mark.parametrize("task", ["stand-dance", "walk-slope", "push-door"])
@pytest.mark.parametrize("algo", sorted(VARIANTS))
def test_variants_take_the_reference_settings(task, algo):
    cfg = default_config(task, algo)
    lr, hidden = method_settings(task, algo)
    assert cfg.ppo.learning_rate == lr and cfg.model.hidden_dims == hidden
    family = algo if algo in ("ppo", "ppo-eqic") else "skoop"
    assert REFERENCE_PPO[(task, family)] == (lr, hidden)
    v = VARIANTS[algo]
    assert cfg.variant == v
    if v.koopman:
        assert cfg.koopman.kind == v.koopman
    assert type(cfg.env).__name__.replace("Config", "").lower() == task.replace("-", "")


def test_the_table_of_variants():
    assert VARIANTS["skoop"].symmetric and VARIANTS["skoop"].koopman == "ecdae" and VARIANTS["skoop"].predict
    assert not VARIANTS["skoop-nosym"].symmetric and VARIANTS["skoop-nosym"].koopman == "cdae"
    assert VARIANTS["ppo-eqic"].symmetric and VARIANTS["ppo-eqic"].koopman is None
    assert not VARIANTS["skoop-nopred"].predict


def test_overrides_parse_by_field_type():
    cfg = apply_overrides(
        default_config("push-door", "skoop"),
        [
            "ppo.learning_rate=3e-4",
            "env.randomization.enabled=false",
            "model.hidden_dims=64,32",
            "koopman.loss.norm=l2",
            "env.door.side=left",
            "env.friction=0.4",
            "env.friction=none",
            "num_envs=16",
        ],
    )
    assert cfg.ppo.learning_rate == 3e-4 and cfg.env.randomization.enabled is False
    assert cfg.model.hidden_dims == (64, 32) and cfg.koopman.loss.norm == "l2" and cfg.env.door.side == "left"
    assert cfg.env.friction is None and cfg.num_envs == 16


@pytest.mark.parametrize(
    "override, error, match",
    [
        ("ppo.learnig_rate=1", KeyError, "learning_rate"),
        ("nope.x=1", KeyError, "nope"),
        ("ppo.learning_rate=fast", ValueError, "float"),
        ("env.randomization.enabled=maybe", ValueError, "true or false"),
        ("koopman.loss.norm=l1", ValueError, "squared"),
        ("ppo=1", ValueError, "section"),
        ("ppo.learning_rate", ValueError, "key=value"),
        ("save_interval=0", ValueError, "save_interval must be at least 1"),
        ("ppo.num_mini_batches=0", ValueError, "ppo.num_mini_batches must be at least 1"),
        ("device=gpu", ValueError, "device must be cpu, cuda or cuda:N"),
        ("koopman.batch_size=0", ValueError, "koopman batch_size must be at least 1"),
        ("env.num_envs=8", KeyError, "set num_envs, the run's"),
        # issue 19: accepted silently before, or crashed later
        ("ppo.clip_param=-1", ValueError, "ppo.clip_param must be a positive number"),
        ("ppo.max_grad_norm=-1", ValueError, "ppo.max_grad_norm must be a positive number"),
        ("ppo.learning_rate=nan", ValueError, "ppo.learning_rate must be a positive number"),
        ("ppo.gamma=1.5", ValueError, r"ppo.gamma must be in \(0, 1\]"),
        ("ppo.entropy_coef=-0.1", ValueError, "ppo.entropy_coef must be a number >= 0"),
        ("model.hidden_dims=0", ValueError, "model.hidden_dims must be one or more widths"),
        ("model.hidden_dims=", ValueError, "model.hidden_dims must be one or more widths"),
        ("env.sim_threads=-1", ValueError, "env.sim_threads must be at least 0"),
        ("env.control.action_clip=-1", ValueError, "env.control.action_clip must be a positive number"),
        ("env.episode_length_s=0", ValueError, "env.episode_length_s must be a positive number"),
        ("env.control.decimation=0", ValueError, "env.control.decimation must be at least 1"),
    ],
)
def test_bad_overrides_raise_naming_the_problem(override, error, match):
    with pytest.raises(error, match=match):
        apply_overrides(default_config(), [override])


def test_config_round_trips_through_yaml():
    cfg = apply_overrides(
        default_config("walk-slope", "skoop-nosym"), ["env.terrain.levels=4", "model.hidden_dims=32,32"]
    )
    back = from_dict(yaml.safe_load(yaml.safe_dump(to_dict(cfg))))
    assert back == cfg


def test_unknown_task_or_algo():
    with pytest.raises(KeyError, match="stand-dance"):
        default_config("moonwalk")
    with pytest.raises(KeyError, match="skoop"):
        default_config("stand-dance", "sac")


CPU_PRESETS = sorted((Path(__file__).resolve().parents[2] / "configs" / "cpu").glob("*.yaml"))


def test_there_is_a_cpu_preset_per_task():
    assert [p.stem for p in CPU_PRESETS] == sorted(TASKS)


@pytest.mark.parametrize("preset", CPU_PRESETS, ids=[p.stem for p in CPU_PRESETS])
def test_a_cpu_preset_changes_the_learner_never_the_task(preset):
    """Issue 14's rule: a preset may set the learner's scale and hyperparameters,
    the same for every variant, but rewards, terminations, observations,
    dynamics and randomisation stay the task's (threads are not the task)."""
    task = preset.stem
    overrides = flatten(yaml.safe_load(preset.read_text()))
    learners = set()
    for algo in sorted(VARIANTS):
        default = default_config(task, algo)
        cfg = validate(apply_overrides(default_config(task, algo), overrides))
        env, env_default = to_dict(cfg)["env"], to_dict(default)["env"]
        for key in ("num_envs", "seed", "sim_threads"):
            env.pop(key), env_default.pop(key)
        assert env == env_default, f"{preset.name} changes the {task} task for {algo}"
        learners.add((cfg.num_envs, cfg.ppo.learning_rate, cfg.ppo.schedule, cfg.ppo.gamma, cfg.model.hidden_dims))
    assert len(learners) == 1, f"{preset.name} does not give every variant the same learner: {learners}"


def test_a_variant_s_family_follows_from_its_declaration_not_its_name():
    from skoop.rl.config import Variant

    assert {name: v.family for name, v in VARIANTS.items()} == {
        "ppo": "ppo",
        "ppo-eqic": "ppo-eqic",
        "skoop-nosym-nopred": "skoop",
        "skoop-nosym": "skoop",
        "skoop-nopred": "skoop",
        "skoop": "skoop",
    }
    assert Variant(symmetric=True, koopman=None, predict=False).family == "ppo-eqic"
    assert Variant(symmetric=False, koopman="cdae", predict=True).family == "skoop"
