"""The standing wave in 3D out of the box: the periodic slab's default width follows the
kernel support, so ``hpm-rs run standing-wave --dim 3`` is a slab the periodic neighbour
search accepts at every preset."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from hpm_rs import cli, scenes
from hpm_rs.scenes.standing_wave import slab_layers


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
