"""Normalising poses to mean 0, standard deviation 1, as the paper does for each take.

Convention (the authors' ``scale_factor.txt``): three numbers, all in pixels — the mean x over
all joints and frames, the mean y likewise, and one standard deviation shared by x and y, that
of all centred coordinates pooled. ``normalize`` maps pixels to ``(x - mean_x) / std``,
``(y - mean_y) / std``; ``denormalize`` maps back. One shared std keeps the figure's aspect ratio.

Arrays may be shaped (..., 8, 2) (joint, x/y) or (..., 16) (x0, y0, x1, y1, ...); the result
has the input's shape, float64.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from os import PathLike
from pathlib import Path

import numpy as np

from m2p_eval.errors import InputError
from m2p_eval.pose.joints import N_JOINTS


@dataclass(frozen=True)
class Normalization:
    """Mean x, mean y and the pooled standard deviation of a take's joints, in pixels."""

    mean_x: float
    mean_y: float
    std: float

    def __post_init__(self) -> None:
        values = (self.mean_x, self.mean_y, self.std)
        if not all(math.isfinite(v) for v in values) or self.std <= 0:
            raise ValueError(f"a normalisation needs finite means and a positive std, got {values}")

    def to_dict(self) -> dict[str, float]:
        """The three numbers by name (pixels), e.g. for a checkpoint's configuration."""
        return {"mean_x": float(self.mean_x), "mean_y": float(self.mean_y), "std": float(self.std)}

    @classmethod
    def from_dict(cls, values: Mapping[str, float]) -> Normalization:
        """Inverse of :meth:`to_dict`; InputError naming a missing or non-numeric field."""
        numbers = {}
        for key in ("mean_x", "mean_y", "std"):
            if key not in values:
                raise InputError(
                    f"the normalisation lacks the field {key!r}; expected mean_x, mean_y and std"
                )
            try:
                numbers[key] = float(values[key])
            except (TypeError, ValueError):
                numbers[key] = math.nan
            if not math.isfinite(numbers[key]) or (key == "std" and numbers[key] <= 0):
                raise InputError(
                    f"the normalisation's field {key!r} is {values[key]!r}; expected a finite "
                    "number of pixels" + (", above 0" if key == "std" else "")
                )
        return cls(**numbers)

    @classmethod
    def from_scale_factor_file(cls, path: str | PathLike[str]) -> Normalization:
        """Read the authors' ``scale_factor.txt``: mean x, mean y, std (pixels), one per line."""
        path = Path(path)
        expected = "expected three numbers (mean x, mean y, standard deviation, in pixels)"
        try:
            words = path.read_text(encoding="utf-8").split()
        except FileNotFoundError:
            raise InputError(f"does not exist; {expected}", path) from None
        except (IsADirectoryError, UnicodeDecodeError):
            raise InputError(f"is not a text file; {expected}", path) from None
        try:
            numbers = [float(word) for word in words]
        except ValueError:
            numbers = []
        if len(words) != 3 or len(numbers) != 3 or not all(math.isfinite(v) for v in numbers):
            shown = " ".join(words)[:60]
            raise InputError(f"holds {shown!r}; {expected}", path)
        if numbers[2] <= 0:
            raise InputError(
                f"gives a standard deviation of {numbers[2]}; expected a positive number of pixels",
                path,
            )
        return cls(mean_x=numbers[0], mean_y=numbers[1], std=numbers[2])


def fit_normalization(xy: np.ndarray) -> Normalization:
    """Fit mean x, mean y and the pooled std (population, ddof 0) of x and y, in pixels."""
    pairs = _as_pairs(xy)
    if pairs.size == 0 or not np.isfinite(pairs).all():
        raise ValueError("fitting a normalisation needs at least one point and no NaN or inf")
    mean = pairs.reshape(-1, 2).mean(axis=0)
    std = float(np.sqrt(np.mean((pairs - mean) ** 2)))
    if std == 0:
        raise ValueError("every point is the same: a standard deviation of 0 cannot normalise")
    return Normalization(mean_x=float(mean[0]), mean_y=float(mean[1]), std=std)


def normalize(xy: np.ndarray, norm: Normalization) -> np.ndarray:
    """Pixels to normalised units: ``(x - mean_x) / std``, ``(y - mean_y) / std``."""
    array = np.asarray(xy, dtype=np.float64)
    pairs = _as_pairs(array)
    return ((pairs - _mean(norm)) / norm.std).reshape(array.shape)


def denormalize(xy_norm: np.ndarray, norm: Normalization) -> np.ndarray:
    """Normalised units back to pixels: ``x * std + mean_x``, ``y * std + mean_y``."""
    array = np.asarray(xy_norm, dtype=np.float64)
    pairs = _as_pairs(array)
    return (pairs * norm.std + _mean(norm)).reshape(array.shape)


def _mean(norm: Normalization) -> np.ndarray:
    return np.array([norm.mean_x, norm.mean_y], dtype=np.float64)


def _as_pairs(xy: np.ndarray) -> np.ndarray:
    """View (..., 8, 2) or (..., 16) as (..., 8, 2)."""
    array = np.asarray(xy, dtype=np.float64)
    if array.ndim >= 2 and array.shape[-2:] == (N_JOINTS, 2):
        return array
    if array.ndim >= 1 and array.shape[-1] == 2 * N_JOINTS:
        return array.reshape(*array.shape[:-1], N_JOINTS, 2)
    raise ValueError(f"poses must have shape (..., 8, 2) or (..., 16), got {array.shape}")


__all__ = ["Normalization", "denormalize", "fit_normalization", "normalize"]
