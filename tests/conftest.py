"""Test set-up: the suite needs the compiled extension ``hpm_rs._core``.

Without it (a fresh checkout, nothing built) the session stops at once with one message
saying how to build it, instead of skipping every test that needs it. ``HPM_PURE_PYTHON=1``
runs the pure-Python tests alone (``hpm_rs.analysis``, the package's import structure): the
package is then registered from ``python/hpm_rs`` without running its ``__init__``.

The user cache (:mod:`hpm_rs.io.cache`) is off in every test (``HPM_RS_CACHE=off``): a test
neither reads the sets of another run nor writes into the home folder; the tests of the
cache point it at their own folder.
"""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path

import pytest

_PACKAGE_DIR = Path(__file__).resolve().parent.parent / "python" / "hpm_rs"
_MISSING: str | None = None


def _register_bare_package() -> None:
    spec = importlib.util.spec_from_file_location(
        "hpm_rs",
        _PACKAGE_DIR / "__init__.py",
        submodule_search_locations=[str(_PACKAGE_DIR)],
    )
    if spec is None:
        return
    module = importlib.util.module_from_spec(spec)  # not executed: no _core import
    sys.modules["hpm_rs"] = module


try:
    import hpm_rs  # noqa: F401
except ImportError as exc:
    _MISSING = str(exc)
    if os.environ.get("HPM_PURE_PYTHON") == "1" and _PACKAGE_DIR.is_dir():
        _register_bare_package()


def pytest_sessionstart(session: pytest.Session) -> None:
    if _MISSING is not None and os.environ.get("HPM_PURE_PYTHON") != "1":
        pytest.exit(
            f"hpm_rs is not importable ({_MISSING}): build the extension first with "
            "`maturin develop --release` (or `pip install .`); HPM_PURE_PYTHON=1 runs only "
            "the pure-Python tests",
            returncode=1,
        )


@pytest.fixture(autouse=True)
def _no_user_cache(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("HPM_RS_CACHE", "off")
