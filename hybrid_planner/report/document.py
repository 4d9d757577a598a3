"""A tiny document model rendered to Markdown and to self-contained HTML.

Reports are built once as a list of blocks, so the Markdown and HTML versions say the same.
"""

from __future__ import annotations

import html
import re
from dataclasses import dataclass, field


@dataclass
class Heading:
    text: str
    level: int = 2


@dataclass
class Para:
    text: str
    tone: str = ""
    """'' / 'ok' / 'bad': HTML colours the paragraph."""


@dataclass
class Table:
    header: list[str]
    rows: list[list[str]]
    bad_rows: set[int] = field(default_factory=set)
    """Row indices shown as failures."""


@dataclass
class Figure:
    name: str
    """File name stem (the SVG is written as NAME.svg beside report.md)."""
    svg: str
    """The SVG text (or, until `Document.settle`, a figure a worker is drawing)."""
    caption: str
    interactive: bool = False
    """HTML: zoom with the wheel, pan by dragging, double-click to reset (inline script)."""


@dataclass
class Details:
    """Collapsed in HTML (a <details> element), shown in full in Markdown."""

    summary: str
    block: Table


@dataclass
class Document:
    title: str
    blocks: list = field(default_factory=list)

    def add(self, *blocks) -> None:
        self.blocks.extend(blocks)

    def figures(self) -> list[Figure]:
        return [b for b in self.blocks if isinstance(b, Figure)]

    def settle(self) -> Document:
        """Wait for the figures drawn elsewhere (sidework.py) and keep their text."""
        for fig in self.figures():
            if not isinstance(fig.svg, str):
                fig.svg = fig.svg.result()
        return self

    def markdown(self) -> str:
        out = [f"# {self.title}", ""]
        for b in self.blocks:
            if isinstance(b, Heading):
                out += ["#" * b.level + " " + b.text, ""]
            elif isinstance(b, Para):
                out += [b.text, ""]
            elif isinstance(b, Details):
                out += [f"*{b.summary}*", ""]
                out += Document("", [b.block]).markdown().splitlines()[2:] + [""]
            elif isinstance(b, Table):
                out.append("| " + " | ".join(b.header) + " |")
                out.append("|" + "|".join("---" for _ in b.header) + "|")
                out += ["| " + " | ".join(c.replace("|", "\\|") for c in row) + " |"
                        for row in b.rows]
                out.append("")
            elif isinstance(b, Figure):
                out += [f"![{b.caption}]({b.name}.svg)", "", f"*{b.caption}*", ""]
        return "\n".join(out)

    def html(self) -> str:
        esc = html.escape
        body = [f"<h1>{esc(self.title)}</h1>"]
        for b in self.blocks:
            if isinstance(b, Heading):
                body.append(f"<h{b.level}>{esc(b.text)}</h{b.level}>")
            elif isinstance(b, Para):
                cls = f' class="{b.tone}"' if b.tone else ""
                body.append(f"<p{cls}>{_inline(b.text)}</p>")
            elif isinstance(b, Table):
                rows = ["<tr>" + "".join(f"<th>{esc(h)}</th>" for h in b.header) + "</tr>"]
                for i, row in enumerate(b.rows):
                    cls = ' class="bad"' if i in b.bad_rows else ""
                    rows.append(f"<tr{cls}>" + "".join(f"<td>{_inline(c)}</td>" for c in row)
                                + "</tr>")
                body.append('<div class="wide"><table>' + "".join(rows) + "</table></div>")
            elif isinstance(b, Details):
                inner = Document("", [b.block]).html()
                table = inner[inner.index("<table>"):inner.index("</table>") + len("</table>")]
                body.append(f"<details><summary>{esc(b.summary)}</summary>{table}</details>")
            elif isinstance(b, Figure):
                cls = ' class="zoom"' if b.interactive else ""
                hint = (" Scroll to zoom, drag to pan, double-click to reset; hover a waypoint "
                        "for its data." if b.interactive else "")
                body.append(f'<figure id="{esc(b.name)}"{cls}>{b.svg}<figcaption>{esc(b.caption)}'
                            f"{hint}</figcaption></figure>")
        script = _ZOOM if any(isinstance(b, Figure) and b.interactive for b in self.blocks) else ""
        return _PAGE.format(title=esc(self.title), body="\n".join(body) + script)


