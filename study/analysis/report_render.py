"""The report's document model (`Block`) and its two renderings: `report.md` (figures written
beside it as SVG and 300-dpi PNG, the markdown showing the PNG and linking the SVG) and one
self-contained `report.html` (figures embedded as SVG data URIs).

Tables and figures are numbered in order (`number_blocks`: "Table 1.", "Figure 1."), each with
its number and italic caption above it and an APA-style "Note." below it where it has one; the
HTML tables have APA rules (a rule above and below the table and one under the header, no
vertical lines).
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
    """One piece of the report: heading, para, table, image, code or rrd list. A table, rrd list
    or image has a `caption` and may have a `note`; `label` is its number ("Table 2.", set by
    :func:`number_blocks`). An image has `png` (its file `name`) and `svg` (the same name with
    .svg)."""

    kind: str
    text: str = ""
    level: int = 2
    headers: list[str] | None = None
    rows: list[list[str]] | None = None
    png: bytes | None = None
    name: str = ""
    svg: bytes | None = None
    caption: str = ""
    note: str = ""
    label: str = ""


def svg_name(name: str) -> str:
    """The SVG file beside a figure's PNG."""
    return str(Path(name).with_suffix(".svg"))


def _starred(rows: list[list[str]] | None) -> bool:
    """Whether a table marks a significant p with stars (apa.posthoc_rows)."""
    return any(c.endswith(" *") for r in rows or [] for c in r)


def number_blocks(blocks: list[Block]) -> list[Block]:
    """Number the tables ("Table 1.") and figures ("Figure 1.") in order. A table or figure
    without a caption takes the text of the heading above it; a starred table without a note
    gets the note of the single star (significant after adjustment at α = .05)."""
    tables = figures = 0
    heading = ""
    for b in blocks:
        if b.kind == "heading":
            heading = b.text
        elif b.kind in ("table", "rrd"):
            tables += 1
            b.label, b.caption = f"Table {tables}.", b.caption or heading
            if not b.note and _starred(b.rows):
                b.note = "* adjusted p < .05."
        elif b.kind == "image" and b.png is not None:
            figures += 1
            b.label, b.caption = f"Figure {figures}.", b.caption or heading
    return blocks


def _md_label(b: Block) -> list[str]:
    return [f"**{b.label}** *{b.caption}*", ""] if b.label else []


def _md_note(note: str) -> list[str]:
    return [f"*Note.* {note}", ""] if note else []


def render_markdown(title: str, blocks: list[Block], fig_dir: str, out: Path) -> str:
    """The report as markdown; figures are written as SVG and PNG under out/fig_dir."""
    return "\n".join([f"# {title}", "", *markdown_lines(blocks, fig_dir, out)])


def markdown_lines(blocks: list[Block], fig_dir: str, out: Path) -> list[str]:
    """The blocks as markdown lines, each block followed by a blank line; figures are written as
    SVG and PNG under out/fig_dir, rrd links are relative to `out`."""
    lines: list[str] = []
    for b in blocks:
        if b.kind == "heading":
            lines += ["#" * b.level + " " + b.text, ""]
        elif b.kind == "para":
            lines += [b.text, ""]
        elif b.kind == "table":
            lines += [*_md_label(b), apa.markdown_table(b.headers or [], b.rows or []), "", *_md_note(b.note)]
        elif b.kind == "rrd":
            rows = [r[:4] + [f"[{r[4]}]({_rel(r[5], out)})", f"`rerun {r[5]}`"]
                    for r in (b.rows or [])]
            lines += [*_md_label(b), apa.markdown_table(b.headers or [], rows), "", *_md_note(b.note)]
        elif b.kind == "image" and b.png is not None:
            (out / fig_dir).mkdir(parents=True, exist_ok=True)
            atomic_write(out / fig_dir / b.name, b.png)
            vector = ""
            if b.svg is not None:
                atomic_write(out / fig_dir / svg_name(b.name), b.svg)
                vector = f" Vector version: [{svg_name(b.name)}]({fig_dir}/{svg_name(b.name)})."
            lines += [*_md_label(b), f"![{b.caption or b.text}]({fig_dir}/{b.name})", "",
                      *_md_note((b.note + vector).strip())]
    return lines


