"""Session-wide test configuration.

pip ``bpy`` 4.5 can deadlock in its C++ static destructors while the interpreter exits
(gdb shows the main thread waiting in ``~GlobalState`` for bpy's ``delayed_close``
thread, forever, after "Not freed memory blocks" is printed): a run whose tests have
all finished then hangs for as long as CI lets it. When ``bpy`` was imported into the
pytest process, the process therefore finishes itself once pytest is completely done:
it runs the Python atexit handlers, flushes, and calls ``os._exit`` with pytest's own
exit status. Set ``PARASAT_PYTEST_NORMAL_EXIT=1`` to get the normal exit instead.
"""
import atexit
import os
import sys

import pytest

_SESSION = {}


def pytest_sessionfinish(session, exitstatus):
    _SESSION["exitstatus"] = int(exitstatus)


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    if "bpy" not in sys.modules or "exitstatus" not in _SESSION or os.environ.get("PARASAT_PYTEST_NORMAL_EXIT"):
        return
    atexit._run_exitfuncs()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(_SESSION["exitstatus"])
