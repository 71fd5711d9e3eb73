"""One checkpoint file: weights, the full configuration, the normalisation, provenance.

A checkpoint is a ``torch.save`` of plain data (no pickled classes), so ``torch.load`` reads it
with ``weights_only=True``: loading a checkpoint from someone else runs none of their code. It holds
no timestamp, so the same inputs and seed give the same file, byte for byte.
"""

from __future__ import annotations

import io
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import torch

from m2p_eval import __version__
from m2p_eval.errors import InputError
from m2p_eval.files import write_atomically
from m2p_eval.model.network import GenerationSettings, MIDI2Pose, ModelConfig
from m2p_eval.pose.normalization import Normalization

FORMAT = "m2p-eval checkpoint"
FORMAT_VERSION = 1


@dataclass
class Checkpoint:
    """A trained (or imported) network with everything needed to generate pixels from MIDI."""

    model: MIDI2Pose
    normalization: Normalization
    settings: GenerationSettings = field(default_factory=GenerationSettings)
    training_data: dict[str, Any] = field(default_factory=dict)
    history: dict[str, Any] = field(default_factory=dict)
    code_version: str = __version__

    @property
    def config(self) -> ModelConfig:
        return self.model.config

    def save(self, path: str | Path) -> None:
        """Write atomically: a crash leaves the old file or none, never half a checkpoint."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        payload = {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "code_version": self.code_version,
            "config": self.config.to_dict(),
            "settings": asdict(self.settings),
            "normalization": self.normalization.to_dict(),
            "training_data": self.training_data,
            "history": self.history,
            "state_dict": self.model.state_dict(),
        }
        buffer = io.BytesIO()  # saved to memory: torch names the archive after a file's name
        torch.save(payload, buffer)
        write_atomically(path, buffer.getvalue())

    @classmethod
    def load(cls, path: str | Path) -> Checkpoint:
        path = Path(path)
        if not path.is_file():
            raise InputError(f"{path}: no such checkpoint file.", path)
        try:
            payload = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as error:  # noqa: BLE001 - torch raises many kinds for a foreign file
            reason = (
                str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
            )
            raise InputError(
                f"{path} is not an m2p-eval checkpoint (torch could not read it: {reason})", path
            ) from None
        if not isinstance(payload, dict) or payload.get("format") != FORMAT:
            raise InputError(
                f"{path} is not an m2p-eval checkpoint (make one with 'm2p-eval train' "
                "or 'm2p-eval import-weights').",
                path,
            )
        if payload.get("format_version", 0) > FORMAT_VERSION:
            raise InputError(
                f"{path} was written by a newer m2p-eval ({payload.get('code_version')}); "
                "upgrade to read it.",
                path,
            )
        model = MIDI2Pose(ModelConfig.from_dict(payload["config"]))
        model.load_state_dict(payload["state_dict"])
        model.eval()
        return cls(
            model=model,
            normalization=Normalization.from_dict(payload["normalization"]),
            settings=GenerationSettings(**payload["settings"]),
            training_data=payload.get("training_data", {}),
            history=payload.get("history", {}),
            code_version=payload.get("code_version", "unknown"),
        )

    def describe(self) -> dict[str, Any]:
        """Provenance for the outputs made with this checkpoint."""
        return {
            "checkpoint_code_version": self.code_version,
            "model_uses_beats": str(self.config.use_beats),
            "window_half_frames": str(self.config.window_half),
            "fps": str(self.config.fps),
            **{f"training_{k}": str(v) for k, v in self.training_data.items()},
        }
