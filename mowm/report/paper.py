"""The paper's reported CALVIN ABC->D rows (Table 1 and Table 2), read from
``paper_results.yaml``: reported in the paper, never measured here."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import yaml

PAPER_FILE = Path(__file__).resolve().parent / "paper_results.yaml"
CHAIN_LENGTH = 5


@dataclass(frozen=True, kw_only=True)
class PaperRow:
    """One printed row: ``sr[i]`` is the success rate of the ``i+1``-th task of the chain."""

    method: str
    sr: tuple[float, ...]
    avg_len: float
    category: str = ""
    variant: str | None = None  # Table 2: the fusion variant of ``policy.variants``

    def __post_init__(self) -> None:
        if len(self.sr) != CHAIN_LENGTH:
            raise ValueError(f"{self.method}: {len(self.sr)} success rates, not {CHAIN_LENGTH}")


@dataclass(frozen=True, kw_only=True)
class PaperResults:
    """The source note, the split and both tables' rows in the paper's order."""

    source: str
    split: str
    table1: tuple[PaperRow, ...]
    table2: tuple[PaperRow, ...]


def _row(raw: dict, where: str) -> PaperRow:
    try:
        return PaperRow(method=str(raw["method"]), sr=tuple(float(x) for x in raw["sr"]),
                        avg_len=float(raw["avg_len"]), category=str(raw.get("category", "")),
                        variant=raw.get("variant"))
    except (KeyError, TypeError) as e:
        raise ValueError(f"{where}: bad row {raw!r} ({e})") from None


def load_paper_results(path: str | Path = PAPER_FILE) -> PaperResults:
    """Read the paper's rows from ``path``.

    Raises:
        ValueError: a row lacks ``method``, ``sr`` (5 values) or ``avg_len``.
    """
    raw = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    return PaperResults(source=" ".join(str(raw["source"]).split()), split=str(raw["split"]),
                        table1=tuple(_row(r, f"{path}: table1") for r in raw["table1"]),
                        table2=tuple(_row(r, f"{path}: table2") for r in raw["table2"]))


__all__ = ["CHAIN_LENGTH", "PAPER_FILE", "PaperResults", "PaperRow", "load_paper_results"]
