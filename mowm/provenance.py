"""Digests of the sources that produce a result, so that a resumed stage never mixes outputs of
different code (a data job, an evaluation's chains)."""

from __future__ import annotations

import hashlib
from collections.abc import Iterable
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent


def sources_digest(files: Iterable[str | Path]) -> str:
    """16 hex digits over the names and bytes of ``files`` (sorted; paths relative to the
    package, e.g. ``"sim/*.py"`` globs)."""
    paths: set[Path] = set()
    for f in files:
        p = Path(f)
        paths |= set(PACKAGE.glob(str(p))) if not p.is_absolute() else {p}
    digest = hashlib.sha256()
    for path in sorted(paths):
        digest.update(path.name.encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()[:16]
