"""Import the authors' pretrained Chainer network (ISMIR 2019 tutorial) into a MIDI2Pose checkpoint.

Their tutorial network is the paper's architecture without the metric branch. Two Chainer
conventions need translating:

- ``chainer.links.LSTM`` keeps its four gates interleaved per unit (row ``4 j + g`` for unit ``j``,
  gate ``g`` in the order cell input ``a``, input ``i``, forget ``f``, output ``o``), where PyTorch
  stacks whole blocks in the order ``i, f, g(=a), o``. Its lateral (hidden-to-hidden) weight has no
  bias, and its first step starts from a zero state, as PyTorch's does.
- Batch norm uses the running statistics (``avg_mean``, ``avg_var``) and epsilon 2e-5.
"""

from __future__ import annotations

import hashlib
import zipfile
from pathlib import Path

import numpy as np
import torch

from m2p_eval.errors import InputError
from m2p_eval.model.checkpoint import Checkpoint
from m2p_eval.model.network import GenerationSettings, MIDI2Pose, ModelConfig
from m2p_eval.pose.normalization import Normalization

# Position of PyTorch's gate blocks (i, f, g, o) within Chainer's interleaved layout (a, i, f, o).
_CHAINER_GATE_FOR_TORCH = [1, 2, 0, 3]

AUTHORS_CONFIG = ModelConfig(use_beats=False)
AUTHORS_SETTINGS = GenerationSettings(smoothing_frames=7, edge="authors", truncate_pixels=True)

_REQUIRED_KEYS = (
    "conv_1/W",
    "conv_1/b",
    "bn_1/gamma",
    "bn_1/beta",
    "bn_1/avg_mean",
    "bn_1/avg_var",
    "conv_2/W",
    "conv_2/b",
    "bn_2/gamma",
    "bn_2/beta",
    "bn_2/avg_mean",
    "bn_2/avg_var",
    "linear_1/W",
    "linear_1/b",
    "lstm_1/upward/W",
    "lstm_1/upward/b",
    "lstm_1/lateral/W",
    "lstm_2/upward/W",
    "lstm_2/upward/b",
    "lstm_2/lateral/W",
    "fc_out/W",
    "fc_out/b",
)


def _gates_to_torch(weight: np.ndarray) -> np.ndarray:
    """Reorder Chainer's interleaved LSTM gate rows (4H, ...) into PyTorch's stacked blocks."""
    hidden = weight.shape[0] // 4
    interleaved = weight.reshape((hidden, 4) + weight.shape[1:])
    return np.concatenate([interleaved[:, g] for g in _CHAINER_GATE_FOR_TORCH], axis=0)


def load_chainer_weights(path: str | Path) -> dict[str, np.ndarray]:
    """Read the authors' ``.npz``; one clear error if it is not their network."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file.", path)
    not_npz = f"{path} is not a NumPy .npz weight file (a zip archive of arrays)"
    if not zipfile.is_zipfile(path):
        raise InputError(
            f"{not_npz}; expected the authors' network, such as its weights.npz.", path
        )
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {key: npz[key] for key in npz.files}
    except Exception as error:  # noqa: BLE001 - numpy raises many kinds for a broken archive
        raise InputError(f"{not_npz}: {type(error).__name__}.", path) from None
    missing = [key for key in _REQUIRED_KEYS if key not in arrays]
    if missing:
        raise InputError(
            f"{path} is not the authors' Skeleton Pianist network: it lacks {', '.join(missing[:4])}"
            + (" and more." if len(missing) > 4 else "."),
            path,
        )
    return arrays


def state_dict_from_chainer(arrays: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
    """Map the Chainer arrays onto :class:`MIDI2Pose` parameter names."""
    t = lambda a: torch.from_numpy(np.ascontiguousarray(a, dtype=np.float32))  # noqa: E731
    state: dict[str, torch.Tensor] = {}
    for i in (1, 2):
        conv, norm = f"performance.convs.{i - 1}", f"performance.norms.{i - 1}"
        state[f"{conv}.weight"] = t(arrays[f"conv_{i}/W"])
        state[f"{conv}.bias"] = t(arrays[f"conv_{i}/b"])
        state[f"{norm}.weight"] = t(arrays[f"bn_{i}/gamma"])
        state[f"{norm}.bias"] = t(arrays[f"bn_{i}/beta"])
        state[f"{norm}.running_mean"] = t(arrays[f"bn_{i}/avg_mean"])
        state[f"{norm}.running_var"] = t(arrays[f"bn_{i}/avg_var"])
        count = arrays.get(f"bn_{i}/N", np.array(0))
        state[f"{norm}.num_batches_tracked"] = torch.tensor(int(count), dtype=torch.long)
    state["performance.linear.weight"] = t(arrays["linear_1/W"])
    state["performance.linear.bias"] = t(arrays["linear_1/b"])
    for i in (1, 2):
        prefix = f"lstms.{i - 1}"
        upward_b = arrays[f"lstm_{i}/upward/b"]
        state[f"{prefix}.weight_ih_l0"] = t(_gates_to_torch(arrays[f"lstm_{i}/upward/W"]))
        state[f"{prefix}.weight_hh_l0"] = t(_gates_to_torch(arrays[f"lstm_{i}/lateral/W"]))
        state[f"{prefix}.bias_ih_l0"] = t(_gates_to_torch(upward_b))
        state[f"{prefix}.bias_hh_l0"] = torch.zeros(upward_b.shape[0])
    state["output.weight"] = t(arrays["fc_out/W"])
    state["output.bias"] = t(arrays["fc_out/b"])
    return state


def import_authors_weights(weights_path: str | Path, scale_factor_path: str | Path) -> Checkpoint:
    """The authors' network and de-normalisation as a checkpoint of ours."""
    weights_path = Path(weights_path)
    arrays = load_chainer_weights(weights_path)
    normalization = Normalization.from_scale_factor_file(scale_factor_path)
    model = MIDI2Pose(AUTHORS_CONFIG)
    try:
        model.load_state_dict(state_dict_from_chainer(arrays))
    except RuntimeError as error:
        raise InputError(
            f"{weights_path}: the weights do not fit the tutorial network's sizes ({error}).",
            weights_path,
        ) from None
    model.eval()
    digest = hashlib.sha256(weights_path.read_bytes()).hexdigest()
    return Checkpoint(
        model=model,
        normalization=normalization,
        settings=AUTHORS_SETTINGS,
        training_data={
            "source": "the authors' pretrained Skeleton Pianist network (ISMIR 2019 tutorial)",
            "weights_file": weights_path.name,
            "weights_sha256": digest,
            "scale_factor_file": Path(scale_factor_path).name,
        },
    )
