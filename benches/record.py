"""Writes ``docs/results.md``, the record of the stored runs, from ``benches/results/``.

    python benches/record.py            # writes docs/results.md
    python benches/record.py --check    # exits 1 when docs/results.md is not what it would write

Every number of the record is read here from a stored file under ``benches/results/``: a run
folder's ``summary.json`` (its parameters and results), its ``provenance.json`` (command,
commit, CPU and date, written by ``python benches/machine.py FOLDER -- COMMAND``), the small
tables beside them (``wave_family.csv``, ``speed/speed.csv``, ``harness.csv``,
``scaling.json``, ``stress_runs.json``, ``dispersion/table.txt``) and ``noted.json`` (the
commit and machine of older runs, written down by hand when they ran: those runs predate
``provenance.json``). Where none of them holds a commit or a machine the record says
"not recorded".

Which runs are current is this file's choice: :data:`CASES` names each case, its folders and
what they stand for. A stored run that no case names is not in the record; the runs that
the current ones replaced are in the history of ``docs/results.md``. ``tests/test_record.py``
runs ``--check``, so the committed record cannot drift from the stored files or from here.
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
import sys
from pathlib import Path
from typing import Any, Callable, NamedTuple

BENCHES = Path(__file__).resolve().parent
ROOT = BENCHES.parent
RESULTS = BENCHES / "results"
RECORD = ROOT / "docs" / "results.md"
NOT_RECORDED = "not recorded"

Summary = dict[str, Any]


class Run(NamedTuple):
    """One stored run of a case: its folder under ``benches/results/`` and its label."""

    folder: str
    label: str


class Case(NamedTuple):
    """One table of the record: a title, what it measures and answers, its runs, and
    the function that writes its table."""

    anchor: str
    title: str
    about: str
    runs: tuple[Run, ...]
    table: Callable[[Case], list[str]]


# ----------------------------------------------------------------------------------------
# Reading the stored files


def summary(folder: str) -> Summary:
    """``benches/results/FOLDER/summary.json``."""
    return json.loads((RESULTS / folder / "summary.json").read_text())


def noted() -> dict[str, dict[str, str]]:
    """``benches/results/noted.json``: commit and machine of runs older than
    ``provenance.json``, as noted by hand when they ran (its ``about`` says so)."""
    data = json.loads((RESULTS / "noted.json").read_text())
    return {k: v for k, v in data.items() if k != "about"}


def provenance(folder: str) -> dict[str, str]:
    """Command, commit and machine of a run: its ``provenance.json``, else its entry in
    ``noted.json`` (marked *noted*), else nothing."""
    path = RESULTS / folder / "provenance.json"
    if path.exists():
        p = json.loads(path.read_text())
        machine = f"{p['cpu']}, {p['cores']} cores" if p.get("cpu") else ""
        if machine and p.get("load_average"):
            before, after = p["load_average"]
            machine += f", load {before:g} → {after:g}"
        return {
            "command": p.get("command", ""),
            "commit": p.get("commit", ""),
            "machine": machine,
            "date": p.get("date", ""),
            "how": "recorded",
        }
    row = wave_family_rows().get(folder)
    if row:
        return {"commit": row["commit"], "date": row["date"], "how": "recorded"}
    entry = noted().get(folder)
    if entry:
        return {**entry, "how": "noted"}
    return {}


def wave_family_rows() -> dict[str, dict[str, str]]:
    """The rows of ``wave_family/wave_family.csv`` by folder (they hold commit and date)."""
    rows = read_csv(RESULTS / "wave_family" / "wave_family.csv")
    return {r["folder"].removeprefix("benches/results/"): r for r in rows}


def commit_of(folder: str) -> str:
    p = provenance(folder)
    if not p.get("commit"):
        return NOT_RECORDED
    mark = " (noted)" if p["how"] == "noted" else ""
    return f"`{p['commit']}`{mark}"


def machine_of(folder: str) -> str:
    p = provenance(folder)
    if not p.get("machine"):
        return NOT_RECORDED
    mark = " (noted)" if p["how"] == "noted" else ""
    return f"{p['machine']}{mark}"


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


# ----------------------------------------------------------------------------------------
# Numbers as text


def num(x: float | None, digits: int = 3) -> str:
    """``digits`` significant digits, plain or in e-notation (``2.9e-5``); ``—`` for none."""
    if x is None:
        return "—"
    x = float(x)
    if x == 0:
        return "0"
    if 1e-3 <= abs(x) < 1e5:
        text = f"{x:.{digits}g}"
        return text if "e" not in text else f"{x:.0f}"
    mant, exp = f"{x:.{digits - 1}e}".split("e")
    return f"{mant}e{int(exp)}"


def sci(x: float | None, digits: int = 2) -> str:
    """Always e-notation: ``2.9e-5``."""
    if x is None:
        return "—"
    mant, exp = f"{float(x):.{digits - 1}e}".split("e")
    return mant if int(exp) == 0 else f"{mant}e{int(exp)}"


def seconds(x: float | None) -> str:
    if x is None:
        return "—"
    return f"{x:,.0f}" if x >= 10 else f"{x:.2g}"


def integer(x: float | None) -> str:
    return "—" if x is None else f"{int(x):,}"


def spread(values: list[float], fmt: Callable[[float], str] = num) -> str:
    """Median and range of the realisations of one set-up."""
    vals = [v for v in values if v is not None]
    if not vals:
        return "—"
    if len(vals) == 1:
        return fmt(vals[0])
    return f"{fmt(statistics.median(vals))} ({fmt(min(vals))}–{fmt(max(vals))})"


def table(header: list[str], rows: list[list[str]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return out


# ----------------------------------------------------------------------------------------
# The standing wave's runs

MATERIALS = {
    "neo_hookean": "neo-Hookean",
    "incompressible_neo_hookean": "incompressible neo-Hookean",
    "stvk": "St Venant–Kirchhoff",
}
KERNELS = {"wendland_c2": "Wendland C2", "wendland_c4": "Wendland C4", "quintic": "quintic spline"}
PRECISION = {
    "double": "f64 factor and solves",
    "single": "f64 factor, f32 solves",
    "single-factor": "f32 factor",
}

# Flags a command spells out, in this order, from the stored parameters; ``None``: always
# (when recorded), else left out at that value (the value the command line takes whatever
# the preset).
FLAGS: tuple[tuple[str, Any], ...] = (
    ("preset", None),
    ("dx", None),
    ("amplitude", 0.1),
    ("depth", 1.0),
    ("wavelength", 2.0),
    ("free_surface", "reference"),
    ("kernel", "wendland_c2"),
    ("support", None),
    ("lattice", None),
    ("relax_time", 2.0),
    ("relaxed_from", None),
    ("core_radius", None),
    ("core_pressure", None),
    ("core_shape", "cusp"),
    ("linear_solver", "cholesky"),
    ("ordering", "nested-dissection"),
    ("integrator", "rattle"),
    ("tolerance", None),
    ("symbolic_reuse", 1),
    ("solve_precision", None),
    ("refactor_newton", 0),
    ("projection", "every-step"),
    ("skin", None),
    ("walls", "planar"),
    ("dt", 0.001),
    ("t_end", 5.0),
    ("threads", None),
    ("checkpoint_every", 0),
)
ELIDED = ", ".join(
    f"`--{k.replace('_', '-')} {v:g}`" if isinstance(v, float) else f"`--{k.replace('_', '-')} {v}`"
    for k, v in FLAGS
    if v is not None
)


def parameters(s: Summary) -> dict[str, Any]:
    """The run's parameters; folders written before the options were gathered name the
    linear solver ``solver``."""
    p = dict(s.get("parameters", {}))
    if "solver" in p and "linear_solver" not in p:
        p["linear_solver"] = p.pop("solver")
    if "lattice" not in p and s.get("scene", "standing-wave") == "standing-wave":
        p["lattice"] = "square"  # folders from before the relaxed start had only the lattice
    return p


def value(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def flag_value(v: Any) -> str:
    """A value as a command takes it: a float to the last digit (``0.008333333333333333``)."""
    if isinstance(v, float):
        return f"{v:g}" if float(f"{v:g}") == v else repr(v)
    return str(v)


def command(folder: str, scene: str = "standing-wave") -> str:
    """The run's command: its ``provenance.json``'s, else built from its stored parameters
    (the flags of :data:`FLAGS`; ``--out`` the folder it is stored in)."""
    p = provenance(folder)
    if p.get("command"):
        return p["command"]
    params = parameters(summary(folder))
    words = [f"hpm-rs run {scene}"]
    for key, default in FLAGS:
        if key not in params or params[key] is None:
            continue
        v = params[key]
        if key == "relax_time" and params.get("lattice") != "relaxed":
            continue
        if default is not None and v == default:
            continue
        words.append(f"--{key.replace('_', '-')} {flag_value(v)}")
    words.append(f"--out benches/results/{folder}")
    return " ".join(words)


def not_recorded_options(p: dict[str, Any]) -> list[str]:
    return [k.replace("_", " ") for k in ("solve_precision", "skin") if k not in p]


def setup(p: dict[str, Any]) -> str:
    """The set-up of a standing-wave run in words, from its parameters."""
    parts = [f"dx {value(p['dx'])}"]
    if p.get("preset"):
        parts.append(f"`{p['preset']}` preset")
    if (p.get("amplitude"), p.get("depth"), p.get("wavelength")) != (0.1, 1.0, 2.0):
        parts.append(
            f"A {value(p['amplitude'])} m, h {value(p['depth'])} m, λ {value(p['wavelength'])} m"
        )
    parts.append(f"{KERNELS.get(p['kernel'], p['kernel'])} support {value(p['support'])}")
    if p.get("lattice") == "relaxed":
        parts.append(f"relaxed start {value(p.get('relax_time', 2.0))} s")
    else:
        parts.append("square lattice")
    if p.get("core_radius") and p.get("core_pressure"):
        shape = " smooth" if p.get("core_shape") == "smooth" else ""
        parts.append(f"core{shape} {value(p['core_radius'])} dx at {value(p['core_pressure'])} Pa")
    else:
        parts.append("no core")
    if p.get("free_surface", "reference") != "reference":
        parts.append(p["free_surface"])
    if p.get("integrator", "rattle") != "rattle":
        parts.append(p["integrator"])
    if p.get("linear_solver", "cholesky") != "cholesky":
        parts.append(f"solver {p['linear_solver']}")
    parts.append(f"τ {value(p['tolerance'])}")
    if "solve_precision" in p:
        parts.append(PRECISION[p["solve_precision"]])
    if p.get("refactor_newton"):
        parts.append(f"refactor after {p['refactor_newton']} Newton iterations")
    if "skin" in p:
        parts.append(f"skin {value(p['skin'])}")
    parts.append(f"dt {value(p['dt'])}")
    parts.append(f"{value(p['t_end'])} s")
    parts.append(f"{p['threads']} threads" if p.get("threads") else "all threads")
    missing = not_recorded_options(p)
    if missing:
        parts.append(f"{' and '.join(missing)} {NOT_RECORDED}")
    return ", ".join(parts)


BEFORE = {
    "core_radius": 0.0,
    "core_pressure": 0.0,
    "core_shape": "cusp",
    "relax_time": 2.0,
    "refactor_newton": 0,
}
"""The value an option had in runs stored before it was recorded (it did not exist yet)."""


def differs(p: dict[str, Any], base: dict[str, Any]) -> str:
    """The set-up keys in which ``p`` differs from ``base``, in words; an option one of
    them does not record counts at its value from before it existed (:data:`BEFORE`), or,
    for the factor's precision and the skin, as not recorded."""
    keys = (
        "dx",
        "amplitude",
        "depth",
        "kernel",
        "support",
        "lattice",
        "relax_time",
        "relaxed_from",
        "core_radius",
        "core_pressure",
        "core_shape",
        "tolerance",
        "solve_precision",
        "refactor_newton",
        "skin",
        "dt",
        "t_end",
        "threads",
    )
    out = []
    for k in keys:
        v, b = p.get(k, BEFORE.get(k)), base.get(k, BEFORE.get(k))
        if v is None or b is None or v == b:
            continue
        if k == "relax_time" and p.get("lattice") != "relaxed":
            continue
        if k == "solve_precision":
            out.append(PRECISION[v])
        elif k == "kernel":
            out.append(KERNELS.get(v, v))
        elif k == "lattice":
            out.append("square lattice" if v != "relaxed" else "relaxed start")
        elif k == "relaxed_from":
            out.append(f"relaxed start read from `{v}`")
        else:
            out.append(f"{k.replace('_', ' ')} {value(v)}")
    missing = [k for k in not_recorded_options(p) if k not in not_recorded_options(base)]
    if missing:
        out.append(f"{' and '.join(missing)} {NOT_RECORDED}")
    return ", ".join(out) or "—"


