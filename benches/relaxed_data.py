"""Makes the relaxed still-water starts shipped as package data (issue 32).

    python benches/relaxed_data.py [--dxs 0.01,0.02] [--threads 2] [--out FOLDER]
    python benches/relaxed_data.py --from-run benches/results/standing-wave-dx0.01-default

For each spacing, ``hpm-rs run standing-wave --dx DX`` with every other flag at its default
(the accurate preset: a relaxed start) asks for the relaxed set of one key
(``StandingWave.relaxed_key``). Without ``--from-run`` the set is relaxed here, with the
user cache pointed at a scratch folder; with it, the set is taken from a finished run's
``relaxed_start.npz`` (a run of the defaults, e.g. the main job), which must hold the set of
exactly that key. Either way the set goes into ``python/hpm_rs/data/relaxed/`` under its
key's name, and a run of the scene with those parameters then reads it instead of relaxing
(``hpm_rs.scenes.relaxed_start.look_up``).

The key holds the package version and every fluid option, so a release that changes either
must make the files again: ``tests/test_relaxed_data.py`` fails when a shipped file is not
the set of some built-in default any more. A stale file is never used, only ignored.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

DATA = Path(__file__).resolve().parent.parent / "python" / "hpm_rs" / "data" / "relaxed"


def default_params(dx: float, threads: int) -> dict:
    """The parameters of ``hpm-rs run standing-wave --dx DX`` (every other flag default)."""
    from hpm_rs import scenes
    from hpm_rs.run.runner import scene_parameters

    return scene_parameters(scenes.SCENES["standing-wave"], {"dx": dx, "threads": threads})


def ship(key: str, positions, masses, out: Path) -> Path:
    """Writes the set into ``out`` under its key's name (compressed: the masses of the
    still water are all equal)."""
    import numpy as np
    from hpm_rs.io import cache

    out.mkdir(parents=True, exist_ok=True)
    path = out / cache.entry_name(key)
    np.savez_compressed(
        path,
        key=np.array(key),
        positions=np.asarray(positions, dtype=np.float64),
        masses=np.asarray(masses, dtype=np.float64),
    )
    return path


def from_run(folder: Path, threads: int, out: Path) -> None:
    """Ships the relaxed set of a finished run of the defaults kept in ``folder``."""
    import json

    import numpy as np
    from hpm_rs import scenes
    from hpm_rs.scenes import relaxed_start

    kept = folder / "relaxed_start.npz"
    with np.load(kept, allow_pickle=False) as f:
        key = str(f["key"])
    dx = float(json.loads(key)["spacing"])
    want = scenes.SCENES["standing-wave"].relaxed_key(default_params(dx, threads))
    if key != want:
        raise SystemExit(f"{kept}: not the set of the defaults at dx {dx:g} (key {key})")
    found = relaxed_start.read(kept, key)
    if found is None:
        raise SystemExit(f"{kept}: no finished, sound relaxed set")
    path = ship(key, *found, out)
    print(f"dx {dx:g}: {path}: {path.stat().st_size / 1024:.0f} KiB")


def relax_here(dxs: list[float], threads: int, out: Path) -> None:
    """Relaxes the defaults' set at each spacing (user cache in a scratch folder) and
    ships it."""
    with tempfile.TemporaryDirectory() as scratch:
        os.environ["HPM_RS_CACHE"] = str(Path(scratch) / "cache")
        from hpm_rs import scenes
        from hpm_rs.scenes import relaxed_start

        spec = scenes.SCENES["standing-wave"]
        for dx in dxs:
            params = default_params(dx, threads)
            key = spec.relaxed_key(params)
            t0 = time.perf_counter()
            spec.build_in(params, Path(scratch))
            found = relaxed_start.read_cached(key)
            if found is None:
                raise SystemExit(f"dx {dx:g}: the relaxation kept no set in the cache")
            path = ship(key, *found, out)
            print(
                f"dx {dx:g}: relaxed in {time.perf_counter() - t0:.0f} s; "
                f"{path}: {path.stat().st_size / 1024:.0f} KiB"
            )
            (Path(scratch) / "relaxed_start.npz").unlink(missing_ok=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--dxs", default="0.01", help="comma-separated spacings (0.01)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument(
        "--from-run", type=Path, default=None, help="a finished run's folder to take the set from"
    )
    ap.add_argument("--out", type=Path, default=DATA, help="where the sets go (the package data)")
    args = ap.parse_args()
    if args.from_run is not None:
        from_run(args.from_run, args.threads, args.out)
    else:
        relax_here([float(v) for v in args.dxs.split(",")], args.threads, args.out)


if __name__ == "__main__":
    main()
