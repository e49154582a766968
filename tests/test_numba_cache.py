"""numba's on-disk kernel cache where it cannot be kept: the kernels run uncached and say so once.

Two ways it fails: no cache *locator* (an unwritable install and no writable user cache; numba raises
at decoration, so at ``import edwards_full``), and a write that fails after a compilation (a full
disk or a file-size limit: EFBIG inside the first call).  ``edwards_full._kernels._cached`` is the
decorator every kernel is made with; each test decorates a small function of its own with it.
"""
from __future__ import annotations

import errno

import numpy as np
import pytest

from edwards_full import _kernels

pytestmark = pytest.mark.skipif(not _kernels.AVAILABLE, reason="numba is not installed")


def _double(x):
    out = np.empty_like(x)
    for i in range(x.size):
        out[i] = 2.0 * x[i]
    return out


@pytest.fixture(autouse=True)
def _warn_again(monkeypatch):
    monkeypatch.setattr(_kernels, "_CACHE_WARNED", False)


def test_no_locator_compiles_uncached_with_one_warning(monkeypatch):
    from numba.core import caching, config

    monkeypatch.setattr(config, "CACHE_LOCATOR_CLASSES", "", raising=False)
    monkeypatch.setattr(caching.CacheImpl, "_locator_classes", [])  # as in an unwritable install
    with pytest.raises(RuntimeError, match="no locator"):  # what numba itself does (the crash before)
        import numba

        numba.njit(cache=True)(_double)
    with pytest.warns(RuntimeWarning, match="kernel cache is off.*no locator"):
        fn = _kernels._cached(nogil=True)(_double)
    assert np.array_equal(fn(np.arange(3.0)), [0.0, 2.0, 4.0])


def test_a_failed_cache_write_keeps_the_compiled_kernel(monkeypatch):
    from numba.core.caching import NullCache

    fn = _kernels._cached(nogil=True)(_double)  # a dispatcher of its own

    def full_disk(*args, **kwargs):
        raise OSError(errno.EFBIG, "File too large")

    monkeypatch.setattr(fn._cache._cache_file, "save", full_disk)
    monkeypatch.setattr(fn._cache, "_load_overload", lambda *a: None)  # a cold cache: compile, then write
    with pytest.warns(RuntimeWarning, match="kernel cache is off.*File too large"):
        got = fn(np.arange(3.0))
    assert np.array_equal(got, [0.0, 2.0, 4.0])
    assert isinstance(fn._cache, NullCache)  # no second try at every new signature
    assert np.array_equal(fn(np.arange(2, dtype=np.float32)), [0.0, 2.0])