def rms(s: Summary, window: str) -> tuple[float | None, str]:
    """RMS(η_centre − η_truth)/A over ``window`` ("0-3.4s", "0-5s"): the fully nonlinear
    solution where one is tabulated, else second-order theory (marked ²); and the window's
    end where the run stopped short of it."""
    w = s.get("rms_error_over_amplitude", {}).get(window)
    if not isinstance(w, dict):
        return None, ""
    t_max = w.get("t_max")
    nominal = 3.4 if window == "0-3.4s" else 5.0
    if window == "0-5s" and t_max is not None and t_max <= 3.4 + 1e-9:
        return None, ""  # the run ended at 3.4 s: the second window is the first
    note = f" (to {value(round(t_max, 3))} s)" if t_max is not None and t_max < nominal else ""
    if w.get("nonlinear") is not None:
        return w["nonlinear"], note
    if w.get("second_order") is not None:
        return w["second_order"], "²" + note
    return None, ""


def rms_text(s: Summary, window: str) -> str:
    x, note = rms(s, window)
    return "—" if x is None else num(x) + note


def reached(s: Summary) -> str:
    t = s.get("t_reached")
    p = s.get("parameters", {})
    if s.get("error"):
        err = s["error"].split(":")[0]
        return f"{value(round(t, 3))} s ({err})"
    if t is not None and p.get("t_end") is not None and t < p["t_end"] - 1e-9:
        return f"{value(round(t, 3))} s"
    return f"{value(round(t, 3))} s"


