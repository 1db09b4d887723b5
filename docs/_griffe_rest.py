"""A griffe extension for the API reference: rac's docstrings use a few reST constructs
that the Google-style parser leaves as they are. Before parsing, it rewrites

* Sphinx roles (:class:`~rac.X`, :func:`f`, :meth:`C.m`, :mod:`m`, :attr:, :data:) into
  *optional* cross-references: a link when the target is on a page of the site, plain code
  otherwise (so a role naming a private or undocumented object is no broken reference);
* ``.. math::`` blocks into fenced ``latex`` code blocks (the source, readable as it is);
* reST simple tables (columns under runs of ``=``) into pipe tables;
* a paragraph ending in ``::`` (reST's "literal block follows") into one ending in ``:``.

mkdocs.yml loads it (``extensions: [docs/_griffe_rest.py]``); it changes nothing in rac.
"""

from __future__ import annotations

import html
import re
import unicodedata

import griffe

_ROLE = re.compile(r":(?:py:)?(class|func|meth|mod|attr|data|exc|obj):`(~?)([^`<>]+?)`")


_ABSOLUTE = {"rac", "numpy", "np", "scipy", "pinocchio", "pin", "mujoco", "meshcat", "matplotlib"}


def _role(match: re.Match, module: str) -> str:
    tilde, target = match.group(2), match.group(3).strip()
    title = target.lstrip(".").rsplit(".", 1)[-1] if tilde else target.lstrip(".")
    if match.group(1) in ("func", "meth") and not title.endswith(")"):
        title += "()"
    # a name relative to the docstring's module ("Saturated", ".paper", "Class.method")
    if target.startswith("."):
        target = module + target
    elif module and target.split(".")[0] not in _ABSOLUTE:
        target = f"{module}.{target}"
    return (f'<autoref identifier="{html.escape(target)}" optional>'
            f"<code>{html.escape(title)}</code></autoref>")


def _math(lines: list[str]) -> list[str]:
    out, i = [], 0
    while i < len(lines):
        line = lines[i]
        m = re.match(r"^(\s*)\.\. math::\s*(.*)$", line)
        if not m:
            out.append(line)
            i += 1
            continue
        indent, first = m.group(1), m.group(2)
        body = [first] if first else []
        i += 1
        while i < len(lines) and (not lines[i].strip() or len(lines[i]) - len(lines[i].lstrip()) > len(indent)):
            body.append(lines[i].strip() if not lines[i].strip() else lines[i][len(indent):])
            i += 1
        while body and not body[-1].strip():
            body.pop()
        while body and not body[0].strip():
            body.pop(0)
        width = min((len(b) - len(b.lstrip()) for b in body if b.strip()), default=0)
        out += [f"{indent}```latex", *(f"{indent}{b[width:]}" for b in body), f"{indent}```", ""]
    return out


_RULE = re.compile(r"^(\s*)(=+(?: +=+)+)\s*$")


def _simple_tables(lines: list[str]) -> list[str]:
    out, i = [], 0
    while i < len(lines):
        top = _RULE.match(lines[i])
        if not top:
            out.append(lines[i])
            i += 1
            continue
        indent, rule = top.group(1), top.group(2)
        spans = [(m.start() + len(indent), m.end() + len(indent)) for m in re.finditer(r"=+", rule)]
        rows, j, rules = [], i + 1, 1
        while j < len(lines) and rules < 3:
            if _RULE.match(lines[j]):
                rules += 1
            elif lines[j].strip():
                # columns are display columns: a combining mark (the hat of θ̂) takes none
                line = lines[j]
                starts = [k for k, ch in enumerate(line) if not unicodedata.combining(ch)]
                at = [starts[a] if a < len(starts) else len(line) for a, _ in spans] + [len(line)]
                rows.append([line[at[k]:at[k + 1]].strip() for k in range(len(spans))])
            j += 1
        if rules < 3 or not rows:  # not a table after all
            out.append(lines[i])
            i += 1
            continue
        def row(cells):
            return indent + "| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |"
        out += ["", row(rows[0]), indent + "|" + "---|" * len(spans), *(row(r) for r in rows[1:]), ""]
        i = j
    return out


def rewrite(text: str, module: str = "") -> str:
    """The docstring ``text`` with the reST constructs above turned into Markdown; ``module``
    (a dotted path) qualifies the roles' relative names."""
    text = _ROLE.sub(lambda m: _role(m, module), text)
    lines = _simple_tables(_math(text.splitlines()))
    lines = [re.sub(r"(\S)::$", r"\1:", ln) for ln in lines]
    return "\n".join(lines)


class RestToMarkdown(griffe.Extension):
    """Rewrite every docstring (see the module's docstring) when its object is loaded."""

    def on_instance(self, *, obj: griffe.Object, **kwargs) -> None:
        if obj.docstring is not None:
            module = obj.path if obj.is_module else obj.module.path
            obj.docstring.value = rewrite(obj.docstring.value, module)