def _rel(path: str, out: Path) -> str:
    """A link to `path` relative to the output folder (a file:// URI across drives)."""
    try:
        return Path(os.path.relpath(Path(path).resolve(), out.resolve())).as_posix()
    except ValueError:
        return Path(path).resolve().as_uri()


CSS = """body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;max-width:1080px;
margin:24px auto;padding:0 16px;color:#222;line-height:1.45}
h1{font-size:1.6em;border-bottom:2px solid #444}h2{margin-top:1.6em;border-bottom:1px solid #ccc}
table{border-collapse:collapse;margin:6px 0 4px;font-size:.9em;border-top:2px solid #000;
border-bottom:2px solid #000}
caption{caption-side:top;text-align:left;padding:0 0 6px;font-size:1em}
th,td{border:none;padding:3px 10px;text-align:left;vertical-align:top}
thead th{border-bottom:1px solid #000;font-weight:normal}
.note{font-size:.85em;margin:2px 0 18px}
code{background:#f5f5f5;padding:1px 4px;border-radius:3px}
figure{margin:14px 0}figure img{max-width:100%;display:block;margin:6px 0}
figcaption{font-size:1em}"""


def _label_html(b: Block) -> str:
    """The number (bold) over the italic caption, APA style."""
    return f"<b>{html.escape(b.label)}</b><br><i>{html.escape(b.caption)}</i>" if b.label else ""


def _note_html(note: str) -> str:
    return f"<p class='note'><i>Note.</i> {html.escape(note)}</p>" if note else ""


def _html_table(headers: list[str], rows: list[list[str]], raw: bool = False, block: Block | None = None) -> str:
    """An HTML table with its caption and note; cells are escaped unless `raw`."""
    esc = (lambda s: s) if raw else html.escape
    head = "".join(f"<th>{html.escape(h)}</th>" for h in headers)
    body = "".join("<tr>" + "".join(f"<td>{esc(c)}</td>" for c in r) + "</tr>" for r in rows)
    caption = f"<caption>{_label_html(block)}</caption>" if block is not None and block.label else ""
    note = _note_html(block.note) if block is not None else ""
    return f"<table>{caption}<thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>{note}"


def _figure_html(b: Block) -> str:
    """A figure: number and caption above, the SVG (or the PNG without one) embedded, the note below."""
    kind, data = ("svg+xml", b.svg) if b.svg is not None else ("png", b.png or b"")
    src = f"data:image/{kind};base64,{base64.b64encode(data).decode('ascii')}"
    alt = html.escape(b.caption or b.text)
    caption = f"<figcaption>{_label_html(b)}</figcaption>" if b.label else ""
    return f"<figure>{caption}<img alt='{alt}' src='{src}'>{_note_html(b.note)}</figure>"


def render_html(title: str, blocks: list[Block], out: Path) -> str:
    """The report as one self-contained HTML page (figures embedded as data URIs)."""
    parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
             f"<title>{html.escape(title)}</title><style>{CSS}</style></head><body>",
             f"<h1>{html.escape(title)}</h1>"]
    for b in blocks:
        if b.kind == "heading":
            parts.append(f"<h{b.level}>{html.escape(b.text)}</h{b.level}>")
        elif b.kind == "para":
            parts.append(f"<p>{html.escape(b.text)}</p>")
        elif b.kind == "table":
            parts.append(_html_table(b.headers or [], b.rows or [], block=b))
        elif b.kind == "rrd":
            rows = [[html.escape(c) for c in r[:4]]
                    + [f"<a href='{html.escape(_rel(r[5], out))}'>{html.escape(r[4])}</a>",
                       f"<code>rerun {html.escape(r[5])}</code>"] for r in (b.rows or [])]
            parts.append(_html_table(b.headers or [], rows, raw=True, block=b))
        elif b.kind == "image" and b.png is not None:
            parts.append(_figure_html(b))
    parts.append("</body></html>")
    return "\n".join(parts)
