"""README.md and the docs site: every Python example runs, every command shown exists, every
relative link resolves, README stays short, and the site builds with ``mkdocs build --strict``.

Python examples (```python fences) each run in a fresh interpreter, in a scratch directory
that mirrors the repository root (its entries linked in, so ``urdf/``, ``scripts/`` and
``docs/`` are where the examples expect them, while files they write stay out of the
checkout). A comment on the line just before a fence marks it:

* ``<!-- docs-test: slow -->``: runs only without ``-m "not slow"`` (it takes seconds);
* ``<!-- docs-test: skip REASON -->``: not run, for a block that needs what a test machine
  does not have (a real arm, a display); few are allowed, each with its reason.

The figures the pages publish are pinned by the tests of the code that computes them, read
from the pages through ``tests/pages.py``.
"""

from __future__ import annotations

import functools
import importlib.util
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import load_script
from pages import DOCS, ROOT, markdown_files, si_value, si_values, table, text, value_after

MARKER = re.compile(r"^<!--\s*docs-test:\s*(\w+)\s*(.*?)\s*-->$")
MAX_SKIPPED = 3
README_MAX_LINES = 200


def _rel(path: Path) -> str:
    return path.relative_to(ROOT).as_posix()


def _fences(path: Path):
    """(language, first line number, code, marker, reason) of every top-level fenced block."""
    lines = path.read_text(encoding="utf-8").splitlines()
    i = 0
    while i < len(lines):
        m = re.match(r"^```(\w*)\s*$", lines[i])
        if not m:
            i += 1
            continue
        start, lang = i, m.group(1)
        j = i + 1
        while j < len(lines) and not lines[j].startswith("```"):
            j += 1
        marker = MARKER.match(lines[start - 1].strip()) if start else None
        yield (lang, start + 1, "\n".join(lines[start + 1:j]) + "\n",
               marker.group(1) if marker else None, marker.group(2) if marker else "")
        i = j + 1


def _python_blocks():
    for path in markdown_files():
        for lang, line, code, marker, reason in _fences(path):
            if lang != "python":
                continue
            marks = [pytest.mark.slow] if marker == "slow" else []
            if marker == "skip":
                marks.append(pytest.mark.skip(reason=f"marked in the page: {reason}"))
            yield pytest.param(code, id=f"{_rel(path)}:{line}", marks=marks)


def _env(**extra) -> dict:
    """The environment of a subprocess: this checkout's rac first on the path."""
    path = [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]
    return dict(os.environ, PYTHONPATH=os.pathsep.join(path), **extra)


def _scratch_root(tmp_path: Path) -> Path:
    for entry in ROOT.iterdir():
        if entry.name not in {"out", "site", ".git"} and not entry.name.startswith(".venv"):
            (tmp_path / entry.name).symlink_to(entry)
    return tmp_path


@pytest.mark.parametrize("code", list(_python_blocks()))
def test_python_example_runs(code, tmp_path, request):
    cwd = _scratch_root(tmp_path)
    (cwd / "example.py").write_text(code, encoding="utf-8")
    env = _env(MPLBACKEND="Agg")
    slow = request.node.get_closest_marker("slow") is not None
    proc = subprocess.run([sys.executable, "example.py"], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=600 if slow else 120)
    assert proc.returncode == 0, f"the example failed:\n{code}\n--- stderr ---\n{proc.stderr[-4000:]}"


def test_markers_are_few_and_justified():
    skipped, unknown, stray = [], [], []
    for path in markdown_files():
        lines = path.read_text(encoding="utf-8").splitlines()
        for k, line in enumerate(lines):
            m = MARKER.match(line.strip())
            if not m:
                if "docs-test" in line:
                    unknown.append(f"{_rel(path)}:{k + 1}")
                continue
            where = f"{_rel(path)}:{k + 1}"
            if m.group(1) not in ("slow", "skip"):
                unknown.append(where)
            if k + 1 >= len(lines) or lines[k + 1].strip() != "```python":
                stray.append(where)
            if m.group(1) == "skip":
                skipped.append((where, m.group(2)))
    assert not unknown, f"unknown docs-test markers at {unknown} (slow or skip REASON)"
    assert not stray, f"markers not directly above a ```python fence at {stray}"
    assert len(skipped) <= MAX_SKIPPED, f"{len(skipped)} examples are not run: {skipped}"
    assert all(len(reason.split()) >= 3 for _, reason in skipped), f"a skip needs its reason: {skipped}"


def test_every_example_is_found():
    """The runner sees the examples the pages have (a fence it missed would go untested)."""
    blocks = [p.id for p in _python_blocks()]
    assert any(b.startswith("README.md:") for b in blocks)
    count = sum(t.count("```python") for t in (p.read_text(encoding="utf-8") for p in markdown_files()))
    assert len(blocks) == count