def per_step(s: Summary) -> str:
    """Seconds per step of the stepping (the last segment where the run was resumed)."""
    steps = s.get("steps") or 0
    done = steps - (s.get("resumed_from_step") or 0)
    if not done or s.get("wall_time_s") is None:
        return "—"
    text = f"{s['wall_time_s'] / done:.3g}"
    if s.get("resumed_from_step"):
        text += f" (last {done:,} steps)"
    return text


def wave_metrics(s: Summary) -> list[str]:
    return [
        rms_text(s, "0-3.4s"),
        rms_text(s, "0-5s"),
        sci(s.get("energy_error_max")),
        f"{num(s.get('newton_iterations_mean'), 2)} / {s.get('newton_iterations_max', '—')}",
        reached(s),
    ]


WAVE_HEADER = ["RMS/A 0–3.4 s", "RMS/A 0–5 s", "energy", "Newton mean / max", "reached"]


def runs_table(case: Case, base: str | None = None, extra: list[str] | None = None) -> list[str]:
    """One row per run: label, set-up differences from ``base`` (else the first run),
    results, seconds per step, commit, machine; then the commands."""
    base_p = parameters(summary(base or case.runs[0].folder))
    rows = []
    for run in case.runs:
        s = summary(run.folder)
        p = parameters(s)
        rows.append(
            [run.label, differs(p, base_p)]
            + wave_metrics(s)
            + [per_step(s), commit_of(run.folder), machine_of(run.folder)]
        )
    out = table(["run", "differs by"] + WAVE_HEADER + ["s per step", "commit", "machine"], rows)
    return out + (extra or []) + commands(case)


def commands(case: Case, scene: str = "standing-wave") -> list[str]:
    out = ["", "Commands:", ""]
    for run in case.runs:
        out.append(f"- {run.label}: `{command(run.folder, scene)}`")
    return out


def realisations(case: Case) -> list[str]:
    """The runs of one set-up whose differences only reshuffle the rounding (a chaotic
    system: each is another realisation): their table, and median and range."""
    out = runs_table(case)
    sums = [summary(r.folder) for r in case.runs]
    out[len(case.runs) + 2 : len(case.runs) + 2] = [
        "| **median (range)** | "
        f"{len(sums)} realisations | "
        + " | ".join(
            [
                spread([rms(s, "0-3.4s")[0] for s in sums]),
                spread([rms(s, "0-5s")[0] for s in sums]),
                spread([s.get("energy_error_max") for s in sums], sci),
                spread([s.get("newton_iterations_mean") for s in sums], lambda x: num(x, 2)),
                "",
                "",
                "",
                "",
            ]
        )
        + " |"
    ]
    return out


# ----------------------------------------------------------------------------------------
# The tables


def main_job(case: Case) -> list[str]:
    folder = case.runs[0].folder
    s = summary(folder)
    p = parameters(s)
    info = s.get("info", {})
    timers = s.get("timers", {})
    steps = s["steps"]
    rows = [
        ["set-up", setup(p)],
        ["particles", integer(s.get("fluid_particles"))],
        ["steps, reached", f"{steps:,}, {reached(s)}"],
    ]
    for window in ("0-3.4s", "0-5s"):
        w = s["rms_error_over_amplitude"][window]
        rows.append(
            [
                f"RMS(η_centre − η_truth)/A, {window[:-1].replace('-', '–')} s",
                (
                    f"**{num(w['nonlinear'])}** against the nonlinear solution "
                    f"({num(w['second_order'])} second order, {num(w['linear'])} linear)"
                ),
            ]
        )
    rows += [
        ["max abs(E(t) − E(0)) / wave energy", f"**{sci(s['energy_error_max'])}**"],
        ["max Σ abs(λ_i g_i) / wave energy", sci(s.get("constraint_energy_max"))],
        ["max abs(x-momentum)", f"{sci(s['momentum_x_max'])} kg m/s"],
        ["max over steps of max abs(g_i)/V_i", sci(s["residual_max_max"])],
        [
            "Newton iterations per step",
            f"mean {num(s['newton_iterations_mean'], 2)}, max {s['newton_iterations_max']}",
        ],
        [
            "factorisations",
            (
                f"{integer(info.get('factorizations'))}, of which "
                f"{integer(info.get('single_factorizations'))} in single precision; "
                f"{integer(info.get('single_factor_fallbacks'))} pivot fallbacks, "
                f"{integer(info.get('double_factor_retries'))} retried steps"
            ),
        ],
        ["set-up (relaxation)", f"{seconds(s.get('setup_time_s'))} s"],
        [
            "stepping",
            f"{seconds(s['wall_time_s'])} s, {per_step(s)} s per step; of it "
            + ", ".join(
                f"{k.replace('_', ' ')} {seconds(timers[k])} s"
                for k in sorted(
                    (k for k in timers if k not in ("total", "diagnostics")),
                    key=lambda k: -timers[k],
                )
            ),
        ],
        ["commit", commit_of(folder)],
        ["machine", machine_of(folder)],
    ]
    note = noted().get(folder, {}).get("note")
    out = table(["quantity", "value"], rows)
    if note:
        out += ["", f"Noted when it ran: {note}"]
    return out + commands(case)


