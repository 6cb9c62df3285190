"""Parameter sweeps on Dask distributed: ``hpm-rs sweep SCENE --param K=V1,V2 … --out DIR``.

The grid is every combination of the ``--param`` values. Each configuration runs in a
Dask worker process through the same code as ``hpm-rs run`` (:func:`hpm_rs.runner.run`,
into ``DIR/runs/<config>``); the results are gathered into ``DIR/sweep.csv``: the
configuration's parameters, its exit code, wall times, step count, error message and every
numeric entry of its ``summary.json`` (the scene's errors against theory or experiment,
conservation errors, Newton statistics), flattened with dots.

By default the runs go to a :class:`distributed.LocalCluster` on this machine;
``scheduler="tcp://host:8786"`` sends them to a running scheduler (every worker needs
``hpm_rs`` installed and ``DIR`` on a shared file system). A scheduler that does not
answer within ``connect_timeout`` seconds is a :class:`SweepError`.
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import logging
import math
import os
import re
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tqdm import tqdm

from .. import scenes
from ..util import atomic_write, describe, error
from .runner import attempt, scene_parameters

__all__ = ["SweepError", "configurations", "parse_grid", "resolve", "run_one", "sweep"]

log = logging.getLogger("hpm_rs")

FIXED_COLUMNS = ["config", "exit_code", "wall_time_s", "step_time_s", "steps", "error"]
_SKIP = {
    "parameters",
    "timers",
    "info",
    "outputs",
    "version",
    "scene",
    "snapshot_times",
    "wall_time_s",
    "setup_time_s",
    "steps_per_second",
    "resumed_from_step",
    "error",
    "steps",
}


class SweepError(Exception):
    """A sweep that cannot start or finish (bad grid, unreachable scheduler, …)."""


def parse_grid(items: Sequence[str]) -> list[tuple[str, list[str]]]:
    """``["dx=0.04,0.02", "dt=2e-3,1e-3"]`` → ``[("dx", ["0.04", "0.02"]), …]``."""
    grid: list[tuple[str, list[str]]] = []
    for item in items:
        key, sep, values = item.partition("=")
        key = key.strip().replace("-", "_")
        vals = [v.strip() for v in values.split(",") if v.strip()]
        if not sep or not key or not vals:
            raise SweepError(f"--param {item!r}: expected KEY=V1,V2,...")
        if any(k == key for k, _ in grid):
            raise SweepError(f"--param {key} is given twice")
        grid.append((key, vals))
    if not grid:
        raise SweepError("no --param given: nothing to sweep")
    return grid


def resolve(scene: str) -> tuple[scenes.SceneSpec, dict[str, Any]]:
    """The scene (a built-in name or a scene file) and its full default parameters."""
    spec = scenes.SCENES.get(scene)
    if spec is not None:
        return spec, {**spec.defaults(), "out": "."}
    path = Path(scene)
    if not (scene.endswith(".toml") or path.is_file()):
        known = ", ".join(sorted(scenes.SCENES))
        raise SweepError(f"unknown scene {scene!r} (a scene file or one of: {known})")
    try:
        loaded = scenes.load_scene(path)
    except scenes.SceneFileError as exc:
        raise SweepError(str(exc)) from None
    return loaded.spec, loaded.params


def configuration_parameters(
    scene: str, spec: scenes.SceneSpec, base: dict[str, Any], overrides: dict[str, Any]
) -> dict[str, Any]:
    """The full parameters of one configuration of a sweep of ``scene`` (``spec`` and its
    ``base`` parameters from :func:`resolve`): a built-in scene's through its flags, as
    ``hpm-rs run`` resolves them; a scene file's read again with the overrides in its
    tables (:func:`hpm_rs.scenes.load_scene`). Either way what a preset derives from the
    spacing and the step (the support, the core's pressure) follows the swept values."""
    if scenes.SCENES.get(scene) is spec:
        return scene_parameters(spec, overrides)
    try:
        loaded = scenes.load_scene(Path(scene), overrides)
    except scenes.SceneFileError as exc:
        raise SweepError(str(exc)) from None
    return {**base, **loaded.params, **overrides}


def _convert(key: str, text: str, current: Any) -> Any:
    try:
        if isinstance(current, bool):
            if text.lower() not in ("true", "false", "1", "0"):
                raise ValueError(text)
            return text.lower() in ("true", "1")
        if isinstance(current, int):
            return int(text)
        if isinstance(current, float) or current is None:
            value = float(text)
            if not math.isfinite(value):
                raise ValueError(text)
            return value
        if isinstance(current, str):
            return text
    except ValueError:
        kind = "an integer" if isinstance(current, int) else "a number"
        raise SweepError(f"--param {key}: {text!r} is not {kind}") from None
    raise SweepError(f"--param {key}: this parameter ({type(current).__name__}) cannot be swept")


def configurations(
    params: dict[str, Any], grid: Sequence[tuple[str, Sequence[str]]]
) -> list[dict[str, Any]]:
    """The overrides of every grid point, the last ``--param`` varying fastest; values
    take the type of the parameter they replace."""
    for key, _ in grid:
        if key in ("out", "frames_every", "frame_formats") or key not in params:
            known = ", ".join(
                sorted(k for k in params if k not in ("out", "frames_every", "frame_formats"))
            )
            raise SweepError(f"--param {key}: not a parameter of this scene (known: {known})")
    typed = [[_convert(k, v, params[k]) for v in vals] for k, vals in grid]
    keys = [k for k, _ in grid]
    return [dict(zip(keys, combo)) for combo in itertools.product(*typed)]


def _flatten(prefix: str, value: Any, out: dict[str, float]) -> None:
    if isinstance(value, dict):
        for k, v in value.items():
            _flatten(f"{prefix}.{k}" if prefix else str(k), v, out)
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        out[prefix] = float(value)


def metrics(summary: dict[str, Any]) -> dict[str, float]:
    """The numeric entries of a run's summary (its errors and statistics), flattened."""
    out: dict[str, float] = {}
    for key, value in summary.items():
        if key not in _SKIP:
            _flatten(key, value, out)
    return out


def _config_name(k: int, overrides: dict[str, Any]) -> str:
    text = "_".join(f"{key}={value}" for key, value in overrides.items())
    return f"{k:03d}_" + re.sub(r"[^A-Za-z0-9_.=+-]", "-", text)


def run_one(
    scene_name: str, params: dict[str, Any], out: str, force: bool = False
) -> dict[str, Any]:
    """Runs one configuration (in a worker process) exactly as ``hpm-rs run`` does and
    returns its row of ``sweep.csv`` (without the configuration's parameters)."""
    spec = scenes.get(scene_name)
    if spec is None:
        raise SweepError(f"unknown scene {scene_name!r}")
    started = time.perf_counter()
    code, refused = attempt(
        spec,
        params,
        Path(out),
        quiet=True,
        checkpoint_every=int(params.get("checkpoint_every", 0) or 0),
        force=force,
    )
    wall = time.perf_counter() - started
    summary: dict[str, Any] = {}
    try:
        summary = (
            {"error": refused}
            if refused is not None
            else json.loads((Path(out) / "summary.json").read_text(encoding="utf-8"))
        )
    except (OSError, ValueError) as exc:
        summary = {"error": f"no summary: {describe(exc)}"}
    return {
        "exit_code": code,
        "wall_time_s": wall,
        "step_time_s": summary.get("wall_time_s"),
        "steps": summary.get("steps"),
        "error": summary.get("error") or "",
        **metrics(summary),
    }


def _client(scheduler: str | None, workers: int, connect_timeout: float) -> Any:
    try:
        from distributed import Client, LocalCluster
    except ImportError as exc:
        raise SweepError(
            f"hpm-rs sweep needs Dask, an optional extra: pip install 'hpm_rs[dask]' ({exc})"
        ) from None
    if scheduler is None:
        n = workers if workers > 0 else max(1, os.cpu_count() or 1)
        cluster = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.ERROR,
        )
        return Client(cluster)
    try:
        return Client(scheduler, timeout=connect_timeout)
    except (OSError, TimeoutError, ValueError) as exc:
        raise SweepError(
            f"the Dask scheduler at {scheduler} did not answer within {connect_timeout:g} s "
            f"({describe(exc)})"
        ) from None


