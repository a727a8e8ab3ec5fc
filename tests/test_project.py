"""The README's set-up commands and CI stay in step."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def readme_commands():
    text = (ROOT / "README.md").read_text()
    block = re.search(r"```(?:bash|sh)\n(.*?)```", text, re.S)
    assert block, "README must open with a fenced block of set-up commands"
    return [line for line in block.group(1).splitlines() if line.strip() and not line.startswith("#")]


def test_readme_gives_the_two_commands():
    install_and_run, run_tests = readme_commands()[:2]
    assert install_and_run.startswith("pip install .") and "skoop " in install_and_run
    assert "pytest" in run_tests and "cargo test" in run_tests


def test_ci_runs_exactly_the_readme_test_command():
    run_tests = readme_commands()[1]
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert run_tests in [line.strip() for line in ci]