def wave_family(case: Case) -> list[str]:
    rows_csv = {r["folder"]: r for r in read_csv(RESULTS / "wave_family" / "wave_family.csv")}
    rows = []
    for run in case.runs:
        s = summary(run.folder)
        p = parameters(s)
        r = rows_csv[f"benches/results/{run.folder}"]
        truth = "nonlinear" if r["rms_nonlinear"] else "second order"
        rms_value = float(r["rms_nonlinear"] or r["rms_second_order"])
        rows.append(
            [
                value(p["dx"]),
                f"{value(p['depth'])}, {value(p['amplitude'])}",
                truth,
                num(rms_value),
                num(float(r["rms_linear"])),
                sci(float(r["energy_error_max"])),
                sci(float(r["constraint_energy_max"])),
                num(float(r["newton_iterations_mean"]), 2),
                seconds(float(r["setup_time_s"])),
                seconds(float(r["wall_time_s"])),
                f"`{r['commit']}`",
                r["date"],
            ]
        )
    header = [
        "dx",
        "h, A (m)",
        "truth",
        "RMS/A 0–3.4 s",
        "linear theory's RMS/A",
        "energy",
        "Σ abs(λg) / wave energy",
        "Newton mean",
        "set-up s",
        "stepping s",
        "commit",
        "date",
    ]
    setups = []
    for dx in sorted({parameters(summary(r.folder))["dx"] for r in case.runs}, reverse=True):
        p = next(
            parameters(summary(r.folder))
            for r in case.runs
            if parameters(summary(r.folder))["dx"] == dx and r.folder.endswith("h1-A0.1-defaults")
        )
        setups.append(f"dx {value(dx)}: {setup(p)}")
    return (
        table(header, rows)
        + [
            "",
            "Set-up of the rows, the scene's defaults at each spacing (`--amplitude` and "
            "`--depth` as in the row): " + "; ".join(setups) + f". Machine: {NOT_RECORDED} "
            "(`wave_family.csv` holds the commit and the date).",
        ]
        + commands(case)
    )


def dam_break(case: Case) -> list[str]:
    rows = []
    for run in case.runs:
        s = summary(run.folder)
        p = s["parameters"]
        fronts = s["front_vs_experiment"]
        narrow, wide = fronts["a=1.125in"], fronts["a=2.25in"]
        core = (
            f"core {value(p['core_radius'])} dx at {num(p['core_pressure'])} Pa"
            if p.get("core_radius")
            else "no core"
        )
        rows.append(
            [
                run.label,
                f"support {value(p['support'])}, {core}, τ {value(p['tolerance'])}",
                reached(s),
                f"{narrow['points']} / {wide['points']}",
                f"{num(narrow['rms_dZ'])} / {num(wide['rms_dZ'])}",
                ", ".join(num(x) for x in narrow["dZ"]),
                seconds(s["wall_time_s"]),
                commit_of(run.folder),
                machine_of(run.folder),
            ]
        )
    header = [
        "run",
        "set-up",
        "reached",
        "points",
        "RMS dZ, a = 1.125 in / 2.25 in",
        "dZ per point, a = 1.125 in",
        "wall s",
        "commit",
        "machine",
    ]
    p = summary(case.runs[0].folder)["parameters"]
    return (
        table(header, rows)
        + [
            "",
            (
                f"Both: a = {value(p['a'])} m, dx {value(p['dx'])}, dt {value(p['dt'])}, to "
                f"{value(p['t_end'])} s, {p['free_surface']} surface, "
                f"{PRECISION[p['solve_precision']]}, skin {value(p['skin'])}, "
                f"{p['threads']} thread. dZ is the front's Z = x/a against the experiment's at the "
                "same T = t·√(2g/a) (`front_vs_experiment` of the summary)."
            ),
        ]
        + commands(case, "dam-break")
    )


def solids(case: Case) -> list[str]:
    rows = []
    for run in case.runs:
        s = summary(run.folder)
        scene = s["scene"]
        if scene == "oscillating-plate":
            result = (
                f"period {num(s['period_measured'], 4)} s against thin-plate theory "
                f"{num(s['period_theory'], 4)} s (ratio {num(s['period_ratio'], 4)})"
            )
        elif scene == "colliding-rings":
            result = (
                f"restitution {num(s['restitution'])}, closest approach "
                f"{num(s['min_distance_over_dx'])} dx"
            )
        elif scene == "spinning-plate":
            result = (
                f"angular momentum drift {sci(s['angular_momentum_drift_rel'])} of its "
                f"initial value, momentum {sci(s['momentum_drift_abs'])}"
            )
        else:
            result = (
                f"width {num(s['width_initial'])} → {num(s['width_min'])}–"
                f"{num(s['width_max'])} m, min J {num(s['min_jacobian'], 12)}, "
                f"constraint residual {sci(s['residual_max'])}"
            )
        rows.append(
            [
                f"`{scene}`",
                (
                    f"{MATERIALS.get(s['material'], s['material'])}, dx {num(s['spacing'])}, "
                    f"{integer(s['n_particles'])} particles, {integer(s['steps'])} steps "
                    f"of {sci(s['dt'], 3)} s"
                ),
                result,
                sci(s["energy_error_max_rel"]),
                seconds(s["wall_time_s"]),
                commit_of(run.folder),
                machine_of(run.folder),
            ]
        )
    header = ["scene", "set-up (defaults)", "result", "energy error", "wall s", "commit", "machine"]
    return table(header, rows) + commands(case, "SCENE")


