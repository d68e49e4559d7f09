"""The renderer holds numpy's OpenBLAS pool at one thread while it runs, and gives it back."""
import sys

import numpy as np
import pytest

import parasat.render as render_module
from parasat import threads
from parasat.render import render
from parasat.scenes import builtin


def _numpy_uses_openblas() -> bool:
    config = getattr(np.__config__, "CONFIG", {})
    name = config.get("Build Dependencies", {}).get("blas", {}).get("name", "")
    return "openblas" in name.lower()


needs_openblas = pytest.mark.skipif(not (sys.platform.startswith("linux") and _numpy_uses_openblas()),
                                    reason="numpy is not built against OpenBLAS on Linux here")


@needs_openblas
def test_numpys_openblas_pool_is_found():
    assert threads.openblas_pools(), "numpy links OpenBLAS but no pool with thread-count functions was found"


@needs_openblas
def test_the_pool_is_single_threaded_inside_and_restored_after_even_nested():
    get, set_ = threads.openblas_pools()[0]
    set_(2)
    try:
        with threads.single_threaded_blas():
            assert threads.blas_thread_counts() == [1] * len(threads.openblas_pools())
            with threads.single_threaded_blas():
                pass
            assert get() == 1  # the inner block does not restore
        assert get() == 2
        with pytest.raises(RuntimeError):
            with threads.single_threaded_blas():
                raise RuntimeError("boom")
        assert get() == 2
    finally:
        set_(2)


@needs_openblas
def test_render_runs_with_one_blas_thread_and_restores_the_callers_count(monkeypatch):
    seen = []
    original = render_module._render_tile

    def recording(*args, **kwargs):
        seen.append(threads.blas_thread_counts())
        return original(*args, **kwargs)

    monkeypatch.setattr(render_module, "_render_tile", recording)
    get, set_ = threads.openblas_pools()[0]
    set_(2)
    try:
        render(builtin("checker-plane", (32, 24)), "msat", processes=1)
        assert seen and all(counts == [1] * len(counts) for counts in seen)
        assert get() == 2
    finally:
        set_(2)


def test_decorated_functions_keep_their_names_and_docstrings():
    from parasat.plan import make_plan

    assert render.__name__ == "render" and "Render *scene*" in render.__doc__
    assert make_plan.__name__ == "make_plan"
