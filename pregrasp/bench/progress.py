"""Progress of a bench run on stderr: a one-line bar with counts, successes so far and ETA on a
terminal, one plain line per finished trial otherwise (logs, CI)."""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from typing import IO, Any


def _duration(seconds: float) -> str:
    seconds = max(0, int(round(seconds)))
    if seconds >= 3600:
        return f"{seconds // 3600}h{seconds % 3600 // 60:02d}m"
    if seconds >= 60:
        return f"{seconds // 60}m{seconds % 60:02d}s"
    return f"{seconds}s"


def plan_found(record: dict[str, Any]) -> bool:
    return bool((record.get("plan") or {}).get("success"))


def physics_confirmed(record: dict[str, Any]) -> bool:
    return bool((record.get("physics") or {}).get("success"))


class Progress:
    """Counts finished trials; ETA from the trials run in this session."""

    def __init__(self, stream: IO[str] | None = None, tty: bool | None = None, width: int = 24, label: str = "bench"):
        self.stream = stream if stream is not None else sys.stderr
        self.tty = tty if tty is not None else bool(getattr(self.stream, "isatty", lambda: False)())
        self.width = width
        self.label = label
        self.total = self.done = self.plans = self.confirmed = self.failed_runs = self.ran = 0
        self.t0 = time.perf_counter()

    def start(self, total: int, finished: Sequence[dict[str, Any]]) -> None:
        self.total = total
        self.t0 = time.perf_counter()
        for record in finished:
            self._count(record)
        if finished:
            self._write(f"{self.label}: resuming, {len(finished)} of {total} trials already done")
        if self.tty:
            self._bar()

    def _count(self, record: dict[str, Any]) -> None:
        self.done += 1
        self.plans += plan_found(record)
        self.confirmed += physics_confirmed(record)
        self.failed_runs += record.get("status") != "ok"

    def eta(self) -> float | None:
        if self.ran == 0:
            return None
        return (time.perf_counter() - self.t0) / self.ran * (self.total - self.done)

    def _summary(self) -> str:
        eta = self.eta()
        text = f"{self.done}/{self.total} trials, plans {self.plans}, physics-confirmed {self.confirmed}"
        if self.failed_runs:
            text += f", errors/timeouts {self.failed_runs}"
        return text + (f", ETA {_duration(eta)}" if eta is not None and self.done < self.total else "")

    def _bar(self) -> None:
        filled = int(self.width * self.done / self.total) if self.total else self.width
        self.stream.write(f"\r{self.label} [{'#' * filled}{'.' * (self.width - filled)}] {self._summary()}\x1b[K")
        self.stream.flush()

    def _write(self, line: str) -> None:
        if self.tty:
            self.stream.write("\r\x1b[K")
        self.stream.write(line + "\n")
        self.stream.flush()

    def update(self, record: dict[str, Any]) -> None:
        self.ran += 1
        self._count(record)
        if self.tty:
            self._bar()
            return
        physics = record.get("physics")
        outcome = "plan " + ("found" if plan_found(record) else "none")
        if physics is not None:
            outcome += ", physics " + ("confirmed" if physics.get("success") else "failed")
        if record.get("status") != "ok":
            outcome = f"{record.get('status')}: {str(record.get('failure'))[:80]}"
        timings = record.get("timings_s") or {}
        took = f" ({timings['total']:.1f} s)" if "total" in timings else ""
        self._write(f"{self.label}: {record.get('object')} pose {record.get('pose_index')} {record.get('variant')}/{record.get('strategy')}: "
                    f"{outcome}{took} — {self._summary()}")

    def finish(self) -> None:
        if self.tty:
            self.stream.write("\n")
        self._write(f"{self.label}: done in {_duration(time.perf_counter() - self.t0)}: {self._summary()}")
