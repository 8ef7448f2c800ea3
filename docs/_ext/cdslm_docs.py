"""Sphinx extension of the cdslm_gym docs.

1. ``autodoc-process-docstring``: the env classes' docstrings are written as Gymnasium's
   (``## Action Space`` Markdown headings and ``| a | b |`` Markdown tables, mixed with reST
   roles). Autodoc parses docstrings as reST, so each heading becomes a ``.. rubric::`` and
   each table a ``.. list-table::``; every other line is left as it is.
2. ``.. cdslm-env:: ID`` (``{cdslm-env} ID`` in MyST): a Gymnasium-style summary table of a
   registered env, read from the env itself at build time (id, entry point, spaces,
   observation slices, episode length): the numbers follow the code.
3. ``.. cdslm-fields:: dotted.DataClass``: a table of a dataclass's fields and defaults.
"""

from __future__ import annotations

import dataclasses
import importlib
import re

from docutils import nodes
from docutils.parsers.rst import directives
from sphinx.util.docutils import SphinxDirective

_HEADING = re.compile(r"^(?P<indent>\s*)#{1,6}\s+(?P<title>\S.*?)\s*#*\s*$")
_TABLE_ROW = re.compile(r"^\s*\|.*\|\s*$")
_TABLE_RULE = re.compile(r"^\s*\|(\s*:?-{3,}:?\s*\|)+\s*$")


def _cells(row: str) -> list[str]:
    """The cells of a Markdown table row, split at the bars outside inline literals
    (``| m, ``|a - b|`` |`` is one cell; ``\\|`` is a literal bar)."""
    body = row.strip()[1:-1]
    cuts = [-1, *_scan_bars(body, [None]), len(body)]
    cells = [body[a + 1:b] for a, b in zip(cuts, cuts[1:], strict=False)]
    return [c.strip().replace("\\|", "|") for c in cells]


def markdown_to_rest(lines: list[str]) -> list[str]:
    """Markdown headings and pipe tables of a docstring as reST (other lines unchanged).

    A table is a header row, a ``|---|`` rule, and body rows, each starting and ending with
    ``|``; a heading is ``#`` to ``######`` then a title, and becomes a rubric (a docstring
    cannot hold sections)."""
    out: list[str] = []
    verbatim = literal_mask(lines)
    i = 0
    while i < len(lines):
        line = lines[i]
        if verbatim[i]:
            out.append(line)
            i += 1
            continue
        head = _HEADING.match(line)
        if head:
            indent = head["indent"]
            _blank(out)
            out += [f"{indent}.. rubric:: {head['title']}", ""]
            i += 1
            continue
        if _TABLE_ROW.match(line) and i + 1 < len(lines) and _TABLE_RULE.match(lines[i + 1]):
            indent = line[: len(line) - len(line.lstrip())]
            header = _cells(line)
            rows = []
            i += 2
            while i < len(lines) and _TABLE_ROW.match(lines[i]):
                rows.append(_cells(lines[i]))
                i += 1
            _blank(out)
            out += _list_table(header, rows, indent)
            out.append("")
            continue
        out.append(line)
        i += 1
    return out


def _blank(out: list[str]) -> None:
    if out and out[-1].strip():
        out.append("")


def _list_table(header: list[str] | None, rows: list[list[str]], indent: str = "") -> list[str]:
    """A ``list-table`` of ``rows`` under ``header`` (None: no header row)."""
    width = len(header) if header else max(len(r) for r in rows)
    out = [f"{indent}.. list-table::", f"{indent}   :header-rows: {1 if header else 0}", ""]
    for row in ([header] if header else []) + rows:
        row = (row + [""] * width)[:width]
        row = [_no_list(c) for c in row]
        out.append(f"{indent}   * - {row[0]}")
        out += [f"{indent}     - {c}" for c in row[1:]]
    return out


_GRID_RULE = re.compile(r"^\s*\+[-=+]+\+\s*$")
_VERBATIM_DIRECTIVES = (".. code", ".. sourcecode", ".. doctest", ".. math", ".. testcode",
                        ".. parsed-literal")


def literal_mask(lines: list[str]) -> list[bool]:
    """For each line, whether it is verbatim text: inside a literal block (the indented
    lines after a paragraph ending in ``::`` or a code/math directive) or a doctest line."""
    mask: list[bool] = []
    block_indent: int | None = None  # indent of the line that opened a literal block
    for line in lines:
        indent = len(line) - len(line.lstrip())
        stripped = line.strip()
        if block_indent is not None and (not stripped or indent > block_indent):
            mask.append(True)
            continue
        block_indent = None
        mask.append(stripped.startswith(">>>"))
        if (stripped.endswith("::") and not stripped.startswith(".. ")) or stripped.startswith(
                _VERBATIM_DIRECTIVES):
            block_indent = indent
    return mask


def _scan_bars(text: str, state: list[str | None]) -> list[int]:
    """Positions of the bars of ``text`` outside inline literals (````x````) and interpreted
    text (```x```) and not escaped; ``state[0]`` carries an open span (``"``"`` or
    ``"`"``) from one line to the next, as inline markup may wrap within a paragraph."""
    bars: list[int] = []
    i = 0
    while i < len(text):
        if text.startswith("``", i) and state[0] != "`":
            state[0] = None if state[0] == "``" else "``"
            i += 2
            continue
        c = text[i]
        if c == "\\" and state[0] is None:
            i += 2
            continue
        if c == "`" and state[0] != "``":
            state[0] = None if state[0] == "`" else "`"
        elif c == "|" and state[0] is None:
            bars.append(i)
        i += 1
    return bars


