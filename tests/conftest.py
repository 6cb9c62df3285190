"""Test set-up: make the pure-Python modules importable before the extension is built.

``import hpm_rs`` needs the compiled ``hpm_rs._core``. When it is missing (a fresh checkout,
nothing built), the package is registered from ``python/hpm_rs`` *without* running its
``__init__``, so that ``hpm_rs.theory`` and ``hpm_rs.surface`` can still be tested;
``hpm_rs._core`` stays unimportable and the tests that need it skip themselves with
``pytest.importorskip``. With the extension installed this file changes nothing.
"""

from __future__ import annotations

import importlib.util
import sys
import warnings
from pathlib import Path

_PACKAGE_DIR = Path(__file__).resolve().parent.parent / "python" / "hpm_rs"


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
    warnings.warn(
        f"hpm_rs._core is not built: testing the pure-Python modules from {_PACKAGE_DIR} only",
        stacklevel=1,
    )


try:
    import hpm_rs  # noqa: F401
except ImportError:
    if _PACKAGE_DIR.is_dir():
        _register_bare_package()
