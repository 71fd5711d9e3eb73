"""Fréchet distance of motion features (FGD, as in the GENEA challenges), for the 8 joints.

A small autoencoder learns to compress windows of ``WINDOW_S`` seconds of recorded motion (the
16 normalised coordinates of every frame, flattened) into ``LATENT`` numbers; trained by
``m2p-eval fgd-encoder DATA -o fgd.pt`` on a data set's recorded takes, reproducibly from its
seed, and saved with its provenance. The FGD of two motions is the Fréchet distance between
Gaussians fitted to their windows' features::

    |mu_a - mu_b|^2 + trace(S_a + S_b - 2 (S_a S_b)^(1/2))

0 for identical feature distributions, larger the further apart (units: squared features).
"""

from __future__ import annotations

import hashlib
import io
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from scipy import linalg
from torch import nn
from tqdm import tqdm

from m2p_eval import __version__
from m2p_eval.errors import InputError
from m2p_eval.evaluation.field_measures import sliding_windows

WINDOW_S = 1.5
HOP_S = 0.25
LATENT = 32
HIDDEN = 256


@dataclass(frozen=True)
class EncoderConfig:
    fps: float
    window_frames: int
    hop_frames: int
    channels: int = 16
    hidden: int = HIDDEN
    latent: int = LATENT


class MotionAutoencoder(nn.Module):
    """Window (window_frames x 16, flattened) -> LATENT features -> window."""

    def __init__(self, config: EncoderConfig) -> None:
        super().__init__()
        size = config.window_frames * config.channels
        self.encoder = nn.Sequential(
            nn.Linear(size, config.hidden), nn.ReLU(), nn.Linear(config.hidden, config.latent)
        )
        self.decoder = nn.Sequential(
            nn.Linear(config.latent, config.hidden), nn.ReLU(), nn.Linear(config.hidden, size)
        )

    def forward(self, windows: torch.Tensor) -> torch.Tensor:
        return self.decoder(self.encoder(windows))


def windows_of(motion: np.ndarray, config: EncoderConfig) -> np.ndarray:
    """The windows of one motion (n_frames, 16) or (n_frames, 8, 2): (n_windows, frames * 16)."""
    flat = np.asarray(motion, dtype=np.float32).reshape(len(motion), -1)
    if flat.shape[1] != config.channels:
        raise InputError(
            f"the motion has {flat.shape[1]} coordinates a frame; expected {config.channels}"
        )
    return np.ascontiguousarray(sliding_windows(flat, config.window_frames, config.hop_frames))


@dataclass
class FeatureEncoder:
    model: MotionAutoencoder
    config: EncoderConfig
    provenance: dict

    def features(self, motions: list[np.ndarray]) -> np.ndarray:
        """Every window's features, all motions together: (n_windows, LATENT)."""
        windows = [windows_of(m, self.config) for m in motions]
        windows = [w for w in windows if len(w)]
        if not windows:
            raise InputError(
                f"no motion is {self.config.window_frames} frames long; the FGD needs windows of "
                f"{self.config.window_frames / self.config.fps:g} s"
            )
        with torch.no_grad():
            return self.model.encoder(torch.from_numpy(np.concatenate(windows))).double().numpy()

    def save(self, path: str | Path) -> None:
        """Write atomically (the same weights give the same bytes)."""
        from m2p_eval.files import write_atomically

        buffer = io.BytesIO()  # saved to memory: torch names the archive after a file's name
        torch.save(
            {
                "kind": "m2p-eval fgd encoder",
                "state_dict": self.model.state_dict(),
                "config": asdict(self.config),
                "provenance": self.provenance,
            },
            buffer,
        )
        write_atomically(path, buffer.getvalue())

    @classmethod
    def load(cls, path: str | Path) -> FeatureEncoder:
        if not Path(path).is_file():
            raise InputError(
                f"{path} does not exist; make it with 'm2p-eval fgd-encoder DATA -o {path}'."
            )
        try:
            stored = torch.load(path, weights_only=True)
        except Exception as error:  # not a torch file, or a damaged one: any of pickle's errors
            raise InputError(f"{path} could not be read as an FGD encoder ({error}).") from None
        if not isinstance(stored, dict) or stored.get("kind") != "m2p-eval fgd encoder":
            raise InputError(
                f"{path} is not an FGD encoder; make one with 'm2p-eval fgd-encoder DATA -o {path}'."
            )
        try:
            config = EncoderConfig(**stored["config"])
            model = MotionAutoencoder(config)
            model.load_state_dict(stored["state_dict"])
        except Exception as error:  # a file edited or from another version
            raise InputError(f"{path} is a damaged FGD encoder ({error}).") from None
        model.eval()
        return cls(model, config, stored["provenance"])


