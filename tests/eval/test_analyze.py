"""`skoop analyze` end to end on tiny runs."""

import json

import numpy as np
import pytest

from skoop import _native
from skoop.cli import main
from skoop.eval.run import load_run


def test_analyze_reports_the_models_spectrum_and_errors(runs, capsys):
    run_dir = runs["stand-dance"][0]
    assert main(["analyze", str(run_dir), "--episodes", "4", "--num-envs", "4"]) == 0
    assert "rank(C)/n" in capsys.readouterr().out
    r = json.loads((run_dir / "eval" / "analyze.json").read_text())
    a, b = load_run(run_dir).koopman.matrices()
    assert r["latent_dim"] == a.shape[0]
    assert r["spectral_radius"] == pytest.approx(np.abs(np.linalg.eigvals(a)).max(), rel=1e-9)
    assert r["controllability"]["rank"] == _native.controllability(a, b, None)["rank"]
    ev = np.sort_complex(np.asarray(r["eigenvalues"]["real"]) + 1j * np.asarray(r["eigenvalues"]["imag"]))
    np.testing.assert_allclose(ev, np.sort_complex(np.linalg.eigvals(a)), atol=1e-9)
    p = r["prediction"]
    assert set(p) == {"right", "left", "right_mirrored"}
    # the ecDAE is equivariant: the mirror image of a trajectory is predicted exactly as well
    for key in ("reconstruction", "latent_one_step", "state_h_step", "state_window"):
        assert p["right_mirrored"][key] == pytest.approx(p["right"][key], rel=1e-4)
    m = r["invariant_mode"]
    for side in ("right", "left", "right_mirrored"):
        assert m[side]["full"] == pytest.approx(p[side]["state_h_step"], rel=1e-6)
    assert m["right_mirrored"]["removed"] == pytest.approx(m["right"]["removed"], rel=1e-4)
    assert abs(m["abs"] - 1) <= min(abs(abs(np.linalg.eigvals(a)) - 1)) + 1e-9  # the mode closest to the unit circle
    assert (run_dir / "eval" / "eigenvalues.png").read_bytes()[:4] == b"\x89PNG"


def test_analyze_needs_a_koopman_model(runs, capsys):
    assert main(["analyze", str(runs["walk-slope"])]) == 2
    assert "has no Koopman model" in capsys.readouterr().err


def test_the_non_symmetric_model_is_not_equivariant(runs):
    run_dir = runs["push-door"]  # skoop-nosym: a cDAE
    assert main(["analyze", str(run_dir), "--episodes", "2", "--num-envs", "2"]) == 0
    p = json.loads((run_dir / "eval" / "analyze.json").read_text())["prediction"]
    assert p["right_mirrored"]["reconstruction"] != pytest.approx(p["right"]["reconstruction"], rel=1e-4)
