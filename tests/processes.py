"""Shared by the tests that start skoop in a subprocess and stop it."""

import signal


def ignore_sigint():
    """A subprocess's preexec_fn: what a shell does to a background job."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def default_sigint():
    """A subprocess's preexec_fn: what a terminal's foreground job has. Without
    it a child of a test suite started in the background (nohup, `&`) inherits
    the ignored SIGINT, and Ctrl-C is never seen."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
