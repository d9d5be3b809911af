"""Optional packages in tests: the test environment (``make test``: the lock's ``[all,dev]``) has all of
them, so under ``SDM_REQUIRE_ALL_BACKENDS=1`` (set by ``make test`` and CI) a missing one fails the test
instead of skipping it. Without that variable (a developer's partial install) it is a skip with a reason."""

from __future__ import annotations

import importlib
import os

import pytest


def require_all() -> bool:
    return os.environ.get("SDM_REQUIRE_ALL_BACKENDS") == "1"


def need(module: str):
    """Import `module`; a missing one is a failure under SDM_REQUIRE_ALL_BACKENDS=1, a skip otherwise."""
    if require_all():
        return importlib.import_module(module)
    return pytest.importorskip(module)