def escape_bars(lines: list[str]) -> list[str]:
    """Escape ``|`` in running text (``|action|^2``, ``|theta|``): reST would read it as a
    substitution reference. Inline literals (also across lines), verbatim lines
    (:func:`literal_mask`) and grid tables (a paragraph opened by ``+---+``) are left as
    they are."""
    out: list[str] = []
    state: list[str | None] = [None]
    grid = False
    for line, verbatim in zip(lines, literal_mask(lines), strict=True):
        if not line.strip() or verbatim:
            state[0] = None  # inline markup ends with its paragraph
            grid = False
            out.append(line)
            continue
        grid = grid or bool(_GRID_RULE.match(line))
        bars = _scan_bars(line, state)
        if bars and not grid:
            for pos in reversed(bars):
                line = line[:pos] + "\\" + line[pos:]
        out.append(line)
    return out


def _no_list(cell: str) -> str:
    """A cell's text that reST will not read as a bullet or enumerated list ("- x")."""
    if not cell:
        return "\\ "  # an empty cell
    if re.match(r"^([-*+]|\d+[.)])(\s|$)", cell):
        return "\\" + cell
    return cell


def process_docstring(app, what, name, obj, options, lines):
    """``autodoc-process-docstring``: Markdown headings and tables to reST, bars escaped."""
    if any(_HEADING.match(s) or _TABLE_RULE.match(s) for s in lines):
        lines[:] = markdown_to_rest(lines)
    lines[:] = escape_bars(lines)


def _cell_text(text: str) -> list[nodes.Node]:
    """Docutils inline nodes of ``text`` where ````x```` is a literal and ``**x**`` bold
    (the only markup the generated tables use; they are built as nodes, so they read the
    same in reST and MyST pages)."""
    out: list[nodes.Node] = []
    for i, part in enumerate(re.split(r"(``.*?``|\*\*.*?\*\*)", text)):
        if not part:
            continue
        if i % 2 and part.startswith("``"):
            out.append(nodes.literal(part[2:-2], part[2:-2]))
        elif i % 2:
            out.append(nodes.strong(part[2:-2], part[2:-2]))
        else:
            out.append(nodes.Text(part))
    return out


def _table(header: list[str] | None, rows: list[list[str]]) -> nodes.table:
    """A docutils table of ``rows`` (cells as for :func:`_cell_text`) under ``header``."""
    width = len(header) if header else max(len(r) for r in rows)
    group = nodes.tgroup(cols=width)
    group += [nodes.colspec(colwidth=1) for _ in range(width)]

    def row(cells):
        r = nodes.row()
        for c in cells:
            entry = nodes.entry()
            entry += nodes.paragraph("", "", *_cell_text(c))
            r += entry
        return r

    if header:
        group += nodes.thead("", row(header))
    group += nodes.tbody("", *[row(r) for r in rows])
    table = nodes.table("", group)
    table["classes"].append("cdslm-table")
    return table


class EnvSummary(SphinxDirective):
    """``cdslm-env ID``: the env's summary table, from ``gymnasium.make(ID, **options)``
    (``:backend:`` default ``kinematic``: building it needs no rendering or physics)."""

    required_arguments = 1
    option_spec = {"backend": directives.unchanged}

    def run(self):
        import gymnasium as gym

        import cdslm_gym  # noqa: F401  (registers the ids)

        env_id = self.arguments[0]
        spec = gym.spec(env_id)
        env = gym.make(env_id, backend=self.options.get("backend", "kinematic"))
        base = env.unwrapped
        try:
            rows = [
                ("Id", f"``{env_id}``"),
                ("Entry point", f"``{spec.entry_point}``"),
                ("Action Space", f"``{env.action_space}``"),
                ("Observation Space", f"``Box({env.observation_space.shape}, "
                                      f"{env.observation_space.dtype})``"),
                ("Observation slices", _structure(base)),
                ("Episode length", f"``max_episode_steps={spec.max_episode_steps}``"),
                ("Registered kwargs", f"``{spec.kwargs}``" if spec.kwargs else "none"),
                ("Import", f'``gymnasium.make("{env_id}")`` after ``import cdslm_gym``'),
            ]
        finally:
            env.close()
        return [_table(None, [[f"**{k}**", v] for k, v in rows])]


def _structure(env) -> str:
    """``name [a:b]`` for each named observation slice, if the env names them."""
    structure = getattr(env, "observation_structure", None)
    if not structure:
        return "-"
    parts = []
    for name, sl in dict(structure).items():
        if isinstance(sl, slice):
            parts.append(f"``{name}`` [{sl.start}:{sl.stop}]")
        else:
            parts.append(f"``{name}`` {sl}")
    return ", ".join(parts)


class DataclassFields(SphinxDirective):
    """``cdslm-fields module.Class``: the dataclass's fields, their defaults and types."""

    required_arguments = 1

    def run(self):
        module, _, name = self.arguments[0].rpartition(".")
        cls = getattr(importlib.import_module(module), name)
        if not dataclasses.is_dataclass(cls):
            raise self.error(f"{self.arguments[0]} is not a dataclass")
        rows = []
        for f in dataclasses.fields(cls):
            if f.default is not dataclasses.MISSING:
                default = repr(f.default)
            elif f.default_factory is not dataclasses.MISSING:
                default = repr(f.default_factory())
            else:
                default = "(required)"
            kind = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", f.type)
            rows.append([f"``{f.name}``", f"``{default}``", f"``{kind}``"])
        return [_table(["field", "default", "type"], rows)]


def setup(app):
    app.connect("autodoc-process-docstring", process_docstring)
    app.add_directive("cdslm-env", EnvSummary)
    app.add_directive("cdslm-fields", DataclassFields)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
