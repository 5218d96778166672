"""A tiny document model rendered to Markdown and to a self-contained HTML page."""

from __future__ import annotations

import base64
import html
import os
import re
from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class Document:
    """Blocks: ("h", level, text), ("p", text), ("table", headers, rows), ("code", text),
    ("img", path, caption)."""

    title: str
    blocks: list = field(default_factory=list)

    def h(self, level: int, text: str) -> None:
        self.blocks.append(("h", level, text))

    def p(self, text: str) -> None:
        self.blocks.append(("p", text))

    def table(self, headers: list[str], rows: list[list]) -> None:
        self.blocks.append(("table", headers, rows))

    def code(self, text: str) -> None:
        self.blocks.append(("code", text))

    def img(self, path: Path, caption: str) -> None:
        self.blocks.append(("img", Path(path), caption))

    def toc(self) -> None:
        """A table of contents of the level-2 headings (those after it included)."""
        self.blocks.append(("toc",))

    def headings(self) -> list[str]:
        """The level-2 headings, in order."""
        return [b[2] for b in self.blocks if b[0] == "h" and b[1] == 2]


def anchor(text: str) -> str:
    """The heading's anchor as GitHub writes it: lower case, punctuation dropped, spaces -."""
    return re.sub(r"[^\w\- ]", "", text.lower()).replace(" ", "-")


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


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
            headers, rows = b[1], b[2]
            out.append("| " + " | ".join(headers) + " |")
            out.append("|" + "|".join("---" for _ in headers) + "|")
            for r in rows:
                out.append("| " + " | ".join(_cell(v).replace("|", "\\|") for v in r) + " |")
            out.append("")
        elif b[0] == "img":
            rel = Path(os.path.relpath(b[1], base)).as_posix()
            out += [f"![{b[2]}]({rel})", "", f"*{b[2]}*", ""]
        elif b[0] == "toc":
            out += [f"- [{h}](#{anchor(h)})" for h in doc.headings()] + [""]
    return "\n".join(out)


CSS = """
body { font-family: system-ui, sans-serif; max-width: 1200px; margin: 2em auto; padding: 0 1em;
       color: #222; }
div.scroll { overflow-x: auto; max-width: 100%; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em; font-size: 0.85em; }
th, td { border: 1px solid #ccc; padding: 2px 6px; text-align: right; }
th { background: #f0f0f0; } td:first-child, th:first-child { text-align: left; }
pre { background: #f6f6f6; padding: 0.8em; overflow-x: auto; font-size: 0.85em; }
figure { margin: 1em 0; } img { max-width: 100%; } figcaption { font-style: italic; }
"""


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
        elif b[0] == "code":
            out.append(f"<pre>{e(b[1])}</pre>")
        elif b[0] == "table":
            out.append("<div class='scroll'><table><tr>"
                       + "".join(f"<th>{e(h)}</th>" for h in b[1]) + "</tr>")
            for r in b[2]:
                out.append("<tr>" + "".join(f"<td>{e(_cell(v))}</td>" for v in r) + "</tr>")
            out.append("</table></div>")
        elif b[0] == "img":
            data = base64.b64encode(b[1].read_bytes()).decode()
            out.append(f"<figure><img alt='{e(b[2])}' src='data:image/png;base64,{data}'>"
                       f"<figcaption>{e(b[2])}</figcaption></figure>")
    out.append("</body></html>")
    return "\n".join(out)
