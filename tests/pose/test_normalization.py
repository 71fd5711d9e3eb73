"""Normalisation to mean 0 / std 1 with one std shared by x and y, as the authors' file holds."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from m2p_eval.errors import InputError
from m2p_eval.pose.normalization import (
    Normalization,
    denormalize,
    fit_normalization,
    normalize,
)


def take(n_frames: int = 200, seed: int = 3) -> np.ndarray:
    """Pixels with different spreads in x and y, so a per-axis std would differ from ours."""
    rng = np.random.default_rng(seed)
    x = rng.normal(350, 90, size=(n_frames, 8))
    y = rng.normal(260, 30, size=(n_frames, 8))
    return np.stack([x, y], axis=-1)


def test_fit_gives_separate_means_and_one_pooled_std() -> None:
    xy = take()
    norm = fit_normalization(xy)
    assert norm.mean_x == pytest.approx(xy[..., 0].mean())
    assert norm.mean_y == pytest.approx(xy[..., 1].mean())
    # pooled std of centred x and y: the root of the mean of the two per-axis variances
    assert norm.std == pytest.approx(math.sqrt((xy[..., 0].var() + xy[..., 1].var()) / 2))

    z = normalize(xy, norm)
    assert z.shape == xy.shape and z.dtype == np.float64
    assert z[..., 0].mean() == pytest.approx(0, abs=1e-12)
    assert z[..., 1].mean() == pytest.approx(0, abs=1e-12)
    assert z.std() == pytest.approx(1)
    # one std for both axes: x keeps its wider spread, so the figure's aspect ratio is kept
    assert z[..., 0].std() / z[..., 1].std() == pytest.approx(xy[..., 0].std() / xy[..., 1].std())
    assert z[..., 0].std() > 1.2 and z[..., 1].std() < 0.6


def test_normalize_known_numbers_in_both_layouts() -> None:
    norm = Normalization(mean_x=10.0, mean_y=20.0, std=2.0)
    pairs = np.tile([14.0, 16.0], (3, 8, 1))
    np.testing.assert_array_equal(normalize(pairs, norm)[0, 0], [2.0, -2.0])
    flat = pairs.reshape(3, 16)
    np.testing.assert_array_equal(normalize(flat, norm), normalize(pairs, norm).reshape(3, 16))
    assert normalize(flat, norm).shape == (3, 16)
    np.testing.assert_array_equal(denormalize(np.zeros(16), norm)[:4], [10.0, 20.0, 10.0, 20.0])


def test_denormalize_inverts_normalize() -> None:
    xy = take(50)
    norm = fit_normalization(xy.reshape(50, 16))  # the flat layout fits the same numbers
    assert norm.to_dict() == pytest.approx(fit_normalization(xy).to_dict())
    np.testing.assert_allclose(denormalize(normalize(xy, norm), norm), xy, rtol=0, atol=1e-9)
    flat = xy.reshape(5, 10, 16)  # any leading shape
    np.testing.assert_allclose(denormalize(normalize(flat, norm), norm), flat, rtol=0, atol=1e-9)


def test_bad_shapes_and_degenerate_data() -> None:
    norm = Normalization(0.0, 0.0, 1.0)
    with pytest.raises(ValueError, match=r"\(\.\.\., 8, 2\) or \(\.\.\., 16\)"):
        normalize(np.zeros((3, 8, 3)), norm)
    with pytest.raises(ValueError, match="standard deviation of 0"):
        fit_normalization(np.ones((4, 8, 2)))
    with pytest.raises(ValueError, match="NaN"):
        fit_normalization(np.full((4, 8, 2), np.nan))
    with pytest.raises(ValueError, match="positive std"):
        Normalization(0.0, 0.0, 0.0)


def test_dict_round_trip_and_errors() -> None:
    norm = Normalization(mean_x=350.5, mean_y=267.25, std=85.5)
    assert norm.to_dict() == {"mean_x": 350.5, "mean_y": 267.25, "std": 85.5}
    assert Normalization.from_dict(norm.to_dict()) == norm
    with pytest.raises(InputError, match="lacks the field 'std'"):
        Normalization.from_dict({"mean_x": 1.0, "mean_y": 2.0})
    with pytest.raises(InputError, match="'mean_y' is 'abc'"):
        Normalization.from_dict({"mean_x": 1.0, "mean_y": "abc", "std": 1.0})
    with pytest.raises(InputError, match="'std' is -1"):
        Normalization.from_dict({"mean_x": 1.0, "mean_y": 2.0, "std": -1})


def test_the_authors_scale_factor_file(reference_dir: Path) -> None:
    norm = Normalization.from_scale_factor_file(reference_dir / "scale_factor.txt")
    assert (norm.mean_x, norm.mean_y, norm.std) == (350.899139, 267.102020, 85.514099)


def test_denormalize_reproduces_the_authors_pixels(reference_dir: Path) -> None:
    """Their pixels are int(smoothed * std + mean), x and y interleaved, 30 mean rows each end."""
    norm = Normalization.from_scale_factor_file(reference_dir / "scale_factor.txt")
    mozart = np.load(reference_dir / "outputs" / "Mozart_K545_Ch2_reference.npz")
    pixels = denormalize(mozart["smoothed"], norm).astype(np.int64).reshape(-1, 8, 2)
    np.testing.assert_array_equal(pixels, mozart["pixels"][30:-30])
    padding = denormalize(np.zeros((30, 16)), norm).astype(np.int64).reshape(-1, 8, 2)
    np.testing.assert_array_equal(padding, mozart["pixels"][:30])

    # Their float32 arithmetic puts one Schubert value a hair below an integer that float64
    # reaches (258.99999 vs 259): allow that single cell, off by one pixel.
    schubert = np.load(reference_dir / "outputs" / "Schubert_D960_Ch1_reference.npz")
    pixels = denormalize(schubert["smoothed"], norm).astype(np.int64).reshape(-1, 8, 2)
    difference = np.abs(pixels - schubert["pixels"][30:-30])
    assert difference.max() <= 1
    assert np.count_nonzero(difference) <= 1


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("350.9\n267.1\n", "holds '350.9 267.1'"),
        ("350.9\n267.1\n85.5\n1\n", "holds '350.9 267.1 85.5 1'"),
        ("350.9\nmean\n85.5\n", "holds '350.9 mean 85.5'"),
        ("350.9\n267.1\nnan\n", "holds '350.9 267.1 nan'"),
        ("350.9\n267.1\n0\n", "standard deviation of 0.0"),
    ],
)
def test_bad_scale_factor_files_name_the_file(tmp_path: Path, text: str, fragment: str) -> None:
    path = tmp_path / "scale_factor.txt"
    path.write_text(text)
    with pytest.raises(InputError) as error:
        Normalization.from_scale_factor_file(path)
    assert fragment in str(error.value)
    assert str(path) in str(error.value)
    with pytest.raises(InputError, match="does not exist"):
        Normalization.from_scale_factor_file(tmp_path / "absent.txt")