def peer(case: Case) -> list[str]:
    rows = []
    for run in case.runs:
        s = summary(run.folder)
        if s.get("code"):
            r = s["rms_error_over_amplitude"]
            rows.append(
                [
                    run.label,
                    integer(s["particles"]),
                    seconds(s["setup_time_s"] + s["wall_time_s"]),
                    num(r.get("0-3.4s")),
                    num(r.get("0-5s")),
                    num(s["energy_error_over_wave_energy"]["max_abs"], 2),
                    f"`{s['code']}` {s['version']}",
                    s["machine"]["processor"],
                ]
            )
        else:
            rows.append(
                [
                    run.label,
                    integer(s["fluid_particles"]),
                    seconds((s.get("setup_time_s") or 0.0) + s["wall_time_s"]),
                    rms_text(s, "0-3.4s"),
                    rms_text(s, "0-5s"),
                    sci(s["energy_error_max"]),
                    commit_of(run.folder),
                    machine_of(run.folder),
                ]
            )
    header = [
        "run",
        "particles",
        "total s",
        "RMS/A 0–3.4 s",
        "RMS/A 0–5 s",
        "max abs ΔE / wave energy",
        "code / commit",
        "machine",
    ]
    lines = [
        "",
        (
            "Every run on one thread (`OMP_NUM_THREADS=1` for DFSPH, `--threads 1` for hpm_rs); "
            "*total* includes set-up (the accurate preset's relaxation). The DFSPH runs: "
            "`benches/peer/splishsplash_standing_wave.py --dx DX --t-end 5 --method dfsph "
            "--max-dt 0.001` (their `scene.json` beside the summary holds the scene; "
            "`benches/peer/README.md` the set-up); `python3 benches/peer/compare.py FOLDER …` "
            "prints the same rows. The hpm_rs runs:"
        ),
    ]
    hpm = [r for r in case.runs if not summary(r.folder).get("code")]
    lines += ["", *[f"- {r.label}: `{command(r.folder)}`" for r in hpm]]
    return table(header, rows) + lines


def speed(case: Case) -> list[str]:
    rows = read_csv(RESULTS / "speed" / "speed.csv")
    phases = [
        "factorization",
        "solves",
        "newton_density",
        "assembly",
        "symbolic_analysis",
        "neighbor_search",
        "geometry",
        "kicks",
    ]
    out_rows = []
    for r in rows:
        out_rows.append(
            [
                f"{r['preset']}, {r['tolerance']}, {r['threads']}",
                r["ms_per_step"],
                *[r[k] for k in phases],
                r["newton_per_step"],
                r["solves_per_step"],
                r["rebuilds"],
                f"`{r['commit']}`",
                f"{r['cpu']}, {r['cores']} cores",
                r["date"],
            ]
        )
    header = [
        "preset, τ, threads",
        "ms per step",
        "factorisation",
        "solves",
        "Newton densities",
        "assembly",
        "symbolic analyses",
        "neighbour search",
        "geometry",
        "kicks",
        "Newton per step",
        "solves per step",
        "list rebuilds",
        "commit",
        "machine",
        "date",
    ]
    first = rows[0]
    return table(header, out_rows) + [
        "",
        (
            f"Each row: `python benches/speed/speed.py --preset P --tolerance τ --threads T` "
            f"(dx {first['dx']}, {int(first['particles']):,} particles, {first['steps']} steps from "
            f"the square lattice in calls of 10, skin {first['skin']}); phases in ms per step "
            "from the core's timers, in the order of the rows of `benches/results/speed/speed.csv`."
        ),
    ]


def scaling(case: Case) -> list[str]:
    data = json.loads((RESULTS / "scaling" / "scaling.json").read_text())
    rows = []
    for r in data["rows"]:
        ph = r["phases_per_step"]
        rows.append(
            [
                value(r["dx"]),
                integer(r["particles"]),
                value(r["dt"]),
                num(r["seconds_per_step"]),
                num(ph["factorization"]),
                num(ph["solves"]),
                num(r["newton_per_step"], 2),
            ]
        )
    header = ["dx", "particles", "dt", "s per step", "factorisation s", "solves s", "Newton"]
    one = data["threads"]["one"]
    two = data["threads"].get("two", {})
    lines = [
        "",
        f"Cost per step ∝ N^{num(data['exponent_cost_per_step'], 3)} "
        f"(per Newton iteration N^{num(data['exponent_cost_per_newton_iteration'], 3)}). "
        f"At dx {value(one['dx'])}: {num(one['seconds_per_step'])} s per step on one thread"
        + (
            f", {num(two['seconds_per_step'])} s on two "
            f"({num(one['seconds_per_step'] / two['seconds_per_step'])} times)"
            if two
            else ""
        )
        + f". Machine: {data['machine']}; commit: {NOT_RECORDED}. "
        "`python benches/speed/scaling.py` (the paper's set-up, dt = 0.1 dx, whole "
        "neighbour-list rebuild cycles after warm-up steps; two threads).",
    ]
    return table(header, rows) + lines


