"""Progress on stderr: the run's steps (a tqdm bar with the simulated time) and a scene's
set-up steps (the relaxation of a relaxed start) with their ETA."""

from __future__ import annotations

import math
import sys
import time

from tqdm import tqdm

__all__ = ["Progress", "SetupProgress"]


class Progress:
    """Steps done, steps per second, ETA and the simulated time, as a tqdm bar."""

    def __init__(self, t_end: float, n_total: int, start_step: int, quiet: bool) -> None:
        self.t_end = t_end
        self.bar = (
            None
            if quiet
            else tqdm(
                total=n_total,
                initial=start_step,
                unit="step",
                dynamic_ncols=True,
                file=sys.stderr,
                leave=True,
            )
        )

    def update(self, t: float, steps: int) -> None:
        if self.bar is None:
            return
        self.bar.n = steps
        self.bar.set_postfix_str(f"t = {t:.3f}/{self.t_end:g} s", refresh=False)
        self.bar.refresh()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _eta_text(seconds: float) -> str:
    return time.strftime("%H:%M:%S", time.gmtime(seconds)) if math.isfinite(seconds) else "--:--:--"


class SetupProgress:
    """Steps of a scene's set-up (the relaxation of a relaxed start) and their ETA, on one
    stderr line."""

    def __init__(self, what: str, quiet: bool) -> None:
        self.what = what
        self.quiet = quiet
        self.started = time.perf_counter()
        self.first: int | None = None
        self.shown = False

    def update(self, done: int, total: int) -> None:
        if self.quiet:
            return
        now = time.perf_counter()
        if self.first is None:
            # A set-up that continues a kept one starts its clock at the first report.
            self.first, self.started = done, now
            rate = math.nan
        else:
            rate = (done - self.first) / (now - self.started) if now > self.started else math.nan
        eta = (total - done) / rate if rate > 0 else math.inf
        sys.stderr.write(f"\r  {self.what}: step {done}/{total}  |  ETA {_eta_text(eta)} ")
        sys.stderr.flush()
        self.shown = True

    def close(self) -> None:
        if self.shown:
            sys.stderr.write("\n")
            sys.stderr.flush()
