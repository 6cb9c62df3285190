"""Makes the relaxed still-water starts shipped as package data (issue 32).

    python benches/relaxed_data.py [--dxs 0.01] [--threads 2] [--out FOLDER]

For each spacing, builds ``hpm-rs run standing-wave --dx DX`` with every other flag at its
default (the accurate preset: a relaxed start) with the user cache pointed at a scratch
folder, so the relaxation runs and is kept there, and copies the kept set into
``python/hpm_rs/data/relaxed/`` under its key's name. A run of the scene with exactly those
parameters then reads it instead of relaxing (``hpm_rs.scenes.relaxed_start.look_up``). The
key holds the package version and every fluid option, so a release that changes either
must make the files again; a stale file is never used, only ignored.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path

DATA = Path(__file__).resolve().parent.parent / "python" / "hpm_rs" / "data" / "relaxed"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--dxs", default="0.01", help="comma-separated spacings (0.01)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", type=Path, default=DATA, help="where the sets go (the package data)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        os.environ["HPM_RS_CACHE"] = str(Path(scratch) / "cache")
        from hpm_rs import scenes
        from hpm_rs.run.runner import scene_parameters

        spec = scenes.SCENES["standing-wave"]
        for dx in (float(v) for v in args.dxs.split(",")):
            params = scene_parameters(spec, {"dx": dx, "threads": args.threads})
            t0 = time.perf_counter()
            spec.build_in(params, Path(scratch))
            (Path(scratch) / "relaxed_start.npz").unlink(missing_ok=True)
            print(f"dx {dx:g}: relaxed in {time.perf_counter() - t0:.0f} s")
        kept = sorted((Path(scratch) / "cache" / "relaxed").glob("*.npz"))
        args.out.mkdir(parents=True, exist_ok=True)
        for path in kept:
            shutil.copyfile(path, args.out / path.name)
            print(f"{args.out / path.name}: {path.stat().st_size / 1024:.0f} KiB")


if __name__ == "__main__":
    main()
