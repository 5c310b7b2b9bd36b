"""Actor export: ONNX (onnxruntime parity with torch) and TorchScript (parity), any batch size."""

from __future__ import annotations

import numpy as np
import onnxruntime as ort
import pytest
import torch as th
from toy_envs import ToyParallelEnv

from sb3_mapf import MADDPG, make_vec_env
from sb3_mapf.export import export_onnx, export_torchscript


@pytest.fixture(params=["discrete", "box"])
def model(request):
    venv = make_vec_env(ToyParallelEnv, n_envs=1, seed=0, n_agents=2, action=request.param)
    model = MADDPG(
        "MlpPolicy", venv, policy_kwargs=dict(net_arch=dict(pi=[32, 32], qf=[8])), seed=0, device="cpu"
    )
    # random weights large enough that the outputs differ clearly between observations
    with th.no_grad():
        for p in model.actor.parameters():
            p.normal_(0, 0.5)
    return model


def test_onnx_parity(model, tmp_path):
    path = export_onnx(model, tmp_path / "actor.onnx")
    session = ort.InferenceSession(str(path))
    for batch in (1, 7):
        obs = np.random.default_rng(batch).normal(size=(batch, 6)).astype(np.float32)
        (onnx_actions,) = session.run(None, {"obs": obs})
        torch_actions, _ = model.predict(obs, deterministic=True)
        if model.policy.discrete:
            assert onnx_actions.dtype == np.int64
            np.testing.assert_array_equal(onnx_actions, torch_actions)
        else:
            np.testing.assert_allclose(onnx_actions, torch_actions, atol=1e-5)


def test_torchscript_parity(model, tmp_path):
    path = export_torchscript(model, tmp_path / "actor.pt")
    scripted = th.jit.load(str(path))
    obs = np.random.default_rng(0).normal(size=(5, 6)).astype(np.float32)
    actions = scripted(th.as_tensor(obs)).numpy()
    expected, _ = model.predict(obs, deterministic=True)
    if model.policy.discrete:
        np.testing.assert_array_equal(actions, expected)
    else:
        np.testing.assert_allclose(actions, expected, atol=1e-6)
    # export works on a copy: the model keeps training mode and gradients
    assert all(p.requires_grad for p in model.actor.parameters())
