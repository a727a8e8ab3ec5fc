"""Shared by the tests that start skoop or its scripts in a subprocess."""

import signal
import subprocess
import sys
from pathlib import Path


def ignore_sigint():
    """A subprocess's preexec_fn: what a shell does to a background job."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def default_sigint():
    """A subprocess's preexec_fn: what a terminal's foreground job has. Without
    it a child of a test suite started in the background (nohup, `&`) inherits
    the ignored SIGINT, and Ctrl-C is never seen."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


ROOT = Path(__file__).resolve().parents[1]
SHIPPED_PPO_RUN = ROOT / "results" / "cpu" / "runs" / "stand-dance" / "ppo" / "seed0"


def run_script(name: str, *args) -> subprocess.CompletedProcess:
    """scripts/<name> with this interpreter, its output captured."""
    script = ROOT / "scripts" / name
    return subprocess.run([sys.executable, str(script), *map(str, args)], capture_output=True, text=True, timeout=300)
