"""The README's set-up commands and CI stay in step."""

import re
import subprocess
import sys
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


def test_ci_runs_the_readme_commands_in_a_venv_of_its_own():
    """Both README lines after CI has made and activated a fresh virtual
    environment (a package only the machine's interpreter has must not make CI
    green): the test line verbatim, the first line verbatim or in a short form
    that only adds `--iterations N` to its main job."""
    install_and_run, run_tests = readme_commands()[:2]
    ci = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()]
    assert run_tests in ci
    short = re.compile(re.escape(install_and_run) + r"( --iterations [1-9][0-9]*)?")
    first = next((i for i, line in enumerate(ci) if short.fullmatch(line)), None)
    assert first is not None, f"CI does not run the README's first line ({install_and_run!r})"
    made = next(i for i, line in enumerate(ci) if re.match(r"python3? -m venv ", line))
    activated = next(i for i, line in enumerate(ci) if re.match(r"(\.|source) \S*bin/activate", line))
    assert made < activated < first < ci.index(run_tests)
    assert "pip check" in ci


def test_a_failure_anywhere_in_a_ci_command_fails_ci(tmp_path):
    """Under set -e, bash goes on after a command that fails before the last &&
    of a list (pytest in the test line, once): every && line of .ci/run is
    followed by its `passed` check, and that check, run as .ci/run defines it,
    turns a failure in the middle of a list into CI's exit status."""
    lines = (ROOT / ".ci" / "run").read_text().splitlines()
    # the commands CI runs (not comments, the optional apt step, conditions)
    skipped = ("#", "$SUDO", "[")
    chains = [i for i, line in enumerate(lines) if " && " in line and not line.lstrip().startswith(skipped)]
    assert chains, "no && line in .ci/run"
    for i in chains:
        assert lines[i + 1].startswith("passed "), f".ci/run line {i + 1} ({lines[i].strip()!r}) is not checked"
    start = next(i for i, line in enumerate(lines) if line.startswith("passed()"))
    end = next(i for i in range(start, len(lines)) if lines[i] == "}")
    script = tmp_path / "ci"
    body = "\n".join(lines[start : end + 1])
    script.write_text(f"set -euo pipefail\n{body}\ntrue && false && true\npassed 'a list'\necho after\n")
    done = subprocess.run(["bash", str(script)], capture_output=True, text=True)
    assert done.returncode == 1 and "FAILED: a list" in done.stdout and "after" not in done.stdout
    script.write_text(f"set -euo pipefail\n{body}\ntrue && true\npassed 'a list'\necho after\n")
    done = subprocess.run(["bash", str(script)], capture_output=True, text=True)
    assert done.returncode == 0 and "after" in done.stdout


#: imports that pull in distributions of their own at run time, which no
#: import statement names: torch.onnx's exporter (skoop export) needs these
IMPLICIT = {"torch.onnx": ("onnx", "onnxscript")}


