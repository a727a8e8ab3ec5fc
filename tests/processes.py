"""Shared by the tests that start skoop in a subprocess and stop it."""

import signal


def ignore_sigint():
    """A subprocess's preexec_fn: what a shell does to a background job."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
