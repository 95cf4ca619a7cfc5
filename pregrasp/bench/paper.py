"""The paper's published numbers (Tables 2, 4 and 5 of §6.3, §7.1, §7.2), read from
`pregrasp/bench/data/paper_tables.toml` and validated on load.

Each table has rows per category (two objects each, `categories`) and strategy, plus a
`total` row: successes out of `out_of` (36 per category, 144 in all) and mean planning times
per phase (pre-grasp, grasp, trajectory; the paper prints no total and no direct pre-grasp).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

from pregrasp.errors import PregraspInputError

PAPER_FILE = Path(__file__).resolve().parent / "data" / "paper_tables.toml"
PHASES = ("pregrasp", "grasp", "trajectory")  # the phases the paper reports
CATEGORY_IDS = ("flat", "light_box", "heavy_box", "cylinder")
STRATEGIES = ("pregrasp", "direct")
TABLES = (2, 4, 5)
TOTAL = "total"


class BenchDataError(PregraspInputError):
    """A bench data file that is missing or malformed (names file and field)."""


@dataclass(frozen=True)
class PaperCategory:
    id: str
    label: str  # O0 .. O3
    objects: tuple[str, ...]
    paper_name: str


@dataclass(frozen=True)
class PaperRow:
    table: int
    category: str  # a category id or "total"
    strategy: str
    successes: int
    out_of: int
    mean_s: Mapping[str, float]  # phases the paper reports; a missing phase is "-" in the paper
    assigned: str | None = None  # Table 5: the class the planner was given

    @property
    def rate(self) -> float:
        return self.successes / self.out_of

    def to_dict(self) -> dict[str, Any]:
        return {"successes": self.successes, "out_of": self.out_of, "rate": self.rate,
                "mean_s": {p: self.mean_s.get(p) for p in PHASES}, **({"assigned": self.assigned} if self.assigned else {})}


@dataclass(frozen=True)
class PaperTables:
    source: str
    out_of: int
    categories: Mapping[str, PaperCategory]
    rows: tuple[PaperRow, ...]
    titles: Mapping[int, str]
    sections: Mapping[int, str]
    table4_time_cap_s: float

    def row(self, table: int, category: str, strategy: str) -> PaperRow | None:
        for r in self.rows:
            if r.table == table and r.category == category and r.strategy == strategy:
                return r
        return None

    def category_of(self, obj: str) -> str | None:
        for c in self.categories.values():
            if obj in c.objects:
                return c.id
        return None


def _fail(path: Path, where: str, message: str) -> BenchDataError:
    return BenchDataError(f"{path.name}: [{where}] {message}")


def _number(value: Any, path: Path, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
        raise _fail(path, where, f"must be a finite number >= 0, got {value!r}")
    return float(value)


def parse_paper_tables(data: Mapping[str, Any], path: Path = PAPER_FILE) -> PaperTables:
    """Validate the parsed TOML document; every fault names the file and the field."""
    source = data.get("source")
    if not isinstance(source, str) or not source:
        raise _fail(path, "source", "a non-empty string is required")
    out_of = data.get("out_of")
    if isinstance(out_of, bool) or not isinstance(out_of, int) or out_of <= 0:
        raise _fail(path, "out_of", f"must be a positive whole number, got {out_of!r}")
    raw_categories = data.get("categories")
    if not isinstance(raw_categories, Mapping) or set(raw_categories) != set(CATEGORY_IDS):
        raise _fail(path, "categories", f"must define exactly {', '.join(CATEGORY_IDS)}")
    categories = {}
    for cid in CATEGORY_IDS:
        entry = raw_categories[cid]
        where = f"categories.{cid}"
        objects = entry.get("objects") if isinstance(entry, Mapping) else None
        if not isinstance(objects, list) or len(objects) != 2 or not all(isinstance(o, str) for o in objects):
            raise _fail(path, f"{where}.objects", "must list the two test objects of the category")
        for key in ("label", "paper_name"):
            if not isinstance(entry.get(key), str):
                raise _fail(path, f"{where}.{key}", "a string is required")
        categories[cid] = PaperCategory(cid, entry["label"], tuple(objects), entry["paper_name"])
    rows: list[PaperRow] = []
    titles: dict[int, str] = {}
    sections: dict[int, str] = {}
    cap = None
    for table in TABLES:
        key = f"table{table}"
        block = data.get(key)
        if not isinstance(block, Mapping):
            raise _fail(path, key, "the table is missing")
        titles[table] = str(block.get("title", ""))
        sections[table] = str(block.get("section", ""))
        if table == 4:
            cap = _number(block.get("time_cap_s"), path, f"{key}.time_cap_s")
        raw_rows = block.get("rows")
        if not isinstance(raw_rows, list) or not raw_rows:
            raise _fail(path, f"{key}.rows", "at least one row is required")
        seen = set()
        for i, r in enumerate(raw_rows):
            where = f"{key}.rows[{i}]"
            if not isinstance(r, Mapping):
                raise _fail(path, where, "must be a table")
            unknown = set(r) - {"category", "strategy", "successes", "mean_s", "assigned"}
            if unknown:
                raise _fail(path, where, f"unknown field(s) {', '.join(sorted(unknown))}")
            category = r.get("category")
            if category not in (*CATEGORY_IDS, TOTAL):
                raise _fail(path, f"{where}.category", f"must be one of {', '.join((*CATEGORY_IDS, TOTAL))}, got {category!r}")
            strategy = r.get("strategy")
            if strategy not in STRATEGIES:
                raise _fail(path, f"{where}.strategy", f"must be one of {', '.join(STRATEGIES)}, got {strategy!r}")
            if (category, strategy) in seen:
                raise _fail(path, where, f"duplicate row {category}/{strategy}")
            seen.add((category, strategy))
            limit = out_of * (len(CATEGORY_IDS) if category == TOTAL else 1)
            successes = r.get("successes")
            if isinstance(successes, bool) or not isinstance(successes, int) or not 0 <= successes <= limit:
                raise _fail(path, f"{where}.successes", f"must be a whole number in 0..{limit}, got {successes!r}")
            mean = r.get("mean_s")
            if not isinstance(mean, Mapping) or not mean or set(mean) - set(PHASES):
                raise _fail(path, f"{where}.mean_s", f"must map some of {', '.join(PHASES)} to seconds")
            assigned = r.get("assigned")
            if assigned is not None and assigned not in CATEGORY_IDS:
                raise _fail(path, f"{where}.assigned", f"must be a category id, got {assigned!r}")
            rows.append(PaperRow(table, category, strategy, successes, limit,
                                 {p: _number(v, path, f"{where}.mean_s.{p}") for p, v in mean.items()}, assigned))
        for strategy in {s for _, s in seen}:
            total = [r for r in rows if r.table == table and r.strategy == strategy]
            parts = sum(r.successes for r in total if r.category != TOTAL)
            whole = [r.successes for r in total if r.category == TOTAL]
            if whole and len(total) == len(CATEGORY_IDS) + 1 and whole[0] != parts:
                raise _fail(path, f"{key}.rows", f"{strategy}: the total {whole[0]} is not the sum of the rows ({parts})")
    assert cap is not None
    return PaperTables(source, out_of, categories, tuple(rows), titles, sections, cap)


@lru_cache(maxsize=4)
def load_paper_tables(path: str | Path = PAPER_FILE) -> PaperTables:
    """The paper's numbers (default: the shipped file)."""
    target = Path(path)
    try:
        text = target.read_text(encoding="utf-8")
    except OSError as error:
        raise BenchDataError(f"{target.name}: cannot be read ({error.strerror})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise BenchDataError(f"{target.name}: not valid TOML ({error})") from None
    return parse_paper_tables(data, target)
