"""skoop: legged-robot reinforcement learning with two physics priors.

Morphological symmetry (equivariant policies, invariant critics) and a learned
Koopman model of the dynamics (a linear latent model whose prediction feeds the
critic), after "SKooP: Symmetric Koopman Predictions". The hot paths live in
the Rust extension :mod:`skoop._native`.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("skoop")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
