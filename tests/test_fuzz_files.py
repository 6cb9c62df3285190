"""Crafted checkpoints: a real run's ``checkpoint.npz`` truncated, bit-flipped, stripped of
members, given forged array headers or junk parameters, then resumed. ``hpm-rs resume``
must either continue (exit 0) or refuse with one ``hpm-rs: error:`` line (exit 2) — never
raise, crash, hang or write outside the run folder.

The CI runs 2,000 examples; ``HPM_FUZZ_FILES=20000`` runs the campaign
(``benches/stability/fuzz_files.sh``).
"""

from __future__ import annotations

import io
import json
import os
import shutil
import zipfile
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hpm_rs import cli
from hpm_rs.io.checkpoint import CHECKPOINT
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

EXAMPLES = int(os.environ.get("HPM_FUZZ_FILES", "2000"))

JSON = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(min_value=-(2**70), max_value=2**70)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=12),
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=3)
    ),
    max_leaves=8,
)


@pytest.fixture(scope="module")
def base(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("base") / "run"
    # From the square lattice (the paper's preset): a crafted checkpoint that loses the
    # relaxed start would otherwise relax again on every resume.
    argv = ["run", "standing-wave", "--dx", "0.1", "--dt", "4e-3", "--t-end", "0.008"]
    argv += ["--preset", "paper"]
    assert cli.main([*argv, "--quiet", "--out", str(out)]) == 0
    return out


def _members(path: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as z:
        return {n: z.read(n) for n in z.namelist()}


def _write(path: Path, members: dict[str, bytes]) -> None:
    with zipfile.ZipFile(path, "w") as z:
        for name, data in members.items():
            z.writestr(name, data)


def _npy(value: Any) -> bytes:
    buf = io.BytesIO()
    np.save(buf, value, allow_pickle=False)
    return buf.getvalue()


@st.composite
def mutations(draw: st.DrawFn) -> tuple[str, Any]:
    kind = draw(
        st.sampled_from(
            ["none", "truncate", "flip", "drop", "parameter", "meta", "forge", "replace", "noise"]
        )
    )
    return kind, draw(st.data())


def _mutate(path: Path, kind: str, data: st.DataObject) -> None:
    raw = path.read_bytes()
    if kind == "none":  # the control: the untouched checkpoint must resume
        return
    if kind == "truncate":
        path.write_bytes(raw[: data.draw(st.integers(0, len(raw) - 1))])
        return
    if kind == "flip":
        b = bytearray(raw)
        for _ in range(data.draw(st.integers(1, 8))):
            k = data.draw(st.integers(0, len(b) - 1))
            b[k] ^= 1 << data.draw(st.integers(0, 7))
        path.write_bytes(bytes(b))
        return
    if kind == "noise":
        path.write_bytes(data.draw(st.binary(max_size=512)))
        return
    members = _members(path)
    names = sorted(members)
    if kind == "drop":
        del members[data.draw(st.sampled_from(names))]
    elif kind in ("parameter", "meta"):
        meta = json.loads(str(np.load(io.BytesIO(members["meta.npy"]))))
        if kind == "parameter":
            key = data.draw(st.sampled_from(sorted(meta["parameters"])))
            meta["parameters"][key] = data.draw(JSON)
        else:
            key = data.draw(st.sampled_from(sorted(meta)))
            meta[key] = data.draw(JSON)
        members["meta.npy"] = _npy(np.array(json.dumps(meta)))
    elif kind == "forge":
        # A header claiming a shape (possibly huge) over the member's real bytes.
        name = data.draw(st.sampled_from(names))
        dims = data.draw(st.lists(st.integers(0, 2**40), min_size=0, max_size=3))
        header = {"descr": data.draw(st.sampled_from(["<f8", "<i8", "|b1", "<U4"])),
                  "fortran_order": False, "shape": tuple(dims)}  # fmt: skip
        buf = io.BytesIO()
        np.lib.format.write_array_header_1_0(buf, header)
        members[name] = buf.getvalue() + members[name][128:]
    elif kind == "replace":
        name = data.draw(st.sampled_from(names))
        value = data.draw(
            st.sampled_from(
                [
                    np.zeros(0),
                    np.zeros((3, 5)),
                    np.array("x"),
                    np.array([np.nan, np.inf]),
                    np.arange(7, dtype=np.int64),
                    np.ones((2, 2, 2)),
                ]
            )
        )
        members[name] = _npy(value)
    _write(path, members)


def _resume_crafted(
    base: Path, folder: Path, capsys: pytest.CaptureFixture[str], kind: str, data: Any
) -> str:
    """Resumes a copy of ``base`` in ``folder`` whose checkpoint got mutation ``kind``;
    "resumed" or "refused"."""
    out = folder / "run"
    shutil.copytree(base, out)
    _mutate(out / CHECKPOINT, kind, data)
    capsys.readouterr()
    before = {p.name for p in out.parent.iterdir()}
    code = cli.main(["resume", str(out), "--t-end", "0.012", "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code in (0, 2), (kind, code, err)
    if kind == "none":
        assert code == 0, err
    # Nothing written beside the run folder.
    assert {p.name for p in out.parent.iterdir()} == before
    if code == 2:
        assert len(err) == 1 and err[0].startswith("hpm-rs: error:"), (kind, err)
        # Refused by a check, not by a core panic that the run loop's catch-all turned
        # into one line.
        assert "PanicException" not in err[0], (kind, err)
        event(f"{kind}: refused")
        return "refused"
    event(f"{kind}: resumed")
    return "resumed"


def test_a_crafted_checkpoint_resumes_or_is_refused_in_one_line(
    base: Path,
    tmp_path_factory: pytest.TempPathFactory,
    capsys: pytest.CaptureFixture[str],
) -> None:
    outcomes: Counter[tuple[str, str]] = Counter()

    @settings(
        max_examples=EXAMPLES,
        deadline=None,
        derandomize=EXAMPLES <= 2000,  # CI: the same examples every run
        suppress_health_check=[HealthCheck.too_slow],
    )
    @given(mutation=mutations())
    def run(mutation: tuple[str, Any]) -> None:
        kind, data = mutation
        folder = tmp_path_factory.mktemp("fuzz")
        outcomes[kind, _resume_crafted(base, folder, capsys, kind, data)] += 1

    run()
    # A floor on what was exercised, about a third of each share measured with the CI's
    # 2,000 derandomised examples (the examples follow the base checkpoint's bytes, so the
    # counts move when its layout does; the floors take the lower of two layouts'). Refused
    # (measured): flip 657, parameter 310, forge 282, meta 232, replace 146, truncate 131,
    # noise 118, drop 24. Mutated and still resumed (flip 30, meta 29, drop 26, forge 11,
    # parameter 2, replace 1: a bit or an entry the resume does not read, a member it can
    # do without): 99. The untouched control: 1.
    total = sum(outcomes.values())
    refused = {
        "flip": 0.11,  # measured 657/2000 = 0.33 (716 with the layout of 6cb09fb)
        "parameter": 0.046,  # measured 0.155 (276)
        "forge": 0.043,  # measured 0.141 (260)
        "meta": 0.039,  # measured 0.116 (232)
        "replace": 0.022,  # measured 0.073 (135)
        "truncate": 0.022,  # measured 0.066 (130)
        "noise": 0.018,  # measured 0.059 (109)
        "drop": 0.004,  # measured 0.012 (24)
    }
    for kind, share in refused.items():
        assert outcomes[kind, "refused"] >= share * total, (kind, dict(outcomes))
    resumed = sum(n for (kind, how), n in outcomes.items() if how == "resumed" and kind != "none")
    assert resumed >= 0.016 * total, dict(outcomes)  # measured 99/2000 = 0.05 (117)
    assert outcomes["none", "resumed"] >= 1, dict(outcomes)  # measured 1
