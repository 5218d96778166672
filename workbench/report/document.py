"""A tiny document model rendered to Markdown and to a self-contained HTML page."""

from __future__ import annotations

import base64
import html
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

from workbench.report.units import Column, as_column, cell


@dataclass
class Document:
    """Blocks: ("h", level, text), ("p", text), ("table", headers, rows), ("code", text),
    ("img", path, caption), ("links", [(text, relative address), ...]), ("bullets", [text,
    ...])."""

    title: str
    blocks: list = field(default_factory=list)

    def h(self, level: int, text: str) -> None:
        self.blocks.append(("h", level, text))

    def p(self, text: str) -> None:
        self.blocks.append(("p", text))

    def table(self, headers: list[str | Column], rows: list[list]) -> None:
        """A table; a header is a string ("boundary [m/s]") or a `units.Column` (a metric's
        header with its unit, the metric's name and its formatter)."""
        self.blocks.append(("table", [as_column(h) for h in headers], rows))

    def bullets(self, items: list[str]) -> None:
        """A list of plain lines."""
        self.blocks.append(("bullets", list(items)))

    def code(self, text: str) -> None:
        self.blocks.append(("code", text))

    def img(self, path: Path, caption: str) -> None:
        self.blocks.append(("img", Path(path), caption))

    def links(self, items: list[tuple[str, str]]) -> None:
        """A list of links (text, address relative to the report's directory)."""
        self.blocks.append(("links", list(items)))

    def toc(self) -> None:
        """A table of contents of the level-2 headings (those after it included)."""
        self.blocks.append(("toc",))

    def headings(self) -> list[str]:
        """The level-2 headings, in order."""
        return [b[2] for b in self.blocks if b[0] == "h" and b[1] == 2]


def anchor(text: str) -> str:
    """The heading's anchor as GitHub writes it: lower case, punctuation dropped, spaces -."""
    return re.sub(r"[^\w\- ]", "", text.lower()).replace(" ", "-")


def _cells(headers: list[Column], rows: list[list]) -> tuple[list[list[str]], list[bool]]:
    """The texts of a table's cells and, per column, whether it holds numbers (right-aligned)."""
    texts, numeric = [], [False] * len(headers)
    for r in rows:
        line = []
        for j, (v, col) in enumerate(zip(r, headers)):
            text, is_num = cell(v, col)
            numeric[j] |= is_num
            line.append(text)
        texts.append(line)
    return texts, numeric


def _footnote(headers: list[Column]) -> str:
    """The metric names behind the columns whose header is not the name itself."""
    named = [f"{c.label} = `{c.key}`" for c in headers if c.key and c.key != c.label]
    return ("Columns: " + "; ".join(named) + ".") if named else ""


def _markdown_table(headers: list[Column], rows: list[list]) -> list[str]:
    texts, numeric = _cells(headers, rows)
    out = ["| " + " | ".join(c.label for c in headers) + " |",
           "|" + "|".join("---:" if n else "---" for n in numeric) + "|"]
    out += ["| " + " | ".join(t.replace("|", "\\|") for t in line) + " |" for line in texts]
    note = _footnote(headers)
    return out + ([""] + [note] if note else []) + [""]


def to_markdown(doc: Document, base: Path) -> str:
    """Markdown with images referenced relative to `base` (the report's directory)."""
    out = [f"# {doc.title}", ""]
    for b in doc.blocks:
        if b[0] == "h":
            out += ["#" * b[1] + " " + b[2], ""]
        elif b[0] == "p":
            out += [b[1], ""]
        elif b[0] == "code":
            out += ["```", b[1].rstrip("\n"), "```", ""]
        elif b[0] == "table":
            out += _markdown_table(b[1], b[2])
        elif b[0] == "img":
            rel = Path(os.path.relpath(b[1], base)).as_posix()
            out += [f"![{b[2]}]({rel})", "", f"*{b[2]}*", ""]
        elif b[0] == "toc":
            out += [f"- [{h}](#{anchor(h)})" for h in doc.headings()] + [""]
        elif b[0] == "links":
            out += [f"- [{text}]({href})" for text, href in b[1]] + [""]
        elif b[0] == "bullets":
            out += [f"- {text}" for text in b[1]] + [""]
    return "\n".join(out)


