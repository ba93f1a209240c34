"""Tests of the dataset-format registry (data.format)."""

from __future__ import annotations

from pathlib import Path

import pytest

from mowm.data.calvin import CalvinSplit, DatasetError
from mowm.data.formats import DATASETS, open_dataset_split


def test_calvin_is_registered_and_opens_a_split(tmp_path: Path) -> None:
    (tmp_path / "training").mkdir()
    assert "calvin" in DATASETS
    split = open_dataset_split("calvin", tmp_path, "training")
    assert isinstance(split, CalvinSplit) and split.path == tmp_path / "training"
    with pytest.raises(DatasetError, match="validation"):
        open_dataset_split("calvin", tmp_path, "validation")


def test_unknown_format_names_the_known_ones(tmp_path: Path) -> None:
    known = "(calvin, agilex|agilex, calvin)"
    with pytest.raises(KeyError, match=f"unknown dataset format .hdf5.; known: {known}"):
        open_dataset_split("hdf5", tmp_path, "training")
