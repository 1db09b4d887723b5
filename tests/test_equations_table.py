"""docs/equations.md lists every implemented equation; each listed file must cite it as `eq. (N)`."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TABLE = (ROOT / "docs" / "equations.md").read_text()
ROW = re.compile(r"^\| \((\d+)\) \|[^|]+\|[^|]+\| (\S+) \|$", re.M)


def test_table_has_the_core_equations():
    listed = {int(n) for n, _ in ROW.findall(TABLE)}
    assert {3, 5, 8, 16, 18, 20, 22, 23, 27, 28, 29, 52} <= listed


def test_every_listed_equation_is_cited_in_its_file():
    rows = ROW.findall(TABLE)
    assert len(rows) >= 20
    for n, path in rows:
        f = ROOT / path
        assert f.is_file(), f"docs/equations.md names {path}, which does not exist"
        assert f"eq. ({n})" in f.read_text(), f"{path} does not cite eq. ({n}) as docs/equations.md says"


def test_citations_use_one_format():
    """`eq. (N)`, one number per citation: no 'eq. 28', 'eqs.' or ranges like '(27)-(29)'."""
    bad = []
    for f in (ROOT / "rac").rglob("*.py"):
        for i, line in enumerate(f.read_text().splitlines(), 1):
            if re.search(r"\beqs\.|\beq\.\s?\d|\(\d+\)\s?[-–]\s?\(\d+\)", line):
                bad.append(f"{f.relative_to(ROOT)}:{i}: {line.strip()}")
    assert not bad, "\n".join(bad)
