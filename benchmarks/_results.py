"""benchmarks/RESULTS.md is written by several scripts: each replaces only its own sections."""

from __future__ import annotations

import re
from pathlib import Path


def update_sections(path: Path, sections: dict[str, str], header: str | None = None) -> None:
    """Replace (or append) the ``## heading`` sections of ``path`` named in ``sections``
    (heading -> body), keeping every other section and, unless ``header`` is given, the text
    before the first section."""
    text = path.read_text() if path.exists() else "# Benchmarks\n"
    parts = re.split(r"(?m)^(?=## )", text)
    head, rest = parts[0], parts[1:]
    existing = {p.splitlines()[0][3:].strip(): p for p in rest}
    order = [p.splitlines()[0][3:].strip() for p in rest]
    for heading in sections:
        if heading not in existing:
            order.append(heading)
    out = [header if header is not None else head.rstrip() + "\n\n"]
    for heading in order:
        if heading in sections:
            out.append(f"## {heading}\n\n{sections[heading].strip()}\n\n")
        else:
            out.append(existing[heading].rstrip() + "\n\n")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(out).rstrip() + "\n")
