"""A small document model, rendered to Markdown and to one self-contained HTML file.

``cablecam reproduce`` builds its report once, as blocks (headings, paragraphs, lists, tables,
figures with captions), and writes ``report.md`` (figures as relative image links) and
``report.html`` (figures inlined as base64 data URIs, the style in the file: it opens without
the folder's other files and fetches nothing). Text is plain but for two inline marks, as in
Markdown: code between backticks and ``**bold**``. Markdown written elsewhere in that subset
(headings, paragraphs, ``-`` lists, pipe tables; the robustness section) joins a document
through :func:`from_markdown`.
"""

from __future__ import annotations

import base64
import html
import re
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import quote

__all__ = ["BulletList", "Document", "Figure", "Heading", "Paragraph", "Table", "from_markdown"]


@dataclass(frozen=True)
class Heading:
    """A section heading; ``level`` 1 is the title."""

    text: str
    level: int = 2

    def __post_init__(self) -> None:
        if not 1 <= self.level <= 6:
            raise ValueError(f"heading level must be 1 to 6, got {self.level} for {self.text!r}")


@dataclass(frozen=True)
class Paragraph:
    """A paragraph of text."""

    text: str


@dataclass(frozen=True)
class BulletList:
    """An unordered list, one text per item."""

    items: tuple[str, ...]


@dataclass(frozen=True)
class Table:
    """A table: a header row and rows of as many cells; ``caption`` (optional) is numbered."""

    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    caption: str = ""

    def __post_init__(self) -> None:
        for k, row in enumerate(self.rows):
            if len(row) != len(self.header):
                raise ValueError(f"table row {k} has {len(row)} cells, the header "
                                 f"{len(self.header)}: {row!r}")


@dataclass(frozen=True)
class Figure:
    """An image file (``path`` relative to the document's folder) with a numbered caption."""

    path: Path
    caption: str


Block = Heading | Paragraph | BulletList | Table | Figure

_INLINE = re.compile(r"`([^`]+)`|\*\*(.+?)\*\*")
_IMAGE_TYPES = {".png": "image/png", ".gif": "image/gif", ".jpg": "image/jpeg",
                ".jpeg": "image/jpeg", ".svg": "image/svg+xml"}
_STYLE = """
body { font-family: system-ui, sans-serif; max-width: 60rem; margin: 2rem auto;
       padding: 0 1rem; line-height: 1.5; color: #222; }
table { border-collapse: collapse; margin: 1rem 0; font-size: 0.9rem; }
th, td { border: 1px solid #bbb; padding: 0.2rem 0.5rem; text-align: left; }
th { background: #eee; }
caption, figcaption { caption-side: bottom; font-size: 0.9rem; color: #444;
                      text-align: left; padding-top: 0.3rem; }
figure { margin: 1.5rem 0; }
figure img { max-width: 100%; }
code { background: #f3f3f3; padding: 0 0.2rem; }
"""


def _inline_html(text: str) -> str:
    """``text`` escaped, its code (between backticks) and ``**bold**`` spans marked up."""
    out, end = [], 0
    for m in _INLINE.finditer(text):
        out.append(html.escape(text[end:m.start()]))
        out.append(f"<code>{html.escape(m[1])}</code>" if m[1] is not None
                   else f"<strong>{_inline_html(m[2])}</strong>")
        end = m.end()
    return "".join(out) + html.escape(text[end:])


# what Markdown would read as markup: backslash, *, brackets, a tag's <, an entity's &, a
# quote's >, a table's |, a heading's # or a list's - that starts the text, an _ not inside a
# word (in a word it is no emphasis: X_d)
_MARKDOWN_SPECIAL = re.compile(r"[\\*\[\]]|<|&(?=[#A-Za-z])|^[>|#]|^-(?= )"
                               r"|(?<![A-Za-z0-9])_|_(?![A-Za-z0-9])")
