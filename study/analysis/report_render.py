"""The report's document model (`Block`) and its two renderings: `report.md` (figures written as
PNGs beside it) and one self-contained `report.html` (figures base64-embedded).
"""

from __future__ import annotations

import base64
import html
import os
from dataclasses import dataclass
from pathlib import Path

from study.analysis import apa
from study.outputs import atomic_write


@dataclass
class Block:
    """One piece of the report: heading, para, table, image, code or rrd list."""

    kind: str
    text: str = ""
    level: int = 2
    headers: list[str] | None = None
    rows: list[list[str]] | None = None
    png: bytes | None = None
    name: str = ""


def render_markdown(title: str, blocks: list[Block], fig_dir: str, out: Path) -> str:
    """The report as markdown; figures are written as PNGs under out/fig_dir."""
    lines = [f"# {title}", ""]
    for b in blocks:
        if b.kind == "heading":
            lines += ["#" * b.level + " " + b.text, ""]
        elif b.kind == "para":
            lines += [b.text, ""]
        elif b.kind == "table":
            lines += [apa.markdown_table(b.headers or [], b.rows or []), ""]
        elif b.kind == "rrd":
            rows = [r[:4] + [f"[{r[4]}]({_rel(r[5], out)})", f"`rerun {r[5]}`"]
                    for r in (b.rows or [])]
            lines += [apa.markdown_table(b.headers or [], rows), ""]
        elif b.kind == "image" and b.png is not None:
            (out / fig_dir).mkdir(parents=True, exist_ok=True)
            atomic_write(out / fig_dir / b.name, b.png)
            lines += [f"![{b.text}]({fig_dir}/{b.name})", "", f"*{b.text}*", ""]
    return "\n".join(lines)


def _rel(path: str, out: Path) -> str:
    """A link to `path` relative to the output folder (a file:// URI across drives)."""
    try:
        return Path(os.path.relpath(Path(path).resolve(), out.resolve())).as_posix()
    except ValueError:
        return Path(path).resolve().as_uri()


CSS = """body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;max-width:1080px;
margin:24px auto;padding:0 16px;color:#222;line-height:1.45}
h1{font-size:1.6em;border-bottom:2px solid #444}h2{margin-top:1.6em;border-bottom:1px solid #ccc}
table{border-collapse:collapse;margin:8px 0 14px;font-size:.9em}
th,td{border:1px solid #ccc;padding:3px 8px;text-align:left}th{background:#f2f2f2}
code{background:#f5f5f5;padding:1px 4px;border-radius:3px}
figure{margin:10px 0}figcaption{font-size:.85em;color:#555}img{max-width:100%}"""


def _html_table(headers: list[str], rows: list[list[str]], raw: bool = False) -> str:
    """An HTML table; cells are escaped unless `raw`."""
    esc = (lambda s: s) if raw else html.escape
    head = "".join(f"<th>{html.escape(h)}</th>" for h in headers)
    body = "".join("<tr>" + "".join(f"<td>{esc(c)}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def render_html(title: str, blocks: list[Block], out: Path) -> str:
    """The report as one self-contained HTML page (figures base64-embedded)."""
    parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
             f"<title>{html.escape(title)}</title><style>{CSS}</style></head><body>",
             f"<h1>{html.escape(title)}</h1>"]
    for b in blocks:
        if b.kind == "heading":
            parts.append(f"<h{b.level}>{html.escape(b.text)}</h{b.level}>")
        elif b.kind == "para":
            parts.append(f"<p>{html.escape(b.text)}</p>")
        elif b.kind == "table":
            parts.append(_html_table(b.headers or [], b.rows or []))
        elif b.kind == "rrd":
            rows = [[html.escape(c) for c in r[:4]]
                    + [f"<a href='{html.escape(_rel(r[5], out))}'>{html.escape(r[4])}</a>",
                       f"<code>rerun {html.escape(r[5])}</code>"] for r in (b.rows or [])]
            parts.append(_html_table(b.headers or [], rows, raw=True))
        elif b.kind == "image" and b.png is not None:
            data = base64.b64encode(b.png).decode("ascii")
            parts.append(f"<figure><img alt='{html.escape(b.text)}' "
                         f"src='data:image/png;base64,{data}'><figcaption>"
                         f"{html.escape(b.text)}</figcaption></figure>")
    parts.append("</body></html>")
    return "\n".join(parts)
