"""When a run stops stepping to do something: samples, snapshots, frames, checkpoints and
its end, generated lazily (a run of 1e9 steps costs nothing before its first step)."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field

__all__ = ["Event", "Schedule"]


@dataclass(frozen=True)
class Event:
    """What is due at ``step``."""

    step: int
    sample: bool = False
    frame: bool = False
    checkpoint: bool = False
    snapshot: float | None = None
    """The nominal time of a snapshot due here, or ``None``."""


@dataclass
class Schedule:
    """Samples every ``sample_every`` steps and at ``n_total``; frames every
    ``frame_every`` steps (0: none) and checkpoints every ``checkpoint_every`` (0: none);
    snapshots at the given steps (step → nominal time)."""

    n_total: int
    sample_every: int
    frame_every: int = 0
    checkpoint_every: int = 0
    snapshots: Mapping[int, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.sample_every < 1 or self.n_total < 0:
            raise ValueError("a schedule needs sample_every ≥ 1 and n_total ≥ 0")

    def at(self, step: int) -> Event:
        """The event at ``step`` (everything due there)."""

        def due(every: int) -> bool:
            return every > 0 and step % every == 0

        return Event(
            step,
            sample=due(self.sample_every) or step == self.n_total,
            frame=due(self.frame_every),
            checkpoint=step > 0 and due(self.checkpoint_every),
            snapshot=self.snapshots.get(step),
        )

    def after(self, start: int) -> Iterator[Event]:
        """The events at steps ``start < s ≤ n_total``, in order."""
        marks = sorted(s for s in self.snapshots if start < s <= self.n_total)
        periods = [p for p in (self.sample_every, self.frame_every, self.checkpoint_every) if p]
        step = start
        while step < self.n_total:
            nxt = min((step // p + 1) * p for p in periods)
            while marks and marks[0] <= step:
                marks.pop(0)
            if marks:
                nxt = min(nxt, marks[0])
            step = min(nxt, self.n_total)
            yield self.at(step)
