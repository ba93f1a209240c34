"""Digests of the sources that produce a result, so that a resumed stage never mixes outputs of
different code (a data job, an evaluation's chains), and the machine facts that decide its bits
(:func:`machine`, recorded in results.json, the MLflow runs and the reports)."""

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


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``; ``platform.processor()`` elsewhere)."""
    import platform

    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine() -> dict[str, str]:
    """What decides the bits of a result besides code, params and seeds: the CPU model and the
    kernels torch picks for it (``torch.backends.cpu.get_cpu_capability()``, e.g. AVX512), and
    torch's version. The same values reproduce a run bit for bit (with the same threads and
    precision); another CPU gives the same numbers only within the seed spread."""
    import torch

    return {"cpu": cpu_model(), "cpu_capability": torch.backends.cpu.get_cpu_capability(),
            "torch": torch.__version__}