_LINK = re.compile(r"\[([^\]]+)\]\(([^)\s]+)\)")


def _inline(text: str) -> str:
    """Markdown **bold**, `code` and [text](relative link) to HTML (the marks reports use)."""
    out = _LINK.sub(lambda m: f'<a href="{m.group(2)}">{m.group(1)}</a>', html.escape(text))
    parts = out.split("**")
    out = "".join(f"<b>{p}</b>" if i % 2 else p for i, p in enumerate(parts))
    parts = out.split("`")
    return "".join(f"<code>{p}</code>" if i % 2 else p for i, p in enumerate(parts))


_ZOOM = """
<script>
document.querySelectorAll('figure.zoom svg').forEach(function (svg) {
  var vb = svg.viewBox.baseVal, home = [vb.x, vb.y, vb.width, vb.height], drag = null;
  function at(e) {
    var r = svg.getBoundingClientRect();
    return [vb.x + (e.clientX - r.left) / r.width * vb.width,
            vb.y + (e.clientY - r.top) / r.height * vb.height];
  }
  svg.addEventListener('wheel', function (e) {
    e.preventDefault();
    var p = at(e), k = e.deltaY < 0 ? 0.8 : 1.25;
    vb.x = p[0] - (p[0] - vb.x) * k; vb.y = p[1] - (p[1] - vb.y) * k;
    vb.width *= k; vb.height *= k;
  }, {passive: false});
  svg.addEventListener('mousedown', function (e) { drag = [e.clientX, e.clientY]; e.preventDefault(); });
  window.addEventListener('mouseup', function () { drag = null; });
  svg.addEventListener('mousemove', function (e) {
    if (!drag) return;
    var r = svg.getBoundingClientRect();
    vb.x -= (e.clientX - drag[0]) / r.width * vb.width;
    vb.y -= (e.clientY - drag[1]) / r.height * vb.height;
    drag = [e.clientX, e.clientY];
  });
  svg.addEventListener('dblclick', function () {
    vb.x = home[0]; vb.y = home[1]; vb.width = home[2]; vb.height = home[3];
  });
});
</script>
"""

_PAGE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{title}</title>
<style>
body {{ font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 1.5em auto;
       max-width: 84em; padding: 0 1em; color: #222; line-height: 1.4; }}
h1 {{ font-size: 1.5em; margin-bottom: .3em; }}
h2 {{ font-size: 1.2em; border-bottom: 1px solid #ddd; margin-top: 1.6em; }}
table {{ border-collapse: collapse; margin: .5em 0; font-size: .85em; max-width: 100%; }}
th, td {{ border: 1px solid #ccc; padding: .2em .5em; text-align: right; }}
td {{ white-space: nowrap; }}
.wide {{ overflow-x: auto; max-width: 100%; }}
th {{ background: #f3f3f3; }}
td:first-child, th:first-child {{ text-align: left; }}
tr.bad td {{ background: #fde8e8; }}
p.ok {{ background: #e8f6e8; padding: .4em .8em; border-left: 4px solid #2a2; }}
p.bad {{ background: #fde8e8; padding: .4em .8em; border-left: 4px solid #c22; }}
figure {{ display: block; margin: .8em 0; }}
figure svg {{ width: 100%; height: auto; }}
figure#map svg {{ max-width: 56em; display: block; margin: 0 auto; }}
figure.zoom svg {{ cursor: grab; border: 1px solid #ddd; }}
figure.zoom g.wp {{ pointer-events: all; }}
figure.zoom g.wp:hover path {{ stroke: #000; stroke-width: 1.5; }}
@media print {{ figure.zoom svg {{ border: none; }} }}
figcaption {{ font-size: .85em; color: #555; }}
details {{ margin: .4em 0; }} summary {{ cursor: pointer; color: #345; }}
code {{ background: #f5f5f5; padding: 0 .2em; }}
</style></head>
<body>
{body}
</body></html>
"""
