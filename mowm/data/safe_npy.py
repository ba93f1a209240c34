"""Load ``.npy`` files without running arbitrary pickles.

CALVIN's ``scene_info.npy`` and ``lang_annotations/auto_lang_ann.npy`` are pickled dicts saved
with ``np.save``; ``np.load(allow_pickle=True)`` would execute whatever a crafted file asks for.
:func:`load_npy` parses the header with numpy's helpers and unpickles object payloads with an
allow-list of the few globals numpy arrays need; anything else is refused.
"""

from __future__ import annotations

import os
import pickle
from pathlib import Path
from typing import Any

import numpy as np
from numpy.lib import format as npy_format


class DatasetError(ValueError):
    """A dataset file is missing, malformed or unsafe; names the file."""

    def __init__(self, path: str | os.PathLike[str], message: str) -> None:
        self.path = Path(path)
        self.message = message
        super().__init__(f"{self.path}: {message}")


def _allowed_globals() -> dict[tuple[str, str], Any]:
    """The only globals a pickled numpy object array may reference."""
    try:
        from numpy._core import multiarray, numeric
    except ImportError:  # numpy < 2
        from numpy.core import multiarray, numeric  # type: ignore[no-redef]
    allowed: dict[tuple[str, str], Any] = {
        ("numpy", "ndarray"): np.ndarray,
        ("numpy", "dtype"): np.dtype,
    }
    # numpy 1.x writes numpy.core.*, numpy 2.x numpy._core.*; both resolve to
    # the same objects here (without importing the deprecated numpy.core shim).
    for pkg in ("numpy.core", "numpy._core"):
        allowed[(f"{pkg}.multiarray", "_reconstruct")] = multiarray._reconstruct
        allowed[(f"{pkg}.multiarray", "scalar")] = multiarray.scalar
        allowed[(f"{pkg}.numeric", "_frombuffer")] = numeric._frombuffer  # protocol 5
    for t in (set, frozenset, complex, slice):  # not opcodes in protocols <= 3
        allowed[("builtins", t.__name__)] = t
    return allowed


_ALLOWED_GLOBALS = _allowed_globals()


class _SafeUnpickler(pickle.Unpickler):
    """Unpickler admitting only numpy array reconstruction and builtin values."""

    def __init__(self, file: Any, path: Path) -> None:
        super().__init__(file, fix_imports=False)
        self._path = path

    def find_class(self, module: str, name: str) -> Any:
        """Resolve an allow-listed global or refuse with :class:`DatasetError`."""
        obj = _ALLOWED_GLOBALS.get((module, name))
        if obj is None:
            raise DatasetError(self._path, f"refused pickle global {module}.{name}")
        return obj

    def persistent_load(self, pid: Any) -> Any:
        """Refuse persistent ids (never produced by ``np.save``)."""
        raise DatasetError(self._path, "refused pickle persistent id")


def load_npy(path: str | os.PathLike[str]) -> np.ndarray:
    """Load a ``.npy`` file; object arrays are unpickled with an allow-list.

    Plain arrays are loaded with ``allow_pickle=False``. Any problem (missing
    file, bad header, refused pickle global, corrupt payload) raises
    :class:`DatasetError` naming the file.
    """
    path = Path(path)
    try:
        with path.open("rb") as f:
            version = npy_format.read_magic(f)
            if version == (1, 0):
                shape, _, dtype = npy_format.read_array_header_1_0(f)
            elif version == (2, 0):
                shape, _, dtype = npy_format.read_array_header_2_0(f)
            else:  # 3.0+ is only written for non-latin-1 field names: not pickles
                dtype = np.dtype(np.uint8)
            if not dtype.hasobject:
                arr = np.load(path, allow_pickle=False)
            else:
                arr = _SafeUnpickler(f, path).load()
                if not isinstance(arr, np.ndarray) or arr.shape != shape:
                    raise DatasetError(path, f"pickled payload is not an array of shape {shape}")
    except DatasetError:
        raise
    except FileNotFoundError:
        raise DatasetError(path, "file is missing") from None
    except (OSError, EOFError, ValueError, SyntaxError, TypeError, AttributeError,
            KeyError, IndexError, MemoryError, pickle.UnpicklingError) as e:
        raise DatasetError(path, f"unreadable .npy file ({type(e).__name__}: {e})") from e
    return arr


def load_pickled_dict(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Load a ``.npy`` holding a pickled dict (0-d object array) safely."""
    arr = load_npy(path)
    if arr.shape != () or arr.dtype != object or not isinstance(arr.item(), dict):
        raise DatasetError(path, f"expected a pickled dict, got array {arr.dtype}{arr.shape}")
    return arr.item()