def frechet_distance(a: np.ndarray, b: np.ndarray) -> float:
    """The Fréchet distance between Gaussians fitted to the rows of ``a`` and of ``b``."""
    if len(a) < 2 or len(b) < 2:
        return math.nan
    mu_a, mu_b = a.mean(axis=0), b.mean(axis=0)
    cov_a, cov_b = np.atleast_2d(np.cov(a, rowvar=False)), np.atleast_2d(np.cov(b, rowvar=False))
    root = linalg.sqrtm(cov_a @ cov_b)
    root = root.real if np.iscomplexobj(root) else root
    value = np.sum((mu_a - mu_b) ** 2) + np.trace(cov_a + cov_b - 2 * root)
    return float(max(value, 0.0))


def fgd(encoder: FeatureEncoder, recorded: list[np.ndarray], generated: list[np.ndarray]) -> float:
    """FGD between the windows of the recorded and of the generated motions."""
    return frechet_distance(encoder.features(recorded), encoder.features(generated))


def train_encoder(
    motions: list[np.ndarray],
    fps: float,
    seed: int = 0,
    epochs: int = 30,
    provenance: dict | None = None,
    progress: bool = True,
) -> tuple[FeatureEncoder, list[float]]:
    """Train the autoencoder on the recorded motions (normalised, (n_frames, 16) each);
    returns the encoder and the mean squared reconstruction error of each epoch."""
    config = EncoderConfig(
        fps=fps, window_frames=round(WINDOW_S * fps), hop_frames=max(1, round(HOP_S * fps))
    )
    windows = np.concatenate(
        [w for m in motions if len(w := windows_of(m, config))] or [np.zeros((0, 1))]
    )
    if len(windows) < 8:
        raise InputError(
            f"the data set has {len(windows)} windows of {WINDOW_S:g} s; expected at least 8 "
            "(longer or more takes)."
        )
    torch.manual_seed(seed)
    generator = torch.Generator().manual_seed(seed)
    model = MotionAutoencoder(config)
    optimiser = torch.optim.Adam(model.parameters(), lr=1e-3)
    data = torch.from_numpy(windows)
    losses = []
    for _ in tqdm(range(epochs), desc="FGD encoder", unit="epoch", disable=not progress):
        order = torch.randperm(len(data), generator=generator)
        total = 0.0
        for start in range(0, len(data), 64):
            batch = data[order[start : start + 64]]
            optimiser.zero_grad()
            loss = torch.mean((model(batch) - batch) ** 2)
            loss.backward()
            optimiser.step()
            total += loss.item() * len(batch)
        losses.append(total / len(data))
    model.eval()
    digest = hashlib.sha256(windows.tobytes()).hexdigest()
    info = {
        "made_by": f"m2p-eval {__version__} fgd-encoder",
        "seed": seed,
        "epochs": epochs,
        "windows": len(windows),
        "windows_sha256": digest,
        "final_mse": losses[-1] if losses else math.nan,
        **(provenance or {}),
    }
    return FeatureEncoder(model, config, info), losses
