"""Session-wide test configuration.

pip ``bpy`` 4.5 can deadlock in its C++ static destructors while the interpreter exits
(gdb shows the main thread waiting in ``~GlobalState`` for bpy's ``delayed_close``
thread, forever, after "Not freed memory blocks" is printed): a run whose tests have
all finished then hangs for as long as CI lets it. When ``bpy`` was imported into the
pytest process, the process therefore finishes itself once pytest is completely done:
it runs the Python atexit handlers, flushes, and calls ``os._exit`` with pytest's own
exit status. Set ``PARASAT_PYTEST_NORMAL_EXIT=1`` to get the normal exit instead.

Once, a full run's CLI signal tests (``tests/hostile``) saw SIGINT ignored in their
subprocesses: an ignored signal is the one disposition a child inherits through exec,
so something earlier in the run had left the pytest process ignoring SIGINT (not found
by running the directories in pairs). After each test the disposition is checked: a
test that leaves SIGINT or SIGTERM ignored gets a warning naming it, and the default
is restored, so no later test inherits it.
"""
import atexit
import os
import signal
import sys
import warnings

import pytest

_SESSION = {}


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_teardown(item, nextitem):
    yield
    for sig, default in ((signal.SIGINT, signal.default_int_handler), (signal.SIGTERM, signal.SIG_DFL)):
        if signal.getsignal(sig) == signal.SIG_IGN:
            warnings.warn(f"{item.nodeid} left {sig.name} ignored in the test process; restored")
            signal.signal(sig, default)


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