def imported_top_level_modules() -> dict[str, set[str]]:
    """Third-party top-level modules imported anywhere in python/skoop (with
    the files that import them), from the sources' syntax trees."""
    import ast
    import sys

    found: dict[str, set[str]] = {}
    for path in sorted((ROOT / "python" / "skoop").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split(".")[0]
                if top != "skoop" and top not in sys.stdlib_module_names:
                    found.setdefault(top, set()).add(str(path.relative_to(ROOT)))
    return found


def declared_requirements(extras: bool = False) -> set[str]:
    """skoop's required distributions (with `extras`: those of its extras
    instead), normalised names."""
    import importlib.metadata as md
    import re as _re

    names = set()
    for req in md.requires("skoop") or []:
        if ("extra ==" in req) != extras:
            continue
        names.add(_re.split(r"[ ;<>=!~\[]", req, maxsplit=1)[0].lower().replace("_", "-"))
    return names


def imported_at_import_time(path) -> set[str]:
    """Top-level modules a file imports when it is imported itself (module
    scope, including its if/try blocks; not inside functions or classes)."""
    import ast

    found: set[str] = set()
    todo = list(ast.parse(path.read_text(), str(path)).body)
    while todo:
        node = todo.pop()
        if isinstance(node, ast.Import):
            found |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add(node.module.split(".")[0])
        elif isinstance(node, (ast.If, ast.Try, ast.With)):
            todo += [*node.body, *getattr(node, "orelse", []), *getattr(node, "finalbody", [])]
            todo += [n for h in getattr(node, "handlers", []) for n in h.body]
    return found


def test_every_imported_module_is_a_declared_dependency():
    """Each third-party module the package imports comes from a distribution
    skoop requires (PyYAML was once imported and never declared: a fresh
    venv failed at the first `skoop train`)."""
    import importlib.metadata as md

    providers = md.packages_distributions()
    declared, optional = declared_requirements(), declared_requirements(extras=True)
    undeclared = {}
    for module, files in imported_top_level_modules().items():
        dists = {d.lower().replace("_", "-") for d in providers.get(module, [])}
        assert dists, f"{module} (imported by {sorted(files)}) is installed by no distribution here"
        # an extra's module (pybullet) only where it is imported on use, so that skoop imports without it
        lazy = not any(module in imported_at_import_time(ROOT / f) for f in files)
        if not dists & declared and not (dists & optional and lazy):
            undeclared[module] = (sorted(dists), sorted(files))
    for module, dists in IMPLICIT.items():
        missing = [d for d in dists if d not in declared]
        if missing:
            undeclared[module] = (missing, ["(run-time need)"])
    assert not undeclared, f"imported but not in pyproject.toml's dependencies: {undeclared}"


def test_the_dependency_scan_sees_the_packages_imports():
    """The scan itself: it finds the imports every part of skoop makes, and the stdlib is left out."""
    found = imported_top_level_modules()
    assert {"numpy", "torch", "mujoco", "rsl_rl", "yaml", "tensordict"} <= set(found)
    assert not {"json", "math", "typing", "skoop"} & set(found)


LINTED = ("python", "tests", "benches")


def test_sources_pass_ruff_lint_and_format():
    """`ruff check` and `ruff format --check` with pyproject.toml's [tool.ruff]
    settings (ruff comes with the test extra)."""
    for args in (["check"], ["format", "--check"]):
        done = subprocess.run([sys.executable, "-m", "ruff", *args, *LINTED], cwd=ROOT, capture_output=True, text=True)
        assert done.returncode == 0, f"ruff {' '.join(args)} found problems:\n{done.stdout}{done.stderr}"


def test_the_package_type_checks():
    """mypy with pyproject.toml's [tool.mypy] settings (mypy comes with the test extra)."""
    done = subprocess.run([sys.executable, "-m", "mypy"], cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, f"mypy found problems:\n{done.stdout}{done.stderr}"


def runtime_imports(path: Path) -> set[str]:
    """skoop modules a source file imports when it runs (anywhere in it, functions
    included), leaving out `if TYPE_CHECKING:` blocks."""
    import ast

    tree = ast.parse(path.read_text(), str(path))
    hidden = {
        id(n)
        for node in ast.walk(tree)
        if isinstance(node, ast.If) and getattr(node.test, "id", None) == "TYPE_CHECKING"
        for child in node.body
        for n in ast.walk(child)
    }
    found = set()
    for node in ast.walk(tree):
        if id(node) in hidden:
            continue
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("skoop"):
            found.add(node.module)
            found.update(f"{node.module}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.startswith("skoop"))
    return found


def test_the_package_has_no_import_cycles():
    """No two modules of the package import each other at run time, directly or
    through others; imports for type hints only (under TYPE_CHECKING) aside."""
    package = ROOT / "python"
    modules = {}
    for path in sorted((package / "skoop").rglob("*.py")):
        name = ".".join(path.relative_to(package).with_suffix("").parts).removesuffix(".__init__")
        modules[name] = path
    graph = {m: {i for i in runtime_imports(p) if i in modules and i != m} for m, p in modules.items()}
    # a package's __init__ re-exporting its modules is not a cycle with them
    graph = {m: {i for i in deps if not m.startswith(i + ".")} for m, deps in graph.items()}
    state: dict[str, int] = {}

    def visit(m: str, trail: list[str]) -> None:
        state[m] = 1
        for nxt in sorted(graph[m]):
            if state.get(nxt) == 1:
                cycle = trail[trail.index(nxt) :] + [nxt] if nxt in trail else [m, nxt]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if nxt not in state:
                visit(nxt, trail + [nxt])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
