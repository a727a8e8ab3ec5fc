"""`skoop sim2sim` end to end, and the different simulation's settings."""

import json

import pytest

from skoop.cli import main
from skoop.envs import make_task
from skoop.eval.run import eval_env_config, load_run
from skoop.eval.sim2sim import CONDITIONS, simulation_overrides


def test_grid_in_the_three_simulations(runs, capsys):
    pytest.importorskip("pybullet")  # the test extra installs it
    run_dir = runs["stand-dance"][1]
    conditions = "nominal,friction 0.4,armature 0.002"
    assert main(["sim2sim", str(run_dir), "--num-envs", "2", "--seconds", "0.5", "--conditions", conditions]) == 0
    printed = capsys.readouterr().out
    assert "different simulation" in printed and "bullet simulation" in printed
    assert "n/a (Bullet has no joint armature)" in printed
    r = json.loads((run_dir / "eval" / "sim2sim.json").read_text())
    for simulation in ("training", "different", "bullet"):
        grid = r["grid"][simulation]
        assert set(grid) == {"settings", "nominal", "friction 0.4", "armature 0.002"}
        for name in ("nominal", "friction 0.4") + (() if simulation == "bullet" else ("armature 0.002",)):
            assert grid[name]["mse_v_xy"] >= 0 and grid[name]["mse_w_z"] >= 0
            assert 0 < grid[name]["mean_length_s"] <= 0.5 + 1e-9
    assert r["grid"]["bullet"]["armature 0.002"] == {"not_applicable": "Bullet has no joint armature"}
    assert r["grid"]["bullet"]["settings"] == ["env.engine=bullet"]
    # another simulation gives other numbers for the same policy and seed
    nominal = [r["grid"][s]["nominal"] for s in ("training", "different", "bullet")]
    assert nominal[0] != nominal[1] and nominal[0] != nominal[2]


def test_different_simulation_settings(runs):
    run = load_run(runs["stand-dance"][1])
    trained = make_task("stand-dance", eval_env_config(run.cfg, 1, 0))
    other = make_task("stand-dance", eval_env_config(run.cfg, 1, 0, overrides=simulation_overrides(run, "different")))
    assert other.model.opt.timestep == 0.002 and other.cfg.control.decimation == 10
    assert other.dt == pytest.approx(trained.dt)  # the policy still runs at 50 Hz
    assert other.cfg.control.swing_lag_substeps * 0.002 == pytest.approx(
        trained.cfg.control.swing_lag_substeps * trained.model.opt.timestep
    )
    assert (other.model.opt.integrator, other.model.opt.cone, other.model.opt.solver) != (
        trained.model.opt.integrator,
        trained.model.opt.cone,
        trained.model.opt.solver,
    )
    friction = make_task(
        "stand-dance",
        eval_env_config(run.cfg, 1, 0, overrides=["env.randomization.enabled=false", *CONDITIONS["friction 0.4"]]),
    )
    assert friction.physical.friction.tolist() == [0.4]


def test_sim2sim_needs_commands(runs, capsys):
    assert main(["sim2sim", str(runs["push-door"])]) == 2
    assert "command tracking" in capsys.readouterr().err
    assert main(["sim2sim", str(runs["stand-dance"][1]), "--conditions", "moon gravity"]) == 2
    assert "unknown conditions" in capsys.readouterr().err
    assert main(["sim2sim", str(runs["stand-dance"][1]), "--simulations", "training,physx"]) == 2
    assert "unknown simulation 'physx'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["sim2sim", str(runs["stand-dance"][1]), "--seconds", "-1"])
    assert "argument --seconds: must be a finite number > 0, got -1" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["sim2sim", str(runs["stand-dance"][1]), "--num-envs", "0"])
    assert "argument --num-envs: must be at least 1, got 0" in capsys.readouterr().err
