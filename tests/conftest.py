"""Session-wide test configuration.

pip ``bpy`` 4.5 can deadlock in a C++ static destructor (its delayed-close thread's
global state) while the process exits, after every test has passed: the run then hangs
for as long as CI lets it. When ``bpy`` was imported, the session therefore ends with
``os._exit`` right after pytest has printed its summary, with pytest's own exit status.
"""
import os
import sys

import pytest

_EXIT_STATUS = {"code": 0}


def pytest_sessionfinish(session, exitstatus):
    _EXIT_STATUS["code"] = int(exitstatus)


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    if "bpy" in sys.modules:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(_EXIT_STATUS["code"])
