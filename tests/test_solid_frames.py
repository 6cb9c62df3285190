"""A solid scene's particle frames: written in both formats and read back, with the
bodies' kind, positions and the density of the deformed body."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hpm_rs import cli, load


@pytest.mark.parametrize("fmt", ["hdf5", "vtk"])
def test_a_solid_scene_writes_frames_that_load_back(tmp_path: Path, fmt: str) -> None:
    out = tmp_path / "rings"
    argv = ["run", "colliding-rings", "--t-end", "4e-4", "--output-every", "1e-4"]
    assert cli.main([*argv, "--format", fmt, "--quiet", "--out", str(out)]) == 0
    run = load(out)
    assert run.n_frames >= 2
    assert set(np.unique(run.kinds)) == {2}  # every particle an elastic body's
    n = run.kinds.shape[0]
    assert run.positions.shape == (run.n_frames, n, 2)
    # m/(V J): the rubber's 1200 kg/m³ in the reference configuration, then the deformed
    # body's (measured: at most 4.9 % off it, at the contact, over these 0.4 ms of impact).
    rho0 = float(run.parameters.get("density", 1200.0))
    assert np.allclose(run.density[0], rho0, rtol=1e-12)
    dev = float(np.max(np.abs(run.density / rho0 - 1.0)))
    assert 1e-3 < dev < 0.15, dev
    assert np.all(run.pressure == 0.0)