def stress(case: Case) -> list[str]:
    data = json.loads((RESULTS / "stress" / "stress_runs.json").read_text())
    w, b = data["wave-50s"], data["breaking-wave"]
    rows = [
        [
            "standing wave, 50 s, dx 0.04",
            (
                f"{integer(w['steps'])} steps; energy slope {sci(w['slope_per_s'])} of the wave "
                f"energy per s against a spread of {sci(w['spread'])} (drift within the spread: "
                f"{'yes' if w['drift_within_spread'] else 'no'}); max energy error "
                f"{sci(w['energy_error_max'])}; residual {sci(w['residual_max'])}; Newton mean "
                f"{num(w['newton_iterations_mean'], 3)}, max {w['newton_iterations_max']}"
            ),
            seconds(w["wall_time_s"]),
        ],
        [
            f"breaking wave, A = {value(b['amplitude'])} h, unilateral",
            (
                f"reached {value(b['t_reached'])} s, finite: {'yes' if b['finite'] else 'no'}; lowest "
                f"particle {num(b['lowest_particle_above_wall'])} m above the wall; Newton max "
                f"{b['newton_iterations_max']}"
            ),
            seconds(b["wall_time_s"]),
        ],
    ]
    for r in data["reversibility"]:
        rows.append(
            [
                f"{r['steps']} steps forward and back, τ {value(r['tolerance'])}",
                (
                    f"returns to {sci(r['reversibility_error'])} spacings (moved "
                    f"{num(r['moved_spacings'])} spacings)"
                ),
                seconds(r["wall_time_s"]),
            ]
        )
    return table(["run", "result", "wall s"], rows) + [
        "",
        (
            f"`python benches/stability/stress_runs.py`; machine: {data['machine']}; commit: "
            f"{NOT_RECORDED}. The runs and their reading: `docs/robustness.md`."
        ),
    ]


def harness(case: Case) -> list[str]:
    rows = read_csv(RESULTS / "harness" / "harness.csv")
    machine = json.loads((RESULTS / "harness" / "machine.json").read_text())

    def f(text: str) -> float | None:
        return float(text) if text else None

    out = []
    for r in sorted(rows, key=lambda r: float(r["wall_time_s"])):
        if r["code"] == "hpm_rs":
            what = (
                f"dx {r['dx']}, dt {r['dt']}, {KERNELS.get(r['kernel'], r['kernel'])} "
                f"support {r['support']}, {r['solver']}, {r['free_surface']}, {r['integrator']}"
            )
        else:
            what = f"{r['code']}: `{r['id']}`"
        out.append(
            [
                what,
                seconds(f(r["wall_time_s"])),
                num(f(r["rms_0_3.4s"])),
                num(f(r["rms_0_5s"])),
                sci(f(r["energy_error_max"])),
                num(f(r["newton_mean"]), 3),
            ]
        )
    header = ["set-up", "wall s", "RMS/A 0–3.4 s", "RMS/A 0–5 s", "energy", "Newton mean"]
    return table(header, out) + [
        "",
        (
            "`python benches/accuracy/harness.py` (one factor at a time around dx 0.04, dt 2e-3, "
            "the paper's set-up otherwise, τ 1e-10, 5 s each; the SPlisHSPlasH rows are the "
            "runs under `benches/results/peer/`, on a machine shared with other jobs, "
            f"`benches/peer/README.md`). Machine: {machine['machine']}, {machine['date']}; "
            f"commit: {NOT_RECORDED}."
        ),
    ]


def dispersion(case: Case) -> list[str]:
    lines = (RESULTS / "dispersion" / "table.txt").read_text().splitlines()
    title = lines[0]
    rows = []
    for line in lines[2:]:
        words = line.split()
        if len(words) < 8:
            continue
        dx, support, relax, kernel, omega, error, amp, noise = words[:8]
        rows.append(
            [
                value(float(dx)),
                support,
                relax,
                KERNELS.get(kernel, kernel),
                omega,
                error,
                amp,
                noise,
            ]
        )
    header = ["dx", "support", "relax s", "kernel", "ω rad/s", "against theory", "a/A", "rms/A"]
    return table(header, rows) + [
        "",
        (
            f"The wave: {title}. Commits and machine: as noted in "
            "`benches/results/dispersion/README.md`, which also gives the command."
        ),
    ]


# ----------------------------------------------------------------------------------------
# The cases: which stored runs are current, and what each stands for.

