"""The record of results (``docs/results.md``) is what ``benches/record.py`` writes from the
stored runs under ``benches/results/``: a stored run or the script changed without the
record being written again fails here, with the command that writes it."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "benches" / "record.py"
RECORD = ROOT / "docs" / "results.md"


def test_the_record_is_what_its_script_writes_from_the_stored_runs() -> None:
    done = subprocess.run(
        [sys.executable, str(SCRIPT), "--check"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 0, done.stderr + done.stdout


def test_the_record_speaks_of_the_software_not_of_its_sessions() -> None:
    text = RECORD.read_text()
    for pattern in (r"\btoday\b", r"\bthis session\b", r"\bissue \d+", r"#\d+\b"):
        assert not re.search(pattern, text, re.IGNORECASE), pattern
