"""The standing wave's start: in 3D out of the box (the periodic slab's default width
follows the kernel support, so ``hpm-rs run standing-wave --dim 3`` is a slab the periodic
neighbour search accepts at every preset), and realisations a run can name
(``--realisation K``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hpm_rs import cli, scenes
from hpm_rs.geometry import slab_layers


@pytest.mark.parametrize("preset", ["accurate", "paper"])
def test_the_default_slab_is_wider_than_twice_the_interaction_radius(preset: str) -> None:
    # `--dim 3` and nothing else (the preset given only to cover both).
    spec = scenes.SCENES["standing-wave"]
    params = spec.run_parameters(spec.parser().parse_args(["--dim", "3", "--preset", preset]))
    radius = params["support"] * (1.0 + params["skin"])  # in spacings
    layers = params["slab_layers"]
    assert layers > 2.0 * radius, (layers, radius)
    # The fewest such layers, and never fewer than the 8 of the paper's slab: 10 for the
    # accurate preset (support 4, skin 0.15), 8 for the paper's (support 2.5).
    assert layers - 1 <= max(7.0, 2.0 * radius)
    assert layers == {"accurate": 10, "paper": 8}[preset]
    assert slab_layers(4.0, 0.15) == 10


def test_a_3d_run_with_the_default_slab_runs(tmp_path: Path) -> None:
    # The default slab at a coarse spacing from the square lattice (no relaxation, so the
    # test is short: 2000 particles, 5 steps).
    out = tmp_path / "wave3d"
    argv = ["run", "standing-wave", "--dim", "3", "--dx", "0.1", "--lattice", "square"]
    code = cli.main([*argv, "--t-end", "0.005", "--quiet", "--format", "none", "--out", str(out)])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["parameters"]["slab_layers"] == 10
    assert summary["steps"] == 5
    assert summary["info"]["slab_thickness"] == pytest.approx(1.0)


def test_a_realisation_is_a_named_reproducible_start() -> None:
    # `--realisation K`: the start displaced by 1e-6 spacings of seeded noise; the same K
    # is the same start bit for bit, another K another one, 0 the start itself.
    from hpm_rs.scenes.standing_wave import standing_wave_simulation

    def start(k: int) -> np.ndarray:
        sim = standing_wave_simulation(spacing=0.1, dt=4e-3, lattice="square", realisation=k)
        return np.asarray(sim.positions)

    base, one, again, two = start(0), start(1), start(1), start(2)
    np.testing.assert_array_equal(one, again)
    assert not np.array_equal(one, two)
    shift = np.abs(one - base).max() / 0.1
    # Measured: at most 3.1e-6 spacings (about three standard deviations of 1e-6).
    assert 1e-7 < shift < 1e-5, shift
    spec = scenes.SCENES["standing-wave"]
    params = spec.run_parameters(spec.parser().parse_args(["--realisation", "3"]))
    assert params["realisation"] == 3