_ENTITIES = {"<": "&lt;", ">": "&gt;", "&": "&amp;"}
_UNESCAPE = re.compile(r"\\([\\*_\[\]|#-])|&(lt|gt|amp);")


def _inline_markdown(text: str) -> str:
    """``text`` as Markdown that shows what the HTML shows: its code and ``**bold**`` spans
    kept, everything else that Markdown would read as markup escaped (``*``, brackets, a
    tag's ``<``, ...), so that ``motor[*].A`` outside backticks stays literal."""
    def plain(part: str) -> str:
        return _MARKDOWN_SPECIAL.sub(lambda m: _ENTITIES.get(m[0], "\\" + m[0]), part)

    out, end = [], 0
    for m in _INLINE.finditer(text):
        out.append(plain(text[end:m.start()]))
        out.append(m[0] if m[1] is not None else f"**{_inline_markdown(m[2])}**")
        end = m.end()
    return "".join(out) + plain(text[end:])


def _inline_text(markdown: str) -> str:
    """The text of Markdown in this subset: :func:`_inline_markdown` undone (escapes outside
    code spans)."""
    def plain(part: str) -> str:
        return _UNESCAPE.sub(lambda m: m[1] if m[1] else {"lt": "<", "gt": ">",
                                                          "amp": "&"}[m[2]], part)

    out, end = [], 0
    for m in re.finditer(r"`[^`]+`", markdown):
        out.append(plain(markdown[end:m.start()]))
        out.append(m[0])
        end = m.end()
    return "".join(out) + plain(markdown[end:])


def _cell_markdown(text: str) -> str:
    return _inline_markdown(text).replace("|", r"\|")  # a pipe would end the cell


@dataclass
class Document:
    """A document: its blocks in order, figures and tables numbered as they come."""

    blocks: list[Block] = field(default_factory=list)

    def add(self, *blocks: Block) -> Document:
        """Append ``blocks``; returns the document."""
        self.blocks.extend(blocks)
        return self

    @property
    def figures(self) -> list[Figure]:
        """The figures, in order."""
        return [b for b in self.blocks if isinstance(b, Figure)]

    def _numbered(self):
        """Each block with its figure or table number (0 for other blocks)."""
        counts = {Figure: 0, Table: 0}
        for block in self.blocks:
            kind = type(block)
            if kind in counts and (kind is Figure or block.caption):
                counts[kind] += 1
                yield block, counts[kind]
            else:
                yield block, 0

    def to_markdown(self) -> str:
        """The document as Markdown (figures as relative image links)."""
        parts = []
        for block, n in self._numbered():
            if isinstance(block, Heading):
                parts.append(f"{'#' * block.level} {_inline_markdown(block.text)}")
            elif isinstance(block, Paragraph):
                parts.append(_inline_markdown(block.text))
            elif isinstance(block, BulletList):
                parts.append("\n".join(f"- {_inline_markdown(item)}" for item in block.items))
            elif isinstance(block, Table):
                lines = ["| " + " | ".join(map(_cell_markdown, block.header)) + " |",
                         "|" + "---|" * len(block.header)]
                lines += ["| " + " | ".join(map(_cell_markdown, row)) + " |"
                          for row in block.rows]
                if n:
                    lines += ["", f"*Table {n}. {_inline_markdown(block.caption)}*"]
                parts.append("\n".join(lines))
            else:
                link = quote(block.path.as_posix(), safe="/=")
                parts.append(f"![Figure {n}]({link})\n\n"
                             f"*Figure {n}. {_inline_markdown(block.caption)}*")
        return "\n\n".join(parts) + "\n"

    def to_html(self, folder: Path) -> str:
        """The document as one HTML page: every figure read from ``folder`` and inlined."""
        folder = Path(folder)
        title = next((b.text for b in self.blocks if isinstance(b, Heading)), "report")
        body = []
        for block, n in self._numbered():
            if isinstance(block, Heading):
                body.append(f"<h{block.level}>{_inline_html(block.text)}</h{block.level}>")
            elif isinstance(block, Paragraph):
                body.append(f"<p>{_inline_html(block.text)}</p>")
            elif isinstance(block, BulletList):
                body.append("<ul>" + "".join(f"<li>{_inline_html(i)}</li>" for i in block.items)
                            + "</ul>")
            elif isinstance(block, Table):
                rows = ["<tr>" + "".join(f"<th>{_inline_html(c)}</th>" for c in block.header)
                        + "</tr>"]
                rows += ["<tr>" + "".join(f"<td>{_inline_html(c)}</td>" for c in row)
                         + "</tr>" for row in block.rows]
                caption = (f"<caption>Table {n}. {_inline_html(block.caption)}</caption>"
                           if n else "")
                body.append(f"<table>{caption}{''.join(rows)}</table>")
            else:
                image = folder / block.path
                if not image.is_file():
                    raise FileNotFoundError(f"figure {n} of the report, {image}, does not exist")
                data = base64.b64encode(image.read_bytes()).decode("ascii")
                mime = _IMAGE_TYPES.get(image.suffix.lower())
                if mime is None:
                    raise ValueError(f"figure {n} of the report, {image}: not an image type "
                                     f"the page can inline ({', '.join(_IMAGE_TYPES)})")
                body.append(f'<figure><img src="data:{mime};base64,{data}" '
                            f'alt="Figure {n}"><figcaption>Figure {n}. '
                            f"{_inline_html(block.caption)}</figcaption></figure>")
        return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
                f"<title>{html.escape(title)}</title><style>{_STYLE}</style></head>\n<body>\n"
                + "\n".join(body) + "\n</body></html>\n")

    def write(self, folder: Path, stem: str = "report") -> tuple[Path, Path]:
        """Write ``<stem>.md`` and ``<stem>.html`` into ``folder``; returns both paths."""
        folder = Path(folder)
        md, page = folder / f"{stem}.md", folder / f"{stem}.html"
        markdown, text = self.to_markdown(), self.to_html(folder)  # both, before either file
        md.write_text(markdown, encoding="utf-8")
        page.write_text(text, encoding="utf-8")
        return md, page


