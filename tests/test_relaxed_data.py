"""The relaxed starts shipped as package data (issue 32): the main job's is there, each is
the set of a built-in default of this version (else the file is stale and never used), and
each is a sound still-water set.

A stale file fails here with the command that remakes it (``benches/relaxed_data.py``).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hpm_rs import scenes
from hpm_rs.io import cache
from hpm_rs.run.runner import scene_parameters
from hpm_rs.scenes import relaxed_start

DATA = Path(relaxed_start.__file__).resolve().parent.parent / "data" / relaxed_start.CACHE_KIND
SHIPPED = sorted(DATA.glob("*.npz"))
SPEC = scenes.SCENES["standing-wave"]
REMAKE = "remake it: python benches/relaxed_data.py --dxs DX (or --from-run a finished run)"


def _defaults(dx: float) -> dict:
    return scene_parameters(SPEC, {"dx": dx})


def test_the_main_jobs_relaxed_start_is_shipped() -> None:
    # `hpm-rs run standing-wave` (dx 0.01, the accurate preset) reads its start from the
    # package instead of relaxing 2,000 steps: the cache is off in the tests, no run folder.
    params = _defaults(0.01)
    assert params["lattice"] == "relaxed"
    key = SPEC.relaxed_key(params)
    assert (DATA / cache.entry_name(key)).is_file(), f"no shipped set for the main job; {REMAKE}"
    found = relaxed_start.look_up(key, 2, None, None)
    assert found is not None


@pytest.mark.parametrize("path", SHIPPED, ids=[p.name[:12] for p in SHIPPED])
def test_each_shipped_set_is_a_current_default_and_sound(path: Path) -> None:
    with np.load(path, allow_pickle=False) as f:
        key = str(f["key"])
    stored = json.loads(key)
    dx = float(stored["spacing"])
    want = SPEC.relaxed_key(_defaults(dx))
    assert key == want, f"{path.name}: stale (the defaults at dx {dx:g} changed); {REMAKE}"
    assert path.name == cache.entry_name(key)
    found = relaxed_start.read_packaged(key, 2)
    assert found is not None
    positions, masses = found
    depth, wavelength, density = stored["depth"], stored["wavelength"], stored["density"]
    # Every lattice particle of the still water, the fluid's mass unchanged.
    columns, rows = round(wavelength / dx), round(depth / dx)
    assert positions.shape == (columns * rows, 2)
    assert math.isclose(masses.sum(), density * wavelength * depth, rel_tol=1e-12)
    # Inside the periodic box, above the planar wall, under the still level (a few
    # tenths of a spacing of relaxation above it at most).
    x, y = positions[:, 0], positions[:, 1]
    assert x.min() >= -0.5 * wavelength and x.max() < 0.5 * wavelength
    assert y.min() > -depth
    assert y.max() < 0.5 * dx  # dx 0.01: highest centre at -0.56 dx, lowest 0.075 dx up
    # No pair inside the core: the closest neighbours over cells of one spacing (the box
    # periodic in x).
    shifted = positions - [-0.5 * wavelength, -depth]
    index = np.floor(shifted / dx).astype(int)
    index[:, 0] %= columns
    cells: dict[tuple[int, int], list[int]] = {}
    for i, (cx, cy) in enumerate(index):
        cells.setdefault((int(cx), int(cy)), []).append(i)
    closest = math.inf
    for (cx, cy), members in cells.items():
        near = [
            j
            for ox in (-1, 0, 1)
            for oy in (-1, 0, 1)
            for j in cells.get(((cx + ox) % columns, cy + oy), [])
        ]
        d = shifted[members][:, None, :] - shifted[near][None, :, :]
        d[..., 0] -= wavelength * np.round(d[..., 0] / wavelength)
        r = np.sqrt((d**2).sum(-1))
        r[r == 0.0] = math.inf
        closest = min(closest, float(r.min()))
    assert closest > float(stored["core_radius"]) * dx  # dx 0.01: 0.540 dx, the core 0.5 dx


def test_a_solver_lever_starts_from_the_shipped_set() -> None:
    # The main job with other solver costs (the deferred projection and a factor kept over
    # 3 steps) is the same still water: it reads the shipped set, not a fresh relaxation.
    base = _defaults(0.01)
    lever = scene_parameters(SPEC, {"dx": 0.01, "projection": "deferred", "refactor_newton": 3})
    key, lever_key = SPEC.relaxed_key(base), SPEC.relaxed_key(lever)
    assert key != lever_key
    shipped = relaxed_start.read_packaged(key, 2)
    found = relaxed_start.read_packaged(lever_key, 2)
    assert shipped is not None and found is not None
    np.testing.assert_array_equal(found[0], shipped[0])
    # A change of the physics is another start (the support here): none is shipped.
    other = scene_parameters(SPEC, {"dx": 0.01, "support": 3.5})
    assert relaxed_start.read_packaged(SPEC.relaxed_key(other), 2) is None