CASES: tuple[Case, ...] = (
    Case(
        "main-job",
        "The main job: the standing wave at its defaults, dx 0.01",
        "The paper's standing wave (depth 1 m, wavelength 2 m, A = 0.1 m, 5 s) with every "
        "flag at its default (the accurate preset). Its relaxed start is the one shipped with "
        "the package (`python benches/relaxed_data.py --from-run "
        "benches/results/standing-wave-dx0.01-default`).",
        (Run("standing-wave-dx0.01-default", "the defaults"),),
        main_job,
    ),
    Case(
        "accurate-realisations",
        "The accurate preset at dx 0.01: three realisations",
        "The particle system is chaotic: a change that only reshuffles the rounding (the "
        "Newton tolerance, the precision of the factor) gives another realisation of the same "
        "set-up. These three are the accurate preset at the paper's spacing and step.",
        (
            Run("standing-wave-dx0.01-default", "the defaults"),
            Run("standing-wave-dx0.01-accurate-single-factor", "τ 1e-10, f32 factor"),
            Run("standing-wave-dx0.01-support4-relaxed-core", "τ 1e-10, before the preset"),
        ),
        realisations,
    ),
    Case(
        "paper-preset",
        "The paper's set-up (`--preset paper`), dx 0.01",
        "Support 2.5 dx, the square lattice, no core: the source paper's set-up. Two "
        "realisations (the factor's precision and the build differ).",
        (
            Run("standing-wave-dx0.01-single-factor", "f32 factor, skin 0.15"),
            Run("standing-wave-dx0.01", "older build"),
        ),
        realisations,
    ),
    Case(
        "accurate-variants",
        "Variants of the accurate preset on the paper's wave",
        "What else was run on the paper's wave beside the preset, and why the preset is what "
        "it is: the smooth core (no energy jumps, a less exact wave), dt 2e-3 (cheaper, energy "
        "jumps with the cone), support 3.75 and the quintic spline (the short harmonic's "
        "frequency closer, the full wave worse), dx 1/120 (every figure within reach, at "
        "three times the cost), the relaxed start at support 2.5 (worse than the lattice), "
        "and the lagged factor (`--refactor-newton 6`, stopped: a tie in cost). Differences "
        "are against the first row (the τ 1e-10 realisation above).",
        (
            Run("standing-wave-dx0.01-accurate-single-factor", "the preset, τ 1e-10"),
            Run("standing-wave-dx0.01-accurate-smooth", "smooth core"),
            Run("standing-wave-dx0.01-accurate-dt2e-3", "dt 2e-3"),
            Run("standing-wave-dx0.01-accurate-dt2e-3-smooth", "dt 2e-3, smooth core"),
            Run("standing-wave-dx0.01-support3.75-relaxed-core", "support 3.75"),
            Run("standing-wave-dx0.01-quintic3-relaxed-core", "quintic spline, support 3"),
            Run("standing-wave-dx0.00833-support4-relaxed-core", "dx 1/120"),
            Run("standing-wave-dx0.01-accurate-single-factor-refactor6", "lagged factor"),
            Run("standing-wave-dx0.01-relaxed", "paper's support, relaxed start"),
        ),
        runs_table,
    ),
    Case(
        "wave-family",
        "A family of waves, dx 0.04 and 0.02",
        "The scene's defaults on every wave with a tabulated fully nonlinear solution, and a "
        "small one (A = 0.01 m) where second-order theory is the truth; to 3.4 s. Each row "
        "is one realisation (the next table gives the spread).",
        tuple(
            Run(f"wave_family/dx{dx}-h{h}-A{a}-defaults", f"dx {dx}, h {h}, A {a}")
            for dx in ("0.04", "0.02")
            for h, a in (("1", "0.1"), ("1", "0.025"), ("0.75", "0.075"), ("1", "0.01"))
        ),
        wave_family,
    ),
    Case(
        "dx002-realisations",
        "Realisations of the accurate set-up at dx 0.02, A = 0.1 m",
        "The paper's wave at dx 0.02 with support 4, a relaxed start and the core: the "
        "relaxation time, the tolerance, the factor's precision and the skin change the "
        "rounding of every step, so each row is another realisation of one set-up.",
        (
            Run("wave_family/dx0.02-h1-A0.1-defaults", "the defaults"),
            Run("relax_time/A1rt6_02", "relaxation 6 s"),
            Run("standing-wave-dx0.02-accurate-single-factor", "τ 1e-10, f32 factor"),
            Run("standing-wave-dx0.02-accurate-single", "τ 1e-10, f64 factor"),
            Run("standing-wave-dx0.02-support4.0-relaxed-core-rx1.5", "relaxation 1.5 s"),
            Run("standing-wave-dx0.02-support4.0-relaxed-core", "before the preset"),
            Run("standing-wave-dx0.02-support4.0-relaxed-core-rx2.5", "relaxation 2.5 s"),
        ),
        realisations,
    ),
    Case(
        "relaxation-time",
        "Relaxation time, support and core at dx 0.04",
        "Is the relaxation a lever? The accurate preset at dx 0.04 to 3.4 s with the "
        "relaxation time, the support or the core changed; the A = 0.01 m wave (second-order "
        "truth, ²) and the paper's A = 0.1 m. Differences are against the first row.",
        (
            Run("relax_time/base04", "A 0.01, relaxation 2 s"),
            Run("relax_time/rt2.2_04", "relaxation 2.2 s"),
            Run("relax_time/rt4_04", "relaxation 4 s"),
            Run("relax_time/rt6_04", "relaxation 6 s"),
            Run("relax_time/rt6.5_04", "relaxation 6.5 s"),
            Run("relax_time/rt10_04", "relaxation 10 s"),
            Run("relax_time/s3.5_04", "support 3.5"),
            Run("relax_time/s5_04", "support 5"),
            Run("relax_time/nocore_04", "no core"),
            Run("relax_time/A1rt2_04", "A 0.1, relaxation 2 s"),
            Run("relax_time/A1rt6_04", "A 0.1, relaxation 6 s"),
        ),
        runs_table,
    ),
    Case(
        "core",
        "The core repulsion at dx 0.04",
        "Support 4 from the square lattice and from a relaxed start, with the core "
        "repulsion off, at 1,000 and at 3,000 Pa, and with a wider core (0.7 dx); support 5 "
        "with the core. Differences are against the first row; the study's notes are in "
        "`benches/results/core-study/README.md`.",
        (
            Run("core-study/dx0.04-s4-sq", "square, no core"),
            Run("core-study/dx0.04-s4-sq-c1000", "square, 1,000 Pa"),
            Run("core-study/dx0.04-s4-sq-c3000", "square, 3,000 Pa"),
            Run("core-study/dx0.04-s4-rx", "relaxed, no core"),
            Run("core-study/dx0.04-s4-rx-c1000", "relaxed, 1,000 Pa"),
            Run("core-study/dx0.04-s4-rx-c3000", "relaxed, 3,000 Pa"),
            Run("core-study/dx0.04-s4-rx-r0.7-c1000", "relaxed, 0.7 dx at 1,000 Pa"),
            Run("core-study/dx0.04-s5-sq-c1000", "support 5, square, 1,000 Pa"),
        ),
        runs_table,
    ),
    Case(
        "support-dx002",
        "Support radius at dx 0.02, the square lattice",
        "The paper's set-up at dx 0.02 with wider supports, before the core repulsion "
        "existed; support 5 with the accurate preset for comparison. Differences are against "
        "the first row.",
        (
            Run("standing-wave-dx0.02", "support 2.5"),
            Run("standing-wave-dx0.02-support3.0", "support 3"),
            Run("standing-wave-dx0.02-support3.5", "support 3.5"),
            Run("standing-wave-dx0.02-support4.0", "support 4"),
            Run("standing-wave-dx0.02-support5-relaxed-core", "support 5, accurate preset"),
        ),
        runs_table,
    ),
    Case(
        "resolution",
        "The paper's set-up at three spacings",
        "The paper's set-up (support 2.5, square lattice, τ 1e-10) at dx 0.04, 0.02 and 0.01. "
        "Differences are against the first row.",
        (
            Run("standing-wave-dx0.04", "dx 0.04"),
            Run("standing-wave-dx0.02", "dx 0.02"),
            Run("standing-wave-dx0.01", "dx 0.01"),
        ),
        runs_table,
    ),
    Case(
        "harness",
        "Run time against error (the paper's set-up around dx 0.04)",
        "One factor at a time: spacing, step, kernel and support, linear solver, free "
        "surface, integrator. Sorted by wall time.",
        (),
        harness,
    ),
    Case(
        "dispersion",
        "The 0.5-m harmonic's frequency",
        "In the paper's wave the free wave of a quarter of the wavelength lies within 0.19 % of "
        "twice the wave's frequency, so its forced response near the highest crest depends on "
        "how well the particles get its frequency: a small standing wave of that wavelength, "
        "its frequency fitted against linear theory.",
        (),
        dispersion,
    ),
    Case(
        "dam-break",
        "The dam break against Martin & Moyce",
        "The surge front of the 2D dam break against the experiment, with the scene's default "
        "(the paper's set-up) and with the accurate preset: the same front, at "
        "about two and a half times the cost, so the scene keeps the paper's.",
        (
            Run("dam-break", "the defaults (paper)"),
            Run("dam-break-accurate", "`--preset accurate`"),
        ),
        dam_break,
    ),
    Case(
        "solids",
        "The solid scenes at their defaults",
        "Each solid scene's own check: the plate's period against thin-plate theory, the "
        "rings' restitution, the spinning plate's angular momentum, the incompressible "
        "block's volume and width.",
        tuple(
            Run(f"solids/{s}", s)
            for s in (
                "oscillating-plate",
                "colliding-rings",
                "spinning-plate",
                "incompressible-block",
            )
        ),
        solids,
    ),
    Case(
        "peer",
        "Against SPlisHSPlasH's DFSPH",
        "The paper's wave in SPlisHSPlasH (DFSPH 2D, the same lattice, walls and surface "
        "estimator; `benches/peer/README.md`) and in hpm_rs, one thread each, each run beside "
        "one other single-thread run (so the times compare with each other). The hpm_rs "
        "accurate runs at dx 0.02 are two of the realisations above.",
        (
            Run("peer-idle/splishsplash-dx0.04-dtmax0.001", "DFSPH, dx 0.04"),
            Run("peer-idle/hpm-dx0.04", "hpm_rs paper, dx 0.04"),
            Run("peer-idle/hpm-dx0.04-accurate", "hpm_rs accurate, dx 0.04"),
            Run("peer-idle/splishsplash-dx0.02-dtmax0.001", "DFSPH, dx 0.02"),
            Run("peer-idle/hpm-dx0.02", "hpm_rs paper, dx 0.02"),
            Run(
                "standing-wave-dx0.02-support4.0-relaxed-core-rx1.5",
                "hpm_rs accurate, dx 0.02, relaxation 1.5 s",
            ),
            Run(
                "standing-wave-dx0.02-support4.0-relaxed-core-rx2.5",
                "hpm_rs accurate, dx 0.02, relaxation 2.5 s",
            ),
            Run("peer-idle/splishsplash-dx0.01-dtmax0.001", "DFSPH, dx 0.01"),
        ),
        peer,
    ),
    Case(
        "speed",
        "Milliseconds per step of the paper's case, phase by phase",
        "The paper's case (dx 0.01, 20,000 particles) stepped 200 steps from the start, one "
        "row of `speed.csv` each.",
        (),
        speed,
    ),
    Case(
        "scaling",
        "Cost per step against particle count",
        "The paper's set-up at four spacings, two threads, and one spacing on one thread.",
        (),
        scaling,
    ),
    Case(
        "stress",
        "Long and violent runs",
        "A 50-s standing wave, a breaking standing wave, and time reversal over growing spans.",
        (),
        stress,
    ),
)


