"""The loss's motion terms against a loop over frames, and the objectives by name."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from m2p_eval.model.config import OBJECTIVES, TrainConfig, with_objective
from m2p_eval.model.train import motion_terms

FPS = 30.0


def reference_terms(out, target, mask, fps, velocity_w, acceleration_w, energy_w):
    """The three terms by loops: 7-frame moving averages inside the take, finite differences,
    each joint's mean speed over the take's frames."""
    batch, frames, channels = out.shape

    def smooth(x, m):
        values = [x[t : t + 7].mean(axis=0) for t in range(frames - 6)]
        whole = [bool(m[t : t + 7].all()) for t in range(frames - 6)]
        return np.array(values), np.array(whole)

    v_err, v_n, a_err, a_n, e_err, e_n = 0.0, 0, 0.0, 0, 0.0, 0
    for b in range(batch):
        so, valid = smooth(out[b], mask[b, :, 0])
        st, _ = smooth(target[b], mask[b, :, 0])
        vo, vt = np.diff(so, axis=0) * fps, np.diff(st, axis=0) * fps
        valid_v = valid[1:] & valid[:-1]
        v_err += np.abs(vo - vt)[valid_v].sum()
        v_n += valid_v.sum() * channels
        ao, at = np.diff(vo, axis=0) * fps, np.diff(vt, axis=0) * fps
        valid_a = valid_v[1:] & valid_v[:-1]
        a_err += np.abs(ao - at)[valid_a].sum()
        a_n += valid_a.sum() * channels
        if valid_v.any():
            for j in range(channels // 2):
                means = [
                    np.sqrt(v[valid_v, 2 * j] ** 2 + v[valid_v, 2 * j + 1] ** 2 + 1e-8).mean()
                    for v in (vo, vt)
                ]
                e_err += abs(np.log(means[0] + 1e-4) - np.log(means[1] + 1e-4))
                e_n += 1
    return velocity_w * v_err / v_n + acceleration_w * a_err / a_n + energy_w * e_err / e_n


@pytest.mark.parametrize(
    "weights", [(1.0, 0.0, 0.0), (0.0, 0.5, 0.0), (0.0, 0.0, 2.0), (0.3, 0.01, 1.0)]
)
def test_the_terms_equal_a_loop_over_frames(weights):
    rng = np.random.default_rng(3)
    out = rng.normal(size=(3, 40, 16)).cumsum(axis=1) * 0.05
    target = rng.normal(size=(3, 40, 16)).cumsum(axis=1) * 0.05
    mask = np.ones((3, 40, 1))
    mask[1, 31:] = 0  # a take that ends inside the chunk
    mask[2, 4:] = 0  # one too short for any whole window: no velocity at all
    config = TrainConfig(
        velocity_weight=weights[0], acceleration_weight=weights[1], speed_weight=weights[2]
    )
    as_tensor = lambda a: torch.tensor(a, dtype=torch.float64)  # noqa: E731
    value = motion_terms(as_tensor(out), as_tensor(target), as_tensor(mask), FPS, config)
    expected = reference_terms(out, target, mask, FPS, *weights)
    assert float(value) == pytest.approx(expected, rel=1e-9)


def test_the_paper_loss_has_no_terms_and_the_same_motion_costs_nothing():
    rng = np.random.default_rng(4)
    out = torch.tensor(rng.normal(size=(2, 30, 16)))
    mask = torch.ones(2, 30, 1, dtype=torch.float64)
    assert motion_terms(out, out * 2, mask, FPS, TrainConfig()) == 0.0
    lively = with_objective(TrainConfig(), "lively")
    assert float(motion_terms(out, out.clone(), mask, FPS, lively)) == pytest.approx(0.0, abs=1e-9)
    # shifting the poses changes no velocity; halving them halves the speeds: log 2 a joint
    # (but for the floor of 1e-4 units/s)
    assert float(motion_terms(out + 3.0, out, mask, FPS, lively)) == pytest.approx(0.0, abs=1e-6)
    speed_only = TrainConfig(speed_weight=1.0)
    assert float(motion_terms(out * 0.5, out, mask, FPS, speed_only)) == pytest.approx(
        np.log(2.0), rel=1e-3
    )


def test_objectives_by_name_and_custom_weights():
    assert TrainConfig().objective == "paper" and OBJECTIVES["paper"] == {}
    lively = with_objective(TrainConfig(seed=5), "lively")
    assert lively.seed == 5 and lively.objective == "lively"
    assert (lively.velocity_weight, lively.speed_weight) == (
        OBJECTIVES["lively"]["velocity_weight"],
        OBJECTIVES["lively"]["speed_weight"],
    )
    same = with_objective(TrainConfig(), "lively", velocity_weight=lively.velocity_weight)
    assert same.objective == "lively"
    custom = with_objective(TrainConfig(), "paper", speed_weight=0.5)
    assert custom.objective == "custom" and custom.speed_weight == 0.5
    with pytest.raises(ValueError, match="unknown objective"):
        with_objective(TrainConfig(), "wild")
