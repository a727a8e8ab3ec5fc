"""A child process that runs calls into ``skoop._native`` for the fault suite.

An abort in native code (a failed allocation, a panic that escapes, a
segfault) ends the process it happens in. Run in pytest's own process it would
end the whole test session; run here it ends the child, the parent sees the
exit status and reports the call that caused it as a failed test, and the next
call gets a fresh child. A call that does not answer within the timeout (a
hang) is killed the same way. Calls cost a pipe round trip, not a process
start, so thousands of them fit in a test run.

A call is Python source run with ``np`` and the ``_native`` names in scope
plus the given variables; what it leaves in ``result`` comes back.
"""

from __future__ import annotations

import multiprocessing
import pickle
import traceback
from dataclasses import dataclass
from typing import Any

#: how long one call may take before it counts as a hang (seconds); the
#: largest legitimate call in the suite takes well under one
CALL_TIMEOUT_S = 30.0

#: the child's address-space limit: a request for more memory than this must
#: fail at once with MemoryError (as on a machine that lacks it) instead of
#: swapping the test machine or waking the OOM killer
ADDRESS_SPACE_BYTES = 4 << 30


@dataclass
class Outcome:
    """What one call did: returned (`result`), raised (`error`, `message`), or
    ended the child (`died`, with its exit status; negative: the signal)."""

    code: str
    result: Any = None
    error: str | None = None  # qualified name of the exception type
    message: str = ""
    is_exception: bool = True  # False for a BaseException that is no Exception (pyo3's PanicException)
    died: int | None = None
    hung: bool = False

    @property
    def returned(self) -> bool:
        return self.error is None and self.died is None and not self.hung

    def describe(self) -> str:
        if self.died is not None:
            return f"the process died (exit status {self.died}) running:\n{self.code}"
        if self.hung:
            return f"no answer within {CALL_TIMEOUT_S} s running:\n{self.code}"
        if self.error is not None:
            return f"raised {self.error}: {self.message}\nrunning:\n{self.code}"
        return f"returned {self.result!r}\nrunning:\n{self.code}"


def _serve(conn) -> None:  # the child's loop
    import resource

    resource.setrlimit(resource.RLIMIT_AS, (ADDRESS_SPACE_BYTES, ADDRESS_SPACE_BYTES))
    import numpy as np

    import skoop._native as native

    scope = {"np": np, **{name: getattr(native, name) for name in dir(native) if not name.startswith("_")}}
    while True:
        try:
            code, variables = conn.recv()
        except EOFError:
            return
        namespace = {**scope, **variables}
        try:
            exec(code, namespace)
            result = namespace.get("result")
            try:
                pickle.dumps(result)
            except Exception:  # noqa: BLE001 - an unpicklable result comes back as its repr
                result = repr(result)
            conn.send(("ok", result))
        except BaseException as e:  # noqa: BLE001 - the suite judges every kind, PanicException included
            kind = f"{type(e).__module__}.{type(e).__qualname__}"
            conn.send(("raised", kind, str(e) or traceback.format_exc(limit=1), isinstance(e, Exception)))


class Sandbox:
    """One child process at a time; restarted after a death or a hang."""

    def __init__(self) -> None:
        self._ctx = multiprocessing.get_context("spawn")
        self._proc = None
        self._conn = None

    def _start(self) -> None:
        parent, child = self._ctx.Pipe()
        self._proc = self._ctx.Process(target=_serve, args=(child,), daemon=True)
        self._proc.start()
        child.close()
        self._conn = parent

    def _stop(self) -> None:
        if self._proc is not None:
            self._proc.kill()
            self._proc.join()
            self._conn.close()
        self._proc = self._conn = None

    def run(self, code: str, **variables: Any) -> Outcome:
        if self._proc is None or not self._proc.is_alive():
            self._stop()
            self._start()
        try:
            self._conn.send((code, variables))
            if not self._conn.poll(CALL_TIMEOUT_S):
                self._stop()
                return Outcome(code, hung=True)
            reply = self._conn.recv()
        except (EOFError, BrokenPipeError, ConnectionResetError):
            self._proc.join()
            status = self._proc.exitcode
            self._stop()
            return Outcome(code, died=status)
        if reply[0] == "ok":
            return Outcome(code, result=reply[1])
        _, kind, message, is_exception = reply
        return Outcome(code, error=kind, message=message, is_exception=is_exception)

    def close(self) -> None:
        self._stop()