def sweep(
    scene: str,
    grid: Sequence[tuple[str, Sequence[str]]],
    out: str | os.PathLike[str],
    *,
    scheduler: str | None = None,
    workers: int = 0,
    threads: int = 1,
    connect_timeout: float = 10.0,
    quiet: bool = False,
    force: bool = False,
) -> int:
    """Runs the grid and writes ``out/sweep.csv`` (a folder holding a sweep already is
    refused unless ``force``); returns 0 when every configuration
    succeeded, 2 otherwise (the table still holds every row). Raises :class:`SweepError`
    before any run on a bad grid, an unwritable ``out`` or an unreachable scheduler."""
    spec, base = resolve(scene)
    configs = configurations(base, grid)
    root = Path(out).resolve()
    if (root / "sweep.csv").exists() and not force:
        raise SweepError(
            f"{root} holds another sweep (sweep.csv); choose another --out or give --force"
        )
    # Every configuration's parameters first, each value checked as its flag checks it:
    # a grid holding a bad value is refused before a folder is made or a run started.
    jobs = []
    for k, overrides in enumerate(configs):
        name = _config_name(k, overrides)
        fixed = {"threads": threads, "frames_every": 0.0}
        try:
            params = configuration_parameters(scene, spec, base, {**overrides, **fixed})
        except ValueError as exc:
            given = ", ".join(f"{key}={value}" for key, value in overrides.items())
            raise SweepError(f"--param {given}: {exc}") from None
        params["out"] = str(root / "runs" / name)
        jobs.append((name, overrides, params))
    try:
        (root / "runs").mkdir(parents=True, exist_ok=True)
        probe = root / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise SweepError(f"cannot write to the output folder {root}: {describe(exc)}")

    client = _client(scheduler, workers, connect_timeout)
    started = time.perf_counter()
    rows: list[dict[str, Any]] = []
    try:
        log.info("sweep of %d configurations on %s", len(jobs), client.scheduler.address)
        futures = {
            client.submit(run_one, spec.name, params, params["out"], force, pure=False): (
                k,
                name,
                ov,
            )
            for k, (name, ov, params) in enumerate(jobs)
        }
        from distributed import as_completed

        bar = None if quiet else tqdm(total=len(futures), unit="run", desc="sweep")
        results: dict[int, dict[str, Any]] = {}
        for fut in as_completed(futures):
            k, name, ov = futures[fut]
            try:
                row = fut.result()
            except Exception as exc:  # noqa: BLE001  (a worker died or the task raised)
                row = {"exit_code": 2, "error": describe(exc)}
            results[k] = {"config": name, **ov, **row}
            if bar is not None:
                bar.update(1)
        if bar is not None:
            bar.close()
        rows = [results[k] for k in sorted(results)]
    finally:
        cluster = getattr(client, "cluster", None)
        client.close()
        if scheduler is None and cluster is not None:
            cluster.close()
    total = time.perf_counter() - started

    keys = [k for k, _ in grid]
    metric_keys = sorted({k for r in rows for k in r} - set(keys) - set(FIXED_COLUMNS))
    columns = ["config", *keys, *FIXED_COLUMNS[1:], *metric_keys]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=columns, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({c: _cell(r.get(c)) for c in columns})
    atomic_write(root / "sweep.csv", lambda fh: fh.write(buf.getvalue().encode()))
    failed = sum(1 for r in rows if r.get("exit_code") != 0)
    if not quiet:
        print(f"hpm-rs: {len(rows)} runs in {total:.1f} s → {root / 'sweep.csv'}")
    if failed:
        error(f"{failed} of {len(rows)} configurations failed (see {root / 'sweep.csv'})")
        return 2
    return 0


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return str(value)
