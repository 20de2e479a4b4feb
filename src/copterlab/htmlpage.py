"""Self-contained HTML pages: the pieces the run report (:mod:`copterlab.report`) and
the paper pages (:mod:`copterlab.papers.page`) share (layer 0: standard library only).

One file a page, no network needed to open it: every text escaped, figures
embedded as base64 PNG data URIs, the stylesheet inlined, written atomically.
"""

from __future__ import annotations

import base64
import html
from pathlib import Path

# the stylesheet both pages start from; each adds its own rules
BASE_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif;
       margin: 1.5em auto; max-width: 1200px; padding: 0 1em; color: #222; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; }
h2 { border-bottom: 1px solid #ccc; padding-bottom: 0.2em; margin-top: 1.6em; }
table { border-collapse: collapse; margin: 0.5em 0; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: left;
         vertical-align: top; }
th { background: #f2f2f2; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
tr.pass td.verdict { color: #126b12; font-weight: bold; }
tr.fail td.verdict { color: #b00020; font-weight: bold; }
tr.fail { background: #fff0f0; }
.meta { color: #555; }
figure { margin: 1em 0; }
figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { color: #555; font-size: 0.9em; }
.note { background: #fff8e1; border: 1px solid #e6d38a; padding: 0.5em 0.8em; }
"""


def escape(x) -> str:
    """``str(x)`` escaped for HTML text and attribute values."""
    return html.escape(str(x), quote=True)


def figure_html(path: Path, caption: str) -> str:
    """A ``<figure>`` with the PNG at ``path`` embedded as a data URI (id ``fig-<stem>``)."""
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return (f'<figure id="fig-{escape(path.stem)}"><img alt="{escape(path.stem)}" '
            f'src="data:image/png;base64,{data}"><figcaption>{escape(caption)}</figcaption>'
            "</figure>")


def write_document(path: Path, title: str, body: list[str], css: str) -> Path:
    """Write the page (``body``: HTML fragments, one a line) through ``<name>.part``, so
    a reader never sees half a page; returns ``path``."""
    doc = ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
           f"<title>{escape(title)}</title><style>{css}</style></head><body>\n"
           + "\n".join(body) + "\n</body></html>\n")
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(doc, encoding="utf-8")
    tmp.replace(path)
    return path
