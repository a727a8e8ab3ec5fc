"""Shared test setup: deterministic, single-threaded torch on contended CI cores."""

try:
    import torch
except ImportError:  # the native-core tests do not need torch
    torch = None

if torch is not None:
    torch.set_num_threads(1)
