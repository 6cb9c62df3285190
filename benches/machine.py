"""The machine and the commit a benchmark ran on, for its tables (shared by the bench scripts,
which put ``benches/`` on their import path), and the provenance file of a stored run."""

from __future__ import annotations

import datetime
import json
import os
import platform
import shlex
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def cpu_model() -> str:
    """The CPU's model name from ``/proc/cpuinfo`` (else the platform's word for it)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def commit() -> str:
    """The short commit of the checkout, ``-dirty`` when ``rust/`` or ``python/`` differ."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "diff", "--quiet", "HEAD", "--", "rust", "python"], cwd=ROOT, check=False
        ).returncode
        return head + ("-dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def cores() -> int:
    """The logical CPUs of this machine."""
    return os.cpu_count() or 0


def provenance(command: list[str]) -> dict[str, object]:
    """What ``docs/results.md`` names for a stored run: its command, commit, CPU and date."""
    return {
        "command": " ".join(shlex.quote(a) for a in command),
        "commit": commit(),
        "cpu": cpu_model(),
        "cores": cores(),
        "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d"),
    }


def main(argv: list[str]) -> int:
    """``python benches/machine.py OUT_FOLDER -- COMMAND ...``: runs COMMAND, then writes
    ``OUT_FOLDER/provenance.json`` (command, commit, CPU, cores, date, the load average
    before and after) beside the run's own
    ``summary.json``, where ``benches/record.py`` reads it."""
    if len(argv) < 3 or argv[1] != "--":
        print(main.__doc__, file=sys.stderr)
        return 2
    out, command = Path(argv[0]), argv[2:]
    stamp = provenance(command)
    before = os.getloadavg()[0]
    rc = subprocess.run(command, cwd=ROOT, check=False).returncode
    # The 1-minute load average before and after: above the run's own threads, other work
    # shared the cores and the wall times are upper bounds.
    stamp["load_average"] = [round(before, 2), round(os.getloadavg()[0], 2)]
    if rc == 0:
        (ROOT / out / "provenance.json").write_text(json.dumps(stamp, indent=1) + "\n")
    return rc


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
