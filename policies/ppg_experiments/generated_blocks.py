"""Blocks of a markdown page that a command writes from committed results, between two marker lines, so
that the page and the results behind it cannot drift apart: a test runs the command's check."""

from pathlib import Path


def markers(tag: str, block: str = "") -> tuple[str, str]:
    """The lines that open and close block ``block`` (``""``: the page's main one) of kind ``tag``."""
    name = f" {block}" if block else ""
    return f"<!-- {tag}{name}: begin -->", f"<!-- {tag}{name}: end -->"


def with_block(page: str, body: str, tag: str, block: str = "") -> str:
    """``page`` with what lies between the block's markers replaced by ``body``."""
    begin, end = markers(tag, block)
    start, stop = page.find(begin), page.find(end)
    if start < 0 or stop < start:
        raise ValueError(f"The page has no {tag} block: add the lines {begin!r} and {end!r} where it goes")
    return page[: start + len(begin)] + "\n\n" + body.strip("\n") + "\n\n" + page[stop:]


def update_page(path: Path, body: str, tag: str, block: str = "", check: bool = False) -> bool:
    """Write ``body`` into the page's block (or, with ``check``, only compare); True when it was up to date."""
    page = path.read_text()
    updated = with_block(page, body, tag, block)
    if not check and updated != page:
        path.write_text(updated)
    return updated == page
