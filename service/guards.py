"""Checks of a request before it is routed: NUL characters, which no database column takes
(PostgreSQL refuses them in text), are a 422 naming where they are."""
from __future__ import annotations

import json
from typing import Optional
from urllib.parse import unquote


def nul_field(raw: bytes) -> Optional[str]:
    """The dotted path of the first key or string of a JSON body that holds a NUL character;
    None if there is none (or the body is not JSON: the parser reports that)."""
    if b"\\u0000" not in raw:  # JSON can only carry NUL escaped (\\u0000, lowercase u)
        return None
    try:
        doc = json.loads(raw)
    except (ValueError, RecursionError):
        return None
    stack: list[tuple[object, str]] = [(doc, "")]
    while stack:  # iterative: any nesting depth is walked safely
        node, path = stack.pop()
        if isinstance(node, str) and "\x00" in node:
            return path or "(body)"
        items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
        for k, v in items:
            if isinstance(k, str) and "\x00" in k:
                return f"{path}.{k!r}".lstrip(".")
            stack.append((v, f"{path}.{k}".lstrip(".")))
    return None


def nul_in_url(path: str, query: bytes) -> Optional[str]:
    """``path`` or ``query`` when the URL (percent-decoded) holds a NUL character, else None."""
    if "\x00" in unquote(path):
        return "path"
    if b"%00" in query or b"\x00" in query:
        return "query"
    return None
