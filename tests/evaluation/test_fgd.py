"""The Fréchet distance of motion features: the distance against its closed forms (identical
sets, a shift, one dimension) and an independent eigenvalue formula; the encoder trained
reproducibly from a seed; recorded motion at 0 from itself, nearer copies with little noise
than with more, nearer its own windows 7 frames later than the noisier copy, and nearer any of
these than a frozen copy."""

from __future__ import annotations

import numpy as np
import pytest

from m2p_eval.evaluation.fgd import FeatureEncoder, fgd, frechet_distance, train_encoder

FPS = 30.0


def test_frechet_distance_matches_its_closed_forms():
    rng = np.random.default_rng(0)
    a = rng.normal(0, 1, (400, 5)) @ rng.normal(0, 1, (5, 5))
    assert frechet_distance(a, a) == pytest.approx(0.0, abs=1e-8)
    shift = np.array([1.0, -2.0, 0.5, 0.0, 3.0])
    assert frechet_distance(a, a + shift) == pytest.approx(np.sum(shift**2), rel=1e-7)
    x, y = rng.normal(1.0, 2.0, (300, 1)), rng.normal(-0.5, 0.5, (250, 1))
    one_d = (x.mean() - y.mean()) ** 2 + (x.std(ddof=1) - y.std(ddof=1)) ** 2
    assert frechet_distance(x, y) == pytest.approx(one_d, rel=1e-9)
    b = rng.normal(0.3, 1.5, (350, 5))
    cov_a, cov_b = np.cov(a, rowvar=False), np.cov(b, rowvar=False)
    # trace((S_a S_b)^(1/2)) = sum of the square roots of the eigenvalues of S_a S_b
    root = np.sum(np.sqrt(np.clip(np.linalg.eigvals(cov_a @ cov_b).real, 0, None)))
    expected = np.sum((a.mean(0) - b.mean(0)) ** 2) + np.trace(cov_a + cov_b) - 2 * root
    assert frechet_distance(a, b) == pytest.approx(expected, rel=1e-7)


def _motions(seed: int, n: int = 6) -> list[np.ndarray]:
    """Swaying joints with take-to-take differences: (300 frames, 16) each."""
    rng = np.random.default_rng(seed)
    t = np.arange(300) / FPS
    motions = []
    for _ in range(n):
        phase, rate = rng.uniform(0, 6, 16), rng.uniform(0.3, 1.2, 16)
        motions.append(
            0.3 * np.sin(2 * np.pi * rate * t[:, None] + phase) + rng.normal(0, 0.02, (300, 16))
        )
    return motions


def test_the_encoder_is_reproducible_and_ranks_copies_of_the_recording(tmp_path):
    recorded = _motions(1)
    first, losses = train_encoder(recorded, FPS, seed=3, epochs=40, progress=False)
    again, _ = train_encoder(recorded, FPS, seed=3, epochs=40, progress=False)
    first.save(tmp_path / "a.pt")
    again.save(tmp_path / "b.pt")
    assert (tmp_path / "a.pt").read_bytes() == (tmp_path / "b.pt").read_bytes()
    assert losses[-1] < 0.5 * losses[0]  # it learned to reconstruct
    loaded = FeatureEncoder.load(tmp_path / "a.pt")
    assert loaded.provenance["seed"] == 3 and loaded.config.window_frames == 45
    np.testing.assert_allclose(loaded.features(recorded), first.features(recorded))

    def noisy(sd: float) -> list[np.ndarray]:
        rng = np.random.default_rng(4)
        return [m + rng.normal(0, sd, m.shape) for m in recorded]

    frozen = [np.repeat(m.mean(axis=0, keepdims=True), len(m), axis=0) for m in recorded]
    shifted = [m[7:] for m in recorded]  # the same motion, its windows 7 frames later
    assert fgd(loaded, recorded, recorded) == pytest.approx(0.0, abs=1e-6)
    distances = [fgd(loaded, recorded, motion) for motion in (noisy(0.05), noisy(0.2), frozen)]
    assert 0 < distances[0] < distances[1] < distances[2], distances
    assert fgd(loaded, recorded, shifted) < distances[1], fgd(loaded, recorded, shifted)


def test_too_little_motion_is_refused():
    from m2p_eval.errors import InputError

    with pytest.raises(InputError, match="at least 8"):
        train_encoder([np.zeros((50, 16))], FPS, progress=False)
