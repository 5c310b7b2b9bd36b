"""Export the shared actor for deployment on robots: ONNX and TorchScript.

The exported graph maps a batch of observations ``(batch, obs_dim)`` float32 to the executed actions:
``int64`` indices (argmax of the 9 outputs) for Discrete action spaces, float32 actions scaled to the
Box bounds otherwise. The batch axis is dynamic, so one robot (batch 1) or a whole team can be served.
Only the actor is exported: the central critic is training-only.
"""

from __future__ import annotations

import pathlib
import warnings

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm
from torch import nn

__all__ = ["ExportableActor", "export_onnx", "export_torchscript"]


class ExportableActor(nn.Module):
    """The shared actor plus the post-processing of ``predict``: ``obs -> action``.

    :param model: a trained MADDPG / MATD3 model
    """

    def __init__(self, model: BaseAlgorithm):
        super().__init__()
        policy = model.policy
        if not hasattr(policy, "actor"):
            raise TypeError(f"{type(model).__name__} has no shared actor to export")
        # a copy on the CPU in eval mode, so that exporting never changes the model being trained
        self.actor = _cpu_copy(policy.actor)
        self.discrete = isinstance(model.action_space, spaces.Discrete)
        self.obs_dim = int(model.observation_space.shape[0])
        if not self.discrete:
            low = th.as_tensor(model.action_space.low, dtype=th.float32)
            high = th.as_tensor(model.action_space.high, dtype=th.float32)
        else:
            low, high = th.zeros(1), th.zeros(1)
        self.register_buffer("low", low)
        self.register_buffer("high", high)

    def forward(self, obs: th.Tensor) -> th.Tensor:
        out = self.actor(obs)
        if self.discrete:
            return out.argmax(dim=-1)
        return self.low + 0.5 * (out + 1.0) * (self.high - self.low)


def _cpu_copy(module: nn.Module) -> nn.Module:
    import copy

    clone = copy.deepcopy(module).to("cpu")
    clone.eval()
    for p in clone.parameters():
        p.requires_grad_(False)
    return clone


def export_onnx(
    model: BaseAlgorithm, path: str | pathlib.Path, opset: int = 17, dynamo: bool = False
) -> pathlib.Path:
    """Write the actor as an ONNX graph (input ``obs`` ``(batch, obs_dim)``, output ``action``).

    :param model: trained MADDPG / MATD3 model
    :param path: output file (``.onnx``)
    :param opset: ONNX opset
    :param dynamo: use torch's dynamo exporter (torch >= 2.9 default). ``False`` (default) uses the
        TorchScript-based exporter, which handles this small MLP exactly and needs no onnxscript.
    :return: the path written
    """
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    module = ExportableActor(model)
    example = th.zeros(2, module.obs_dim, dtype=th.float32)
    with warnings.catch_warnings():
        # the legacy exporter is deprecated in torch 2.9+: a warning, not an error
        warnings.simplefilter("ignore", category=DeprecationWarning)
        warnings.simplefilter("ignore", category=FutureWarning)
        kwargs = dict(
            input_names=["obs"],
            output_names=["action"],
            opset_version=opset,
            dynamo=dynamo,
        )
        if dynamo:
            kwargs["dynamic_shapes"] = {"obs": {0: th.export.Dim("batch")}}
        else:
            kwargs["dynamic_axes"] = {"obs": {0: "batch"}, "action": {0: "batch"}}
        th.onnx.export(module, (example,), str(path), **kwargs)
    return path


def export_torchscript(model: BaseAlgorithm, path: str | pathlib.Path) -> pathlib.Path:
    """Write the actor as a TorchScript module (``torch.jit.load(path)(obs)`` gives the actions).

    :param model: trained MADDPG / MATD3 model
    :param path: output file (``.pt``)
    :return: the path written
    """
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    module = ExportableActor(model)
    example = th.as_tensor(np.zeros((2, module.obs_dim), dtype=np.float32))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", category=DeprecationWarning)
        scripted = th.jit.trace(module, example)
    scripted.save(str(path))
    return path
