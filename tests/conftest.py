"""Shared test setup: deterministic, single-threaded torch on contended CI cores,
and hypothesis draws that CI repeats."""

import os

from hypothesis import settings

try:
    import torch
except ImportError:  # the native-core tests do not need torch
    torch = None

if torch is not None:
    torch.set_num_threads(1)

# Hypothesis explores new examples on every local run; under CI=true it draws a
# fixed sequence, so that CI goes red for a change, not for a lucky draw (a
# defect found locally gets its own regression test).
settings.register_profile("ci", derandomize=True)
if os.environ.get("CI") == "true":
    settings.load_profile("ci")