def _table_cells(line: str) -> tuple[str, ...]:
    inner = line.strip()[1:-1] if line.strip().endswith("|") else line.strip()[1:]
    return tuple(_inline_text(c.strip()) for c in re.split(r"(?<!\\)\|", inner))


def from_markdown(text: str) -> list[Block]:
    """The blocks of Markdown in the subset this module writes: ``#`` headings, paragraphs,
    ``- `` lists and pipe tables (a header, a ``|---|`` rule, rows), separated by blank
    lines. Anything else is refused with the line that is not understood."""
    blocks: list[Block] = []
    for chunk in re.split(r"\n\s*\n", text.strip()):
        lines = chunk.splitlines()
        heading = re.fullmatch(r"(#{1,6}) (.+)", lines[0])
        if heading and len(lines) == 1:
            blocks.append(Heading(_inline_text(heading[2].strip()), len(heading[1])))
        elif all(ln.startswith("- ") for ln in lines):
            blocks.append(BulletList(tuple(_inline_text(ln[2:]) for ln in lines)))
        elif lines[0].startswith("|"):
            if len(lines) < 2 or not re.fullmatch(r"\|?(\s*:?-+:?\s*\|)+\s*", lines[1]):
                raise ValueError(f"a table needs a |---| rule under its header: {chunk!r}")
            bad = [ln for ln in lines if not ln.startswith("|")]
            if bad:
                raise ValueError(f"not a table row: {bad[0]!r}")
            blocks.append(Table(_table_cells(lines[0]), tuple(map(_table_cells, lines[2:]))))
        elif heading or any(ln.startswith(("#", "|", "- ")) for ln in lines):
            raise ValueError(f"a heading, list or table must be a block of its own: {chunk!r}")
        else:
            blocks.append(Paragraph(_inline_text(" ".join(ln.strip() for ln in lines))))
    return blocks
