"""The results file: one JSON line per finished trial, appended, flushed and fsynced as each
trial ends, so that a run killed at any moment loses no finished trial and leaves a readable
file. Reading ignores a truncated last line (the trial that was being written when the run
died); any other broken line is an error naming the file and the line.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from pregrasp.errors import PregraspInputError


class ResultsFileError(PregraspInputError):
    """A results file that cannot be read or resumed (names the file, the line and the fix)."""


@dataclass(frozen=True)
class ReadResults:
    records: list[dict[str, Any]]
    valid_bytes: int  # length of the file up to the end of its last complete line
    truncated: bool  # a partial last line was found (and ignored)


def read_results(path: str | Path) -> ReadResults:
    """Every complete record of `path`; a missing file has none."""
    source = Path(path)
    if not source.exists():
        return ReadResults([], 0, False)
    data = source.read_bytes()
    records: list[dict[str, Any]] = []
    *complete, tail = data.split(b"\n")  # tail: after the last newline (empty when the file ends with one)
    offset = 0
    for number, raw in enumerate(complete, start=1):
        offset += len(raw) + 1
        if not raw.strip():
            continue
        try:
            record = json.loads(raw.decode("utf-8"))
            if not isinstance(record, dict):
                raise ValueError("not a JSON object")
        except (UnicodeDecodeError, ValueError) as error:
            raise ResultsFileError(f"{source}: line {number} is not a trial record ({error}); "
                                   "the file is damaged: fix or remove that line, or start again with --force") from None
        records.append(record)
    # a last line without its newline was being written when the run stopped: ignored
    return ReadResults(records, offset, bool(tail))


class ResultsWriter:
    """Appends records to the results file, one durable line each."""

    def __init__(self, path: str | Path, fresh: bool, valid_bytes: int = 0):
        self.path = Path(path)
        if fresh:
            self._file: IO[str] = open(self.path, "w", encoding="utf-8")
        else:
            self._file = open(self.path, "a", encoding="utf-8")
            if self._file.tell() > valid_bytes:  # drop a partial last line before appending
                self._file.truncate(valid_bytes)
                self._file.seek(valid_bytes)
        self._sync()

    def append(self, record: dict[str, Any]) -> None:
        self._file.write(json.dumps(record, allow_nan=False, separators=(",", ":")) + "\n")
        self._sync()

    def _sync(self) -> None:
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        if not self._file.closed:
            self._sync()
            self._file.close()

    def __enter__(self) -> ResultsWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
