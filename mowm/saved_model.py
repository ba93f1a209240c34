"""One saved-model format for every model of the pipeline (policy, latent WM F, pixel WM G,
latent decoder), in the spirit of diffusers' ``ConfigMixin`` / ``ModelMixin``.

A saved model is a directory with

* ``model_config.json``: :meth:`SavedModel.config_dict` (the constructor arguments, with the
  class's ``format`` tag) plus ``extra``, free provenance such as the encoder hash; JSON with
  ``indent=1`` and sorted keys, written atomically (:func:`mowm.io.write_json_atomic`);
* ``model.safetensors``: the state dict (weights and statistics buffers), written atomically
  (:func:`mowm.io.save_model_atomic`).

A model class subclasses :class:`SavedModel` (an ``nn.Module``), names its ``saved_format``
and what to call it in messages, implements :meth:`~SavedModel.config_dict` and
:meth:`~SavedModel.from_config`, and gets :meth:`~SavedModel.save_pretrained`,
:meth:`~SavedModel.save_config`, :meth:`~SavedModel.read_config` (the checked config) and
:meth:`~SavedModel.from_pretrained` (config, then weights, then ``extra``; eval mode).
Every load error is a ``ValueError`` (``FileNotFoundError`` for a missing file) that names the
file and says the cause in a sentence: a truncated or foreign ``model.safetensors``, a config
that is not JSON, not an object, of another format or that does not build the model.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, ClassVar, Self

import torch
from torch import nn

from mowm.io import save_model_atomic, write_json_atomic

CONFIG_FILE = "model_config.json"
MODEL_FILE = "model.safetensors"


class SavedModel(nn.Module):
    """An ``nn.Module`` saved as ``model_config.json`` + ``model.safetensors`` (see module)."""

    #: the ``format`` entry of the config, checked on load (e.g. ``mowm-latent-wm/1``)
    saved_format: ClassVar[str]
    #: what the model is called in messages (``no latent world model here``)
    saved_name: ClassVar[str]
    #: the command that makes one (``run `mowm train-latent-wm```)
    saved_by: ClassVar[str]
    #: ``json.dumps``'s ``default`` for config values JSON has no type for (None: refuse)
    json_default: ClassVar[Callable[[Any], Any] | None] = None

    extra: dict[str, Any]

    # ---------------------------------------------------------------- to implement
    def config_dict(self) -> dict[str, Any]:
        """The constructor arguments as saved in ``model_config.json`` (with ``format``)."""
        raise NotImplementedError

    @classmethod
    def from_config(cls, config: Mapping[str, Any]) -> Self:
        """An untrained model from a ``model_config.json`` mapping."""
        raise NotImplementedError

    # ----------------------------------------------------------------------- save
    def save_config(self, out_dir: str | os.PathLike[str],
                    extra: Mapping[str, Any] | None = None) -> Path:
        """``<out_dir>/model_config.json``: :meth:`config_dict` plus ``extra``; its path."""
        path = Path(out_dir) / CONFIG_FILE
        path.parent.mkdir(parents=True, exist_ok=True)
        write_json_atomic(path, {**self.config_dict(), "extra": dict(extra or {})},
                          default=type(self).json_default)
        return path

    def save_pretrained(self, out_dir: str | os.PathLike[str],
                        extra: Mapping[str, Any] | None = None, *, weights: bool = True
                        ) -> Path:
        """Weights (unless ``weights`` is False: the trainer wrote them already) and config
        of the model in ``out_dir``; returns ``out_dir``."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        if weights:
            save_model_atomic(self, out / MODEL_FILE)
        self.save_config(out, extra)
        return out

    # ----------------------------------------------------------------------- load
    @classmethod
    def read_config(cls, path: str | os.PathLike[str]) -> dict[str, Any]:
        """The ``model_config.json`` of a saved model directory, its format checked."""
        f = Path(path) / CONFIG_FILE
        if not f.is_file():
            raise FileNotFoundError(f"{f}: no {cls.saved_name} here (run `{cls.saved_by}`)")
        try:
            cfg = json.loads(f.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise ValueError(f"{f}: not a readable {cls.saved_name} config ({e})") from None
        if not isinstance(cfg, dict):
            raise ValueError(f"{f}: a {cls.saved_name} config is a JSON object, not "
                             f"{type(cfg).__name__}")
        if cfg.get("format") != cls.saved_format:
            raise ValueError(f"{f}: format {cfg.get('format')!r} is not {cls.saved_format}")
        return cfg

    @classmethod
    def weights_file(cls, path: str | os.PathLike[str]) -> Path:
        """``<path>/model.safetensors``, which must exist."""
        weights = Path(path) / MODEL_FILE
        if not weights.is_file():
            raise FileNotFoundError(f"{weights}: missing weights of the {cls.saved_name}")
        return weights

    @classmethod
    def read_weights(cls, path: str | os.PathLike[str], device: str | torch.device
                     ) -> dict[str, torch.Tensor]:
        """The tensors of ``<path>/model.safetensors`` (for a model that maps old keys)."""
        from safetensors import SafetensorError
        from safetensors.torch import load_file

        weights = cls.weights_file(path)
        try:
            return load_file(str(weights), device=str(device))
        except (SafetensorError, OSError) as e:
            raise ValueError(f"{weights}: unreadable weights of the {cls.saved_name}, "
                             f"truncated or not safetensors ({e})") from None

    def load_weights(self, path: str | os.PathLike[str], device: str | torch.device) -> None:
        """Load ``<path>/model.safetensors`` into the model (strict)."""
        from safetensors import SafetensorError
        from safetensors.torch import load_model

        weights = self.weights_file(path)
        try:
            load_model(self, str(weights), strict=True, device=str(device))
        except (SafetensorError, OSError) as e:
            raise ValueError(f"{weights}: unreadable weights of the {self.saved_name}, "
                             f"truncated or not safetensors ({e})") from None
        except RuntimeError as e:  # missing / unexpected keys, other shapes
            first = str(e).strip().splitlines()[0][:300]
            raise ValueError(f"{weights}: weights of another {self.saved_name} than its "
                             f"model_config.json describes ({first})") from None

    @classmethod
    def from_pretrained(cls, path: str | os.PathLike[str], device: str | torch.device = "cpu"
                        ) -> Self:
        """Rebuild a saved model (eval mode); ``model.extra`` holds the saved ``extra``."""
        cfg = cls.read_config(path)
        try:
            model = cls.from_config(cfg)
        except (KeyError, TypeError, AttributeError, ValueError) as e:
            raise ValueError(f"{Path(path) / CONFIG_FILE}: does not describe a "
                             f"{cls.saved_name} ({type(e).__name__}: {e})") from None
        model.load_weights(path, device)
        model.extra = dict(cfg.get("extra", {}))
        return model.to(device).eval()


__all__ = ["CONFIG_FILE", "MODEL_FILE", "SavedModel"]