# -- README's shape --------------------------------------------------------------------------------

def test_readme_is_short_and_has_the_three_commands():
    readme = text("README")
    assert len(readme.splitlines()) <= README_MAX_LINES
    for command in ('pip install -e ".[dev,native]"', "rac reproduce --out out/", "python -m pytest -q"):
        assert command in readme, command
    assert "```python" in readme  # the torque loop
    assert "docs/reproduction.md" in readme


def test_no_page_names_what_is_gone_or_outside():
    for path in markdown_files():
        body = path.read_text(encoding="utf-8")
        assert "../shared" not in body, _rel(path)
        assert "rac._native.build" not in body, f"{_rel(path)}: the native step now compiles at install"
        for old in ("rac/tasks.py", "rac/controllers/laz.py", "rac/cli_cmds", "rac/cli.py", "rac/bench.py"):
            assert old not in body, f"{_rel(path)} names {old}, which moved (see docs/layout.md)"


# -- links -----------------------------------------------------------------------------------------

_LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)|<img\s[^>]*src=\"([^\"]+)\"")


def _without_code(body: str) -> str:
    body = re.sub(r"^```.*?^```", "", body, flags=re.S | re.M)
    return re.sub(r"`[^`\n]*`", "", body)


def _slug(heading: str) -> str:
    """Python-Markdown's toc slug: lower case, code marks and punctuation dropped, spaces to hyphens."""
    s = re.sub(r"[^\w\s-]", "", heading.replace("`", "").strip().lower())
    return re.sub(r"[-\s]+", "-", s).strip("-")


@functools.cache
def _anchors(path: Path) -> set[str]:
    body = re.sub(r"^```.*?^```", "", path.read_text(encoding="utf-8"), flags=re.S | re.M)
    return {_slug(m.group(1)) for m in re.finditer(r"^#{1,6}\s+(.+?)\s*$", body, flags=re.M)}


def _links():
    for path in markdown_files():
        for m in _LINK.finditer(_without_code(path.read_text(encoding="utf-8"))):
            yield path, m.group(1) or m.group(2)


def test_relative_links_resolve():
    broken = []
    for path, target in _links():
        if re.match(r"^[a-z]+:", target):
            continue
        file, _, anchor = target.partition("#")
        dest = (path.parent / file).resolve() if file else path
        if not dest.exists():
            broken.append(f"{_rel(path)}: {target}")
        elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
            broken.append(f"{_rel(path)}: {target} (no heading #{anchor})")
    assert not broken, "broken links:\n" + "\n".join(broken)


def test_outside_links_are_package_pages_only():
    outside = [f"{_rel(p)}: {t}" for p, t in _links() if re.match(r"^[a-z]+:", t)
               and not t.startswith("https://pypi.org/project/")]
    assert not outside, outside


def test_the_link_checker_sees_links():
    links = {t for p, t in _links() if p.name == "README.md"}
    assert "docs/reproduction.md" in links and "docs/img/rpr_circle.png" in links


# -- the commands the pages show -------------------------------------------------------------------

@functools.cache
def _help(*command: str) -> str:
    proc = subprocess.run([sys.executable, "-m", "rac.cli", *command, "--help"], capture_output=True, text=True,
                          env=_env(), timeout=120)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def _shell_commands():
    for path in markdown_files():
        for lang, line, code, _, _ in _fences(path):
            if lang not in ("bash", "console", "sh"):
                continue
            for k, row in enumerate(code.splitlines()):
                if lang == "console":
                    if not row.startswith("$ "):
                        continue  # output
                    row = row[2:]
                row = row.split(" #", 1)[0].strip()
                if row and not row.startswith("#"):
                    yield f"{_rel(path)}:{line + 1 + k}", shlex.split(row.split("&&")[0])


def _extras() -> set[str]:
    """The optional-dependency groups of pyproject.toml (no tomllib before Python 3.11)."""
    body = (ROOT / "pyproject.toml").read_text(encoding="utf-8")
    section = body.split("[project.optional-dependencies]", 1)[1].split("\n[", 1)[0]
    return set(re.findall(r"^([\w-]+)\s*=", section, flags=re.MULTILINE))


