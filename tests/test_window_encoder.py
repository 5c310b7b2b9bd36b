"""The shared actor's architectures: ``"mlp"`` unchanged, ``"cnn"`` reading the 9x9 maps as images.

Exact expectations: parameter counts by hand, the default actor equal to the MLP it always was, the
encoder's input checked with hand-set kernels (identity and a one-cell shift), save/load round trips
with identical actions and the arch in the plain-data member, a tiny MADDPG learn, clear errors.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.torch_layers import create_mlp
from torch import nn

from sb3_mapf import MADDPG, make_vec_env, predict_actions
from sb3_mapf.config import ExperimentConfig, load_config
from sb3_mapf.envs import mapf_v0
from sb3_mapf.envs.layout import OBS_LAYOUT, PERSONAL_SIZE, WINDOW_CELLS, obs_layout
from sb3_mapf.maddpg.model_file import PLAIN_MEMBER
from sb3_mapf.maddpg.policies import SharedActor
from sb3_mapf.maddpg.window_encoder import ACTOR_ARCHS, CONV_CHANNELS, WindowEncoder, window_layout
from sb3_mapf.training.train import algo_kwargs

ROOT = Path(__file__).resolve().parents[1]
PAPER = OBS_LAYOUT.size  # 279
BOTH = obs_layout(("cost_to_go", "neighbour_motion")).size  # 441


def _mlp_weights(sizes: list[int]) -> int:
    return sum(a * b + b for a, b in zip(sizes[:-1], sizes[1:], strict=True))


def test_layout_sizes():
    assert (PAPER, BOTH) == (36 + 3 * 81, 36 + 5 * 81)
    assert window_layout(PAPER) is OBS_LAYOUT
    assert window_layout(PAPER + WINDOW_CELLS).size == PAPER + WINDOW_CELLS
    assert window_layout(BOTH) == obs_layout(("cost_to_go", "neighbour_motion"))


def test_mlp_default_is_the_old_actor():
    # the pre-option actor: one Sequential of create_mlp, built right after the seed
    th.manual_seed(3)
    old = nn.Sequential(*create_mlp(PAPER, 5, [128, 128], nn.ReLU, squash_output=False))
    th.manual_seed(3)
    new = SharedActor(PAPER, 5, [128, 128], squash=False)
    assert new.arch == "mlp" and new.encoder is None
    assert list(new.state_dict()) == ["mu." + k for k in old.state_dict()]
    assert sum(p.numel() for p in new.parameters()) == _mlp_weights([PAPER, 128, 128, 5]) == 52997
    obs = th.rand(7, PAPER)
    assert th.equal(new(obs), old(obs))


@pytest.mark.parametrize("obs_dim, maps", [(PAPER, 3), (PAPER + WINDOW_CELLS, 4), (BOTH, 5)])
def test_cnn_shapes_and_weights(obs_dim, maps):
    actor = SharedActor(obs_dim, 5, [128, 128], squash=False, arch="cnn")
    assert actor.encoder.n_maps == maps
    c1, c2 = CONV_CHANNELS
    assert actor.encoder.out_dim == c2 * 81 + PERSONAL_SIZE == 2628
    conv = (maps * 9 * c1 + c1) + (c1 * 9 * c2 + c2)
    assert sum(p.numel() for p in actor.parameters()) == conv + _mlp_weights([2628, 128, 128, 5])
    obs = th.rand(4, 6, obs_dim)  # (batch, agents, obs): any leading dimensions
    out = actor(obs)
    assert out.shape == (4, 6, 5)
    # each agent's action is its own observation's: same as one row at a time
    assert th.allclose(out[2, 3], actor(obs[2, 3][None])[0], atol=1e-6)
    assert SharedActor(obs_dim, 5, [16], squash=True, arch="cnn")(obs).abs().max() <= 1.0


def test_encoder_reads_the_maps_as_9x9_images():
    layout = obs_layout(("cost_to_go",))
    obs = th.rand(3, layout.size)
    enc = WindowEncoder(layout.size, nn.Identity, channels=(4,))
    with th.no_grad():
        enc.conv[0].bias.zero_()
        enc.conv[0].weight.zero_()
        for c in range(4):
            enc.conv[0].weight[c, c, 1, 1] = 1.0  # identity kernel
    out = enc(obs)
    maps = th.cat([obs[:, layout.lattice], obs[:, layout.cost_to_go]], dim=1)
    assert th.equal(out[:, : 4 * 81], maps)
    assert th.equal(out[:, 4 * 81 :], obs[:, layout.personal])
    with th.no_grad():  # now each output cell reads the cell one column to its right (zero past the edge)
        enc.conv[0].weight.zero_()
        for c in range(4):
            enc.conv[0].weight[c, c, 1, 2] = 1.0
    shifted = th.zeros(3, 4, 9, 9)
    shifted[..., :, :8] = maps.reshape(3, 4, 9, 9)[..., :, 1:]
    assert th.equal(enc(obs)[:, : 4 * 81], shifted.reshape(3, -1))


def test_errors():
    allowed = r"\['mlp', 'cnn', 'greedy_prior'\]"
    with pytest.raises(ValueError, match=rf"actor_arch must be one of {allowed}, got 'rnn'"):
        SharedActor(PAPER, 5, [16], arch="rnn")
    with pytest.raises(ValueError, match=r"100 values match no layout \(sizes: 279 \(paper\), 360"):
        SharedActor(100, 5, [16], arch="cnn")
    for arch in set(ACTOR_ARCHS) - {"greedy_prior"}:  # that one needs the cost_to_go channel
        with pytest.raises(ValueError, match=r"observations of 279 values, got shape \(2, 360\)"):
            SharedActor(PAPER, 5, [16], arch=arch)(th.zeros(2, 360))
    venv = make_vec_env("mapf_v0", n_envs=1, seed=0, n_agents=2)
    with pytest.raises(ValueError, match=rf"actor_arch must be one of {allowed}, got 'conv'"):
        MADDPG("MlpPolicy", venv, policy_kwargs=dict(actor_arch="conv"), device="cpu")


@pytest.mark.parametrize("activation", [None, nn.Tanh])
def test_learn_save_load_round_trip(tmp_path, activation):
    # with a class among the policy kwargs SB3 pickles them, and the plain member describes them instead
    extra = {} if activation is None else {"activation_fn": activation}
    venv = make_vec_env("mapf_v0", n_envs=1, seed=0, n_agents=3, map_name="env1")
    model = MADDPG(
        "MlpPolicy",
        venv,
        batch_size=16,
        learning_starts=20,
        buffer_size=200,
        policy_kwargs=dict(net_arch=dict(pi=[16], qf=[16]), actor_arch="cnn", **extra),
        seed=0,
        device="cpu",
    )
    assert model.policy.actor.arch == model.policy.actor_target.arch == "cnn"
    before = {k: v.clone() for k, v in model.policy.actor.state_dict().items()}
    model.learn(60)  # 40 updates of actor and critic through the encoder
    after = model.policy.actor.state_dict()
    assert any(not th.equal(before[k], after[k]) for k in after if k.startswith("encoder."))
    obs = np.random.default_rng(0).random((12, PAPER), dtype=np.float32)
    expected, _ = model.predict(obs, deterministic=True)
    model.save(tmp_path / "cnn.zip")

    with zipfile.ZipFile(tmp_path / "cnn.zip") as archive:
        data = json.loads(archive.read("data"))
        plain = json.loads(archive.read(PLAIN_MEMBER))
    if activation is None:  # plain JSON already: SB3 keeps it in ``data`` as it is
        assert data["policy_kwargs"]["actor_arch"] == "cnn"
    else:
        assert ["actor_arch", "cnn"] in plain["entries"]["policy_kwargs"]["v"]
    loaded = MADDPG.load(tmp_path / "cnn.zip", device="cpu")  # no trust_pickle: nothing is unpickled
    assert loaded.policy.actor.arch == "cnn"
    for k, v in model.policy.actor.state_dict().items():
        assert th.equal(loaded.policy.actor.state_dict()[k], v)
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], expected)

    env = mapf_v0.parallel_env(n_agents=7, map_name="env1")  # another team size
    obs7, _ = env.reset(seed=1)
    actions = predict_actions(loaded, obs7)
    assert len(actions) == 7
    assert list(actions.values()) == list(model.predict(np.stack(list(obs7.values())))[0])


def test_config_passes_actor_arch():
    config = ExperimentConfig.model_validate(
        {"algo": {"actor_net": [32], "kwargs": {"policy_kwargs": {"actor_arch": "cnn"}}}}
    )
    assert algo_kwargs(config.algo)["policy_kwargs"] == {
        "net_arch": {"pi": [32], "qf": [512] * 4},
        "actor_arch": "cnn",
    }
    # on the command line: --set algo.kwargs.policy_kwargs.actor_arch=cnn joins the recipe's kwargs
    override = ["algo.kwargs.policy_kwargs.actor_arch=cnn"]
    recipe = load_config(ROOT / "configs" / "movingai-train.yaml", override)
    kwargs = algo_kwargs(recipe.algo)["policy_kwargs"]
    assert kwargs["actor_arch"] == "cnn" and kwargs["critic_k"] == 4


def test_k_nearest_matd3_with_extras_learns_and_exports(tmp_path):
    from sb3_mapf import MATD3
    from sb3_mapf.export import export_torchscript

    venv = make_vec_env("mapf_v0", n_envs=1, seed=0, n_agents=3, map_name="env1", obs_extras=("cost_to_go",))
    model = MATD3(
        "KNearestPolicy",
        venv,
        batch_size=8,
        learning_starts=10,
        buffer_size=100,
        policy_kwargs=dict(net_arch=[16], actor_arch="cnn", critic_k=2),
        seed=0,
        device="cpu",
    )
    model.learn(30)
    assert model.policy.actor.encoder.n_maps == 4  # the lattice and cost_to_go
    obs = np.random.default_rng(1).random((9, PAPER + WINDOW_CELLS), dtype=np.float32)
    scripted = th.jit.load(str(export_torchscript(model, tmp_path / "actor.pt")))
    np.testing.assert_array_equal(scripted(th.as_tensor(obs)).numpy(), model.predict(obs)[0])
