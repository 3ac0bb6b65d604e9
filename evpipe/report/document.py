"""One list of blocks rendered twice: `report.md` and a self-contained, offline `index.html`."""

from __future__ import annotations

from dataclasses import dataclass
from html import escape

from evpipe.report.data import Table
from evpipe.report.labels import fmt


@dataclass
class Heading:
    level: int
    text: str
    anchor: str = ""


@dataclass
class Para:
    text: str


@dataclass
class Code:
    text: str
    language: str
    summary: str  # shown as the collapsible title in HTML


@dataclass
class FigureRef:
    name: str  # file stem: name.png (and name.svg) sit next to the report
    caption: str
    svg: bool = True  # an SVG copy is written too


def _cells(table: Table) -> tuple[list[str], list[list[str]]]:
    frame = table.frame
    if table.vertical and len(frame) == 1:
        return ["field", "value"], [[str(c), fmt(v)] for c, v in frame.iloc[0].items()]
    return [str(c) for c in frame.columns], [[fmt(v) for v in row] for row in frame.itertuples(
        index=False, name=None)]


def _md_table(table: Table) -> str:
    head, rows = _cells(table)

    def line(cells):
        return "| " + " | ".join(c.replace("|", "\\|").replace("\n", " ") for c in cells) + " |"

    out = [f"### {table.title}", "", line(head), "|" + "|".join("---" for _ in head) + "|",
           *map(line, rows)]
    if table.sql:
        out += ["", "SQL:", "", "```sql", table.sql, "```"]
    return "\n".join(out)


def markdown(blocks: list) -> str:
    """report.md: GitHub-flavoured Markdown with the figures as relative links."""
    parts = []
    for b in blocks:
        if isinstance(b, Heading):
            parts.append("#" * b.level + " " + b.text)
        elif isinstance(b, Para):
            parts.append(b.text)
        elif isinstance(b, Table):
            parts.append(_md_table(b))
        elif isinstance(b, Code):
            parts.append(f"```{b.language}\n{b.text.rstrip()}\n```")
        elif isinstance(b, FigureRef):
            link = f" ([SVG]({b.name}.svg))" if b.svg else ""
            parts.append(f"![{b.caption}]({b.name}.png)\n\n*{b.caption}*{link}")
    return "\n\n".join(parts) + "\n"


CSS = """
body { font-family: system-ui, sans-serif; max-width: 1200px; margin: 1em auto; padding: 0 1em;
       color: #222; line-height: 1.4; }
.table { max-width: 100%; max-height: 36em; overflow: auto; margin: 0.5em 0;
         border: 1px solid #ddd; }
table { border-collapse: collapse; font-size: 0.85em; }
th, td { border: 1px solid #ccc; padding: 2px 6px; text-align: right; vertical-align: top; }
th { background: #f0f0f0; position: sticky; top: 0; max-width: 12em; overflow-wrap: break-word; }
td { max-width: 28em; overflow-wrap: break-word; }
td:first-child, th:first-child { text-align: left; }
figure { margin: 1em 0; }
figure img { max-width: 100%; border: 1px solid #eee; }
pre { background: #f7f7f7; padding: 0.5em; overflow-x: auto; font-size: 0.8em; }
nav li { display: inline; margin-right: 1em; }
"""


def _html_table(table: Table) -> str:
    head, rows = _cells(table)
    th = "".join(f"<th>{escape(c)}</th>" for c in head)
    body = "".join("<tr>" + "".join(f"<td>{escape(c)}</td>" for c in r) + "</tr>" for r in rows)
    sql = (f"<details><summary>SQL</summary><pre>{escape(table.sql)}</pre></details>"
           if table.sql else "")
    title = f'<h3 id="{escape(table.anchor)}">{escape(table.title)}</h3>'
    return (f'{title}<div class="table"><table><thead><tr>{th}</tr></thead><tbody>{body}'
            f"</tbody></table></div>{sql}")


def _html_block(b) -> str:
    if isinstance(b, Heading):
        anchor = f' id="{escape(b.anchor)}"' if b.anchor else ""
        return f"<h{b.level}{anchor}>{escape(b.text)}</h{b.level}>"
    if isinstance(b, Para):
        return f"<p>{escape(b.text)}</p>"
    if isinstance(b, Table):
        return _html_table(b)
    if isinstance(b, Code):
        summary = f"<summary>{escape(b.summary)}</summary>"
        return f"<details>{summary}<pre>{escape(b.text)}</pre></details>"
    if isinstance(b, FigureRef):
        png, svg = escape(b.name + ".png"), escape(b.name + ".svg")
        target = svg if b.svg else png
        caption = escape(b.caption) + (f' (<a href="{svg}">SVG</a>)' if b.svg else "")
        return (f'<figure><a href="{target}"><img src="{png}" alt="{escape(b.caption)}"></a>'
                f"<figcaption>{caption}</figcaption></figure>")
    raise TypeError(f"unknown report block {type(b).__name__}")


def html(title: str, blocks: list) -> str:
    """index.html: inline CSS, no scripts, figures as relative links; opens offline."""
    nav = "".join(
        f'<li><a href="#{escape(b.anchor)}">{escape(b.text)}</a></li>'
        for b in blocks
        if isinstance(b, Heading) and b.level == 2 and b.anchor
    )
    body = "\n".join(_html_block(b) for b in blocks)
    return (
        f'<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        f"<title>{escape(title)}</title>\n<style>{CSS}</style>\n</head>\n<body>\n"
        f"<nav><ul>{nav}</ul></nav>\n{body}\n</body>\n</html>\n"
    )
