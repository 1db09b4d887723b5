"""Reading the figures that README.md and the docs pages publish, for the tests that pin them.

A test that pins a published figure reads it from the page (a table cell, or the number
after a label in the page's prose with its line breaks folded away) and compares it with
what the code computes, within a tolerance the test states. So a page may be reflowed or
its tables reordered without touching a test, and a figure that no longer matches the code
fails the test that owns it.

    from pages import table, prose_value, si_values
    row = table("sampled-loops", "implicit, paper's w_t").row("Panda, same")
    rms, peak = si_values(row["implicit, paper's w_t"])        # "1.2 / 3.3 µm" -> 1.2e-6, 3.3e-6
"""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"


def page_path(name: str) -> Path:
    """README.md for "README", else docs/<name>.md ("sampled-loops", "api/index")."""
    return ROOT / "README.md" if name == "README" else DOCS / f"{name}.md"


def markdown_files() -> list[Path]:
    """README.md and every page under docs/."""
    return [ROOT / "README.md", *sorted(DOCS.rglob("*.md"))]


@functools.cache
def text(name: str) -> str:
    path = page_path(name)
    assert path.is_file(), f"{path} is missing"
    return path.read_text(encoding="utf-8")


def prose(name: str) -> str:
    """The page with every run of whitespace (line breaks included) folded to one space."""
    return " ".join(text(name).split())


# -- tables --------------------------------------------------------------------------------------

def _cells(line: str) -> list[str]:
    body = line.strip()[1:-1] if line.strip().endswith("|") else line.strip()[1:]
    parts = re.split(r"(?<!\\)\|", body)
    return [p.strip().replace("\\|", "|") for p in parts]


@dataclass
class Table:
    page: str
    header: list[str]
    rows: list[list[str]]

    def column(self, name: str) -> int:
        """Index of the column whose header starts with ``name``."""
        hits = [i for i, h in enumerate(self.header) if h.startswith(name)]
        assert len(hits) == 1, f"{self.page}: no single column {name!r} in {self.header}"
        return hits[0]

    def row(self, first: str) -> dict[str, str]:
        """The row whose first cell starts with ``first``, as {header: cell}."""
        hits = [r for r in self.rows if r[0].startswith(first)]
        assert len(hits) == 1, f"{self.page}: no single row starting {first!r} in {[r[0] for r in self.rows]}"
        return dict(zip(self.header, hits[0]))

    def cell(self, first: str, column: str) -> str:
        return self.row(first)[self.header[self.column(column)]]


@functools.cache
def tables(name: str) -> tuple[Table, ...]:
    """Every pipe table of the page, outside fenced blocks."""
    out, block, fenced = [], [], False
    for line in text(name).splitlines() + [""]:
        if line.lstrip().startswith("```"):
            fenced = not fenced
        if not fenced and line.lstrip().startswith("|"):
            block.append(line)
            continue
        if len(block) >= 2 and re.fullmatch(r"\|?[\s:|-]+\|?", block[1].strip()):
            out.append(Table(name, _cells(block[0]), [_cells(b) for b in block[2:]]))
        block = []
    return tuple(out)


def table(name: str, *columns: str) -> Table:
    """The one table of the page that has a column starting with each of ``columns``."""
    hits = [t for t in tables(name) if all(any(h.startswith(c) for h in t.header) for c in columns)]
    assert len(hits) == 1, f"{page_path(name)}: {len(hits)} tables with columns {columns}"
    return hits[0]


# -- numbers -------------------------------------------------------------------------------------

#: units a published figure may carry, and their factor to SI
UNITS = {"kN m": 1e3, "N m": 1.0, "mm": 1e-3, "µm": 1e-6, "µs": 1e-6, "ms": 1e-3, "m": 1.0, "s": 1.0,
         "rad/s": 1.0, "rad": 1.0, "kg m²": 1.0, "GiB": 1.0, "kg": 1.0}
_UNIT = "|".join(re.escape(u) for u in sorted(UNITS, key=len, reverse=True))
# a number not glued to a word (σ0, r1, M₇₇ are names) nor an argument (q(0), q̇(0));
# "2 250" and "500 000" are one number
_NUMBER = re.compile(r"(?<![\w.])(?<![\w\u0300-\u036f]\()"
                     r"([−-]?(?:\d{1,3}(?: \d{3})+(?![\d.])|\d+(?:\.\d+)?(?:e[−+-]?\d+)?))(?!\w)")
_AFTER = re.compile(rf"\s*(?:({_UNIT})(?![\w/²])|/\s*)")


def _float(token: str) -> float:
    return float(token.replace("−", "-").replace(" ", ""))


def si_values(cell: str) -> list[float]:
    """Every number of ``cell`` in SI units: each is scaled by the unit written after it, and
    in "a / b unit" both take the unit ("1.16 / 1.89 mm" -> [1.16e-3, 1.89e-3])."""
    found = list(_NUMBER.finditer(cell))
    out = [None] * len(found)
    for i in range(len(found) - 1, -1, -1):
        m = found[i]
        after = _AFTER.match(cell, m.end())
        factor = 1.0
        if after and after.group(1):
            factor = UNITS[after.group(1)]
        elif after and i + 1 < len(found) and cell[after.end():].startswith(found[i + 1].group(1)):
            factor = out[i + 1][1]  # "a / b unit": a takes b's unit
        out[i] = (_float(m.group(1)) * factor, factor)
    return [v for v, _ in out]


def si_value(cell: str) -> float:
    """The one number of ``cell`` (SI)."""
    vals = si_values(cell)
    assert len(vals) == 1, f"expected one number in {cell!r}, found {vals}"
    return vals[0]


def value_after(textual: str, label: str) -> float:
    """The first number after ``label`` in ``textual`` (both whitespace-folded), in SI units."""
    folded, label = " ".join(textual.split()), " ".join(label.split())
    at = folded.find(label)
    assert at >= 0, f"the page no longer says {label!r}"
    rest = folded[at + len(label):]
    vals = si_values(rest)
    assert vals, f"no number after {label!r}"
    return vals[0]


def prose_value(name: str, label: str) -> float:
    """The first number after ``label`` in the page's text (line breaks folded away)."""
    return value_after(text(name), label)