def test_shell_commands_exist():
    extras = _extras()
    commands = re.search(r"\{([\w,]+)\}", _help()).group(1).split(",")
    bad, seen = [], set()
    for where, argv in _shell_commands():
        head = argv[0]
        seen.add(head)
        if head == "rac":
            sub = argv[1]
            if sub not in commands:
                bad.append(f"{where}: rac has no command {sub!r} ({commands})")
                continue
            options = set(re.findall(r"(--[\w-]+)", _help(sub))) | {"--debug", "--quiet", "--help"}
            bad += [f"{where}: rac {sub} has no option {a}" for a in argv[2:] if a.startswith("--")
                    and a.split("=")[0] not in options]
        elif head == "python" and argv[1] == "-m":
            if importlib.util.find_spec(argv[2]) is None:
                bad.append(f"{where}: no module {argv[2]}")
        elif head == "python":
            if not (ROOT / argv[1]).is_file():
                bad.append(f"{where}: no file {argv[1]}")
        elif head == "pip":
            for arg in argv:
                m = re.fullmatch(r"\.\[([\w,]+)\]", arg)
                bad += [f"{where}: no extra {e!r}" for e in (m.group(1).split(",") if m else []) if e not in extras]
        elif head == "mkdocs":
            if argv[1] not in ("build", "serve"):
                bad.append(f"{where}: mkdocs {argv[1]}")
        else:
            bad.append(f"{where}: a command this test does not know: {' '.join(argv)}")
    assert not bad, "\n".join(bad)
    assert {"rac", "pip", "python"} <= seen


# -- the site --------------------------------------------------------------------------------------

def _has(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        return False


@pytest.mark.slow
def test_site_builds_strict(tmp_path):
    missing = [m for m in ("mkdocs", "material", "mkdocstrings", "mkdocstrings_handlers.python") if not _has(m)]
    if missing:
        if os.environ.get("CI"):
            pytest.fail(f"CI must build the docs; missing {missing}: pip install -e '.[docs]'")
        pytest.skip(f"the docs tools are not installed ({', '.join(missing)}): pip install -e '.[docs]'")
    env = _env(NO_MKDOCS_2_WARNING="1")
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-q", "-f", str(ROOT / "mkdocs.yml"),
                           "-d", str(tmp_path / "site")], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr[-6000:]
    site = tmp_path / "site"
    for page in ("index", "reproduction", "equations", "api/rac", "layout"):
        assert (site / f"{page}.html").is_file(), page
    api = (site / "api" / "rac.html").read_text(encoding="utf-8")
    assert 'id="rac.AdaptiveController"' in api and ":class:`" not in api  # rendered, roles rewritten
    assert (site / "figures" / "fig12_adaptive_error.png").is_file()


def test_every_page_is_in_the_nav():
    nav = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    pages = [p.relative_to(DOCS).as_posix() for p in DOCS.rglob("*.md")]
    assert all(p in nav for p in pages), [p for p in pages if p not in nav]


# -- the page reader itself ------------------------------------------------------------------------

def test_page_reader():
    assert si_values("w_max = 2.1: 1.16 / 1.89 mm") == pytest.approx([2.1, 1.16e-3, 1.89e-3])
    assert si_values("0.86 / 4.6 µm") == pytest.approx([0.86e-6, 4.6e-6])
    assert si_values("(5.22, 3.04, 1.83, −0.51, −0.20)") == pytest.approx([5.22, 3.04, 1.83, -0.51, -0.20])
    assert si_values("after 2 250 steps (t = 0.0147 s, about") == pytest.approx([2250, 0.0147])
    assert si_values("σ0 = 1e4, r1 = 0.6, M₇₇ = 0.0067 kg m²") == pytest.approx([1e4, 0.6, 0.0067])
    assert si_value("4.9 kN m") == pytest.approx(4900) and si_value("2.9e-8 m") == pytest.approx(2.9e-8)
    assert value_after("a\nlong  line: 120 N m (at", "long line:") == pytest.approx(120)
    t = table("sampled-loops", "run", "non-adaptive")
    assert t.cell("Panda, same", "non-adaptive") == "92 / 124 mm"


def test_metrics_page_documents_every_key(tmp_path):
    """docs/metrics.md names every key a run writes: the top level, an experiment's block and
    the zero-dynamics block (a short run with each kind of experiment)."""
    import json

    from rac.cli import main

    out = tmp_path / "run"
    assert main(["reproduce", "--out", str(out), "--only", "adaptive", "ns_p5", "zero_dynamics", "--duration", "0.3",
                 "--no-figures", "--quiet"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    page = text("metrics")
    keys = set(m) | set(m["experiments"]["adaptive"]) | set(m["experiments"]["ns_p5"]) | set(m["zero_dynamics"])
    missing = sorted(k for k in keys if f'"{k}"' not in page)
    assert not missing, f"docs/metrics.md does not name {missing}"


def test_the_performance_page_has_the_sections_its_script_writes():
    """scripts/tools/performance_page.py rewrites what lies between its markers: each pair once, in order."""
    mod = load_script("performance_page")
    page = (DOCS / "performance.md").read_text(encoding="utf-8")
    for begin, end in ((mod.BEGIN, mod.END), (mod.JOINTS_BEGIN, mod.JOINTS_END)):
        assert page.count(begin) == page.count(end) == 1 and page.index(begin) < page.index(end)
    assert mod._replace("a<b>old<e>z", "<b>", "<e>", "new") == "a<b>\nnew\n<e>z"