# ----------------------------------------------------------------------------------------


def render() -> str:
    out = [
        "# Results",
        "",
        (
            "<!-- Written by `python benches/record.py` from the stored runs under "
            "benches/results/; do not edit: edit the script or the runs. -->"
        ),
        "",
        (
            "The record of the project's measurements: one table per case, the current set-up of "
            "each, every number read from a stored file under `benches/results/` (the runs' "
            "`summary.json`, and the small tables beside them). `python benches/record.py` writes "
            "this page and `tests/test_record.py` checks that it is what the script writes. The "
            "runs these replaced, and the notes made while measuring, are in this page's git "
            "history."
        ),
        "",
        "How to read the tables:",
        "",
        (
            "- *RMS/A*: RMS(η_centre − η_truth)/A over the window, η_centre the surface at "
            "x = 0 and the truth the fully nonlinear potential-flow solution (second-order "
            "theory where marked ²); a window shorter than named where the run stopped early."
        ),
        "- *energy*: max over t of abs(E(t) − E(0)) / (ρgA²λ/4), the wave energy.",
        (
            "- *Newton*: iterations per step, mean and max; τ the Newton tolerance on "
            "max abs(g_i)/V_i."
        ),
        (
            "- *realisations*: the particle system is chaotic, so runs of one set-up that differ "
            "only in what rounds differently are realisations of it; where a case has several, "
            "the table gives their median and range."
        ),
        (
            "- *commit*, *machine*: from the run's `provenance.json`, or *(noted)* from "
            "`benches/results/noted.json` (written down by hand when the run was made), "
            f"else {NOT_RECORDED}. Where a run was resumed the seconds per step are its last "
            "segment's; *load* is the 1-minute load average before and after the run (above its "
            "own threads, other work shared the cores: its wall time is an upper bound)."
        ),
        (
            "- *commands*: built from the stored parameters where the run kept no command; they "
            f"leave out the flags at the command line's own defaults: {ELIDED}."
        ),
        "",
        "Cases:",
        "",
    ]
    out += [f"- [{c.title}](#{c.anchor})" for c in CASES]
    for case in CASES:
        out += ["", f'<a id="{case.anchor}"></a>', "", f"## {case.title}", "", case.about, ""]
        out += case.table(case)
        sources = sorted({r.folder.split("/")[0] for r in case.runs})
        if sources:
            out += [
                "",
                "Stored runs: " + ", ".join(f"`benches/results/{s}`" for s in sources) + ".",
            ]
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--check",
        action="store_true",
        help="exit 1 when docs/results.md differs from what would be written",
    )
    args = ap.parse_args(argv)
    text = render()
    if args.check:
        if not RECORD.exists() or RECORD.read_text() != text:
            print(
                f"{RECORD.relative_to(ROOT)} is not what benches/record.py writes: run "
                "python benches/record.py",
                file=sys.stderr,
            )
            return 1
        return 0
    RECORD.write_text(text)
    print(f"wrote {RECORD.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
