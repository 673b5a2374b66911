"""A small, dependency-free HTML report: sections of text, tables and figures."""

from __future__ import annotations

import html
import os
from dataclasses import KW_ONLY, dataclass, field
from pathlib import Path

from .._atomic import atomic_write

__all__ = ["Report"]

_STYLE = """
body { font-family: system-ui, sans-serif; max-width: 1100px; margin: 2em auto; color: #222; }
h1 { font-size: 1.6em; } h2 { font-size: 1.25em; border-bottom: 1px solid #ccc; margin-top: 2em; }
table { border-collapse: collapse; font-size: 0.85em; margin: 1em 0; }
th, td { border: 1px solid #ccc; padding: 3px 8px; text-align: right; }
th { background: #f3f3f3; } td:first-child, th:first-child { text-align: left; }
figure { margin: 1em 0; } figure img { max-width: 100%; } figcaption { font-size: 0.85em; color: #555; }
p.note { font-size: 0.9em; color: #444; }
"""


@dataclass
class Report:
    """An HTML page built section by section.

    Figures are referenced by paths relative to the page, so the report folder
    can be moved or archived as a whole.
    """

    title: str
    _: KW_ONLY
    parts: list[str] = field(default_factory=list)

    def section(self, title: str, *, text: str = "") -> Report:
        self.parts.append(f"<h2>{html.escape(title)}</h2>")
        if text:
            self.paragraph(text)
        return self

    def paragraph(self, text: str, *, css: str = "") -> Report:
        cls = f' class="{css}"' if css else ""
        self.parts.append(f"<p{cls}>{html.escape(text)}</p>")
        return self

    def figure(self, src: str, *, caption: str = "") -> Report:
        self.parts.append(
            f'<figure><img src="{html.escape(src)}" alt="{html.escape(caption)}">'
            f"<figcaption>{html.escape(caption)}</figcaption></figure>"
        )
        return self

    def table(self, header: list[str], rows: list[list]) -> Report:
        def cell(v):
            if isinstance(v, float):
                return f"{v:.4g}"
            return html.escape(str(v))

        head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
        body = "".join("<tr>" + "".join(f"<td>{cell(v)}</td>" for v in r) + "</tr>" for r in rows)
        self.parts.append(f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>")
        return self

    def render(self) -> str:
        return (
            f'<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">'
            f"<title>{html.escape(self.title)}</title><style>{_STYLE}</style></head><body>"
            f"<h1>{html.escape(self.title)}</h1>{''.join(self.parts)}</body></html>\n"
        )

    def write(self, path: str | os.PathLike) -> Path:
        path = Path(path)
        with atomic_write(path, "w") as fh:
            fh.write(self.render())
        return path
