"""Text that is shown as it is: anything the operator named (a pose) or the engine said, put
into viser's markdown (which renders HTML, GFM tables and ``![](file)`` images read from the
server's disk) as plain text."""

from __future__ import annotations

import re

_PUNCTUATION = re.compile(r"[!-/:-@\[-`{-~]")  # every ASCII punctuation character


def plain(text: object) -> str:
    """``text`` escaped for markdown: each ASCII punctuation character backslash-escaped
    (CommonMark's literal form: no emphasis, link, image, HTML tag or table cell boundary),
    and any run of whitespace one space (a table row stays one row)."""
    one_line = " ".join(str(text).split())
    return _PUNCTUATION.sub(lambda m: "\\" + m.group(0), one_line)