CSS = """
body { font-family: system-ui, sans-serif; max-width: 1200px; margin: 2em auto; padding: 0 1em;
       color: #222; }
div.scroll { overflow-x: auto; max-width: 100%; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em; font-size: 0.85em; }
th, td { border: 1px solid #ccc; padding: 2px 6px; text-align: left; }
th.num, td.num { text-align: right; font-variant-numeric: tabular-nums; }
th { background: #f0f0f0; cursor: pointer; } th[aria-sort] { background: #dde6f0; }
pre { background: #f6f6f6; padding: 0.8em; overflow-x: auto; font-size: 0.85em; }
figure { margin: 1em 0; } img { max-width: 100%; } figcaption { font-style: italic; }
"""


#: click a header to sort its table by that column (numbers by value, text alphabetically);
#: click again to reverse. Inline, nothing fetched.
SORT_JS = """
document.querySelectorAll("div.scroll table th").forEach(function (th) {
  th.addEventListener("click", function () {
    var table = th.closest("table"), col = Array.prototype.indexOf.call(th.parentNode.children, th);
    var asc = th.getAttribute("aria-sort") !== "ascending";
    table.querySelectorAll("th").forEach(function (h) { h.removeAttribute("aria-sort"); });
    th.setAttribute("aria-sort", asc ? "ascending" : "descending");
    var body = table.tBodies[0], rows = Array.prototype.slice.call(body.rows);
    function key(r) {
      var c = r.cells[col]; if (!c) return "";
      var v = c.getAttribute("data-v"); return v === null ? c.textContent : parseFloat(v);
    }
    rows.sort(function (a, b) {
      var x = key(a), y = key(b), d;
      if (typeof x === "number" && typeof y === "number") d = x - y;
      else if (typeof x === "number") d = -1; else if (typeof y === "number") d = 1;
      else d = String(x).localeCompare(String(y));
      return asc ? d : -d;
    });
    rows.forEach(function (r) { body.appendChild(r); });
  });
});
"""


def _html_table(headers: list[Column], rows: list[list]) -> str:
    """A sortable table in its own scrolling box: numeric cells right-aligned, with their
    full value in data-v (for sorting); a metric's name as its header's title."""
    e = html.escape
    texts, numeric = _cells(headers, rows)
    head = "".join(
        "<th" + (" class='num'" if n else "") + (f" title='{e(c.key)}'" if c.key else "")
        + f">{e(c.label)}</th>" for c, n in zip(headers, numeric))
    out = [f"<div class='scroll'><table><thead><tr>{head}</tr></thead><tbody>"]
    for r, line in zip(rows, texts):
        tds = []
        for v, t in zip(r, line):
            if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v):
                tds.append(f"<td class='num' data-v='{float(v)!r}'>{e(t)}</td>")
            else:
                tds.append(f"<td>{e(t)}</td>")
        out.append("<tr>" + "".join(tds) + "</tr>")
    out.append("</tbody></table></div>")
    return "\n".join(out)


def to_html(doc: Document) -> str:
    """A single HTML page; images are embedded as base64 PNG data."""
    e = html.escape
    out = ["<!DOCTYPE html>", "<html><head><meta charset='utf-8'>",
           f"<title>{e(doc.title)}</title><style>{CSS}</style></head><body>",
           f"<h1>{e(doc.title)}</h1>"]
    for b in doc.blocks:
        if b[0] == "h":
            out.append(f"<h{b[1]} id='{e(anchor(b[2]))}'>{e(b[2])}</h{b[1]}>")
        elif b[0] == "toc":
            out.append("<nav><ul>" + "".join(f"<li><a href='#{e(anchor(h))}'>{e(h)}</a></li>"
                                             for h in doc.headings()) + "</ul></nav>")
        elif b[0] == "p":
            out.append(f"<p>{e(b[1])}</p>")
        elif b[0] == "links":
            out.append("<ul class='links'>" + "".join(
                f"<li><a href='{e(href)}'>{e(text)}</a></li>" for text, href in b[1]) + "</ul>")
        elif b[0] == "bullets":
            out.append("<ul>" + "".join(f"<li>{e(text)}</li>" for text in b[1]) + "</ul>")
        elif b[0] == "code":
            out.append(f"<pre>{e(b[1])}</pre>")
        elif b[0] == "table":
            out.append(_html_table(b[1], b[2]))
        elif b[0] == "img":
            data = base64.b64encode(b[1].read_bytes()).decode()
            out.append(f"<figure><img alt='{e(b[2])}' src='data:image/png;base64,{data}'>"
                       f"<figcaption>{e(b[2])}</figcaption></figure>")
    out.append(f"<script>{SORT_JS}</script>")
    out.append("</body></html>")
    return "\n".join(out)
