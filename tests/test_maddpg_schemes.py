"""Action schemes of MADDPG/MATD3: seeded runs that must not change, and the expert slice from the env.

``tests/data/scheme_reference.npz`` holds the final parameters (actor, critic and targets, in
``state_dict`` order) and the stored action vectors of short seeded runs, one per action scheme and
algorithm, recorded by ``python tests/scheme_reference.py --write`` with the algorithms of commit
``4ca5419``, whose runs equalled, byte for byte on the machine that recorded the earlier digests, those
of the code before the action schemes became objects (``cc82b5c``).

They are compared within a tolerance, not as bytes: float32 results depend on the CPU's kernels
(the width of the vector units that torch and MKL pick decides the order of the sums). Measured on
one machine by forcing other kernels (``ATEN_CPU_CAPABILITY=default``, ``MKL_ENABLE_INSTRUCTIONS=SSE4_2``
against AVX2): every run's parameters moved by at most 4.2e-7 of the run's largest parameter and the
actions by at most 3.0e-7, a few float32 ulps, with the same discrete choices. The tolerance is
:data:`RTOL` = 1e-5 of the largest value (about 25x that), and
:func:`test_the_tolerance_sees_a_real_change` shows that a real change (the soft-update rate 1 %
off) falls far outside it, so the comparison still catches a refactor that changes a result.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.noise import NormalActionNoise
from toy_envs import ToyParallelEnv

from sb3_mapf import MADDPG, MATD3, make_vec_env
from sb3_mapf.maddpg import (
    ACTION_SCHEMES,
    BoxActions,
    GaussianArgmax,
    GumbelSoftmax,
    IndependentCritic,
    IndependentPolicy,
)
from sb3_mapf.maddpg.action_schemes import action_scheme_class


class GuidedLayout(NamedTuple):
    """What :class:`GuidedToyEnv` publishes as ``obs_layout`` (``mapf_v0``'s ObsLayout names the same)."""

    expert: slice


class GuidedToyEnv(ToyParallelEnv):
    """The toy line world with a guide: ``obs[5:8]`` is the one-hot of the move towards the target."""

    obs_layout = GuidedLayout(expert=slice(5, 8))

    def __init__(self, **kwargs: Any):
        super().__init__(obs_dim=8, **kwargs)

    def _obs(self, i: int) -> np.ndarray:
        obs = super()._obs(i)
        obs[5 + 1 + int(np.sign(self.target[i] - self.pos[i]))] = 1.0  # 0 left, 1 stay, 2 right
        return obs


TINY = dict(
    batch_size=16,
    learning_starts=30,
    buffer_size=500,
    policy_kwargs=dict(net_arch=dict(pi=[16], qf=[16])),
    seed=0,
    device="cpu",
)
GUIDED = dict(expert_action_slice=(5, 8), warmup_expert_prob=0.5, bc_pretrain_steps=5, bc_coef=0.5)

GA, GS = {"action_scheme": "gaussian_argmax"}, {"action_scheme": "gumbel_softmax"}
#: name -> (algorithm, policy, env class, action, algorithm kwargs)
RUNS: dict[str, tuple[type, str, type, str, dict[str, Any]]] = {
    "maddpg_gaussian_argmax": (MADDPG, "MlpPolicy", ToyParallelEnv, "discrete", GA),
    "maddpg_gumbel_softmax": (MADDPG, "MlpPolicy", ToyParallelEnv, "discrete", GS),
    "maddpg_box": (MADDPG, "MlpPolicy", ToyParallelEnv, "box", {}),
    "matd3_gaussian_argmax": (MATD3, "MlpPolicy", ToyParallelEnv, "discrete", GA),
    "matd3_gumbel_softmax": (MATD3, "MlpPolicy", ToyParallelEnv, "discrete", GS),
    "matd3_box_action_noise": (MATD3, "MlpPolicy", ToyParallelEnv, "box", {"action_noise": "normal"}),
    "maddpg_gaussian_argmax_guided": (MADDPG, "MlpPolicy", GuidedToyEnv, "discrete", {**GA, **GUIDED}),
    "matd3_gumbel_softmax_guided": (MATD3, "MlpPolicy", GuidedToyEnv, "discrete", {**GS, **GUIDED}),
    "maddpg_independent": (MADDPG, "IndependentPolicy", ToyParallelEnv, "discrete", GA),
}


def train_run(name: str, total_timesteps: int = 300, **overrides: Any) -> Any:
    """The seeded run ``name`` of :data:`RUNS`: 2 copies of 3 agents, ``total_timesteps`` agent-steps."""
    algo, policy, env_class, action, kwargs = RUNS[name]
    kwargs = {**TINY, **kwargs, **overrides}
    if kwargs.get("action_noise") == "normal":
        kwargs["action_noise"] = NormalActionNoise(np.zeros(2), 0.3 * np.ones(2))
    venv = make_vec_env(env_class, n_envs=2, seed=0, n_agents=3, action=action)
    return algo(policy, venv, **kwargs).learn(total_timesteps)


REFERENCE = Path(__file__).resolve().parent / "data" / "scheme_reference.npz"
#: Tolerance of the comparison, as a fraction of the largest value compared (see the module docstring).
RTOL = 1e-5


def outcome(model: Any) -> dict[str, np.ndarray]:
    """Every parameter and buffer of the policy (in ``state_dict`` order) and the stored action vectors."""
    params = [t.detach().cpu().numpy().ravel() for t in model.policy.state_dict().values()]
    buf = model.replay_buffer
    actions = buf.actions[: buf.buffer_size if buf.full else buf.pos]
    return {
        "params": np.concatenate(params).astype(np.float64),
        "actions": actions.astype(np.float64).ravel(),
    }


def close_to(got: dict[str, np.ndarray], want: dict[str, np.ndarray]) -> None:
    """Equal within :data:`RTOL` of each array's largest value (and of the same shape)."""
    for key in ("params", "actions"):
        assert got[key].shape == want[key].shape, f"{key}: shape {got[key].shape} != {want[key].shape}"
        np.testing.assert_allclose(
            got[key], want[key], rtol=0, atol=RTOL * np.abs(want[key]).max(), err_msg=key
        )


def reference(name: str) -> dict[str, np.ndarray]:
    with np.load(REFERENCE) as data:
        return {key: data[f"{name}/{key}"] for key in ("params", "actions")}


@pytest.mark.parametrize("name", list(RUNS))
def test_seeded_runs_match_the_reference(name):
    close_to(outcome(train_run(name)), reference(name))


def test_the_tolerance_sees_a_real_change():
    """A soft-update rate 1 % off is a real change: it lands far outside the tolerance."""
    want = reference("maddpg_gaussian_argmax")
    changed = outcome(train_run("maddpg_gaussian_argmax", tau=0.0101))
    spread = np.abs(changed["params"] - want["params"]).max() / np.abs(want["params"]).max()
    assert spread > 30 * RTOL, spread
    with pytest.raises(AssertionError):
        close_to(changed, want)


# -- the expert slice from the env's obs_layout -------------------------------------------------------
def test_guided_run_reads_the_expert_slice_from_the_env():
    model = train_run("maddpg_gaussian_argmax_guided", expert_action_slice=None)
    assert model.expert_action_slice == (5, 8)
    # the same run as with the explicit slice
    close_to(outcome(model), reference("maddpg_gaussian_argmax_guided"))


def test_warmup_follows_the_env_guide_and_the_argument_overrides_it():
    venv = make_vec_env(GuidedToyEnv, n_envs=2, seed=0, n_agents=3)
    model = MADDPG("MlpPolicy", venv, **{**TINY, "learning_starts": 10_000}, warmup_expert_prob=1.0)
    model.learn(120)
    buf = model.replay_buffer
    obs = buf._decode([p[: buf.pos] for p in buf.observations])
    np.testing.assert_array_equal(buf.actions[: buf.pos].argmax(-1), obs[..., 5:8].argmax(-1))
    override = MADDPG("MlpPolicy", venv, **TINY, warmup_expert_prob=1.0, expert_action_slice=(2, 5))
    assert override.expert_action_slice == (2, 5)


def test_env_slice_is_read_only_for_guidance_and_checked_like_the_argument(tmp_path):
    venv = make_vec_env(GuidedToyEnv, n_envs=1, seed=0, n_agents=2)
    assert MADDPG("MlpPolicy", venv, **TINY).expert_action_slice is None
    model = MADDPG("MlpPolicy", venv, **TINY, bc_coef=0.5)
    model.save(tmp_path / "m.zip")
    assert MADDPG.load(tmp_path / "m.zip", device="cpu").expert_action_slice == (5, 8)

    class WrongLayoutEnv(GuidedToyEnv):
        obs_layout = GuidedLayout(expert=slice(5, 7))

    with pytest.raises(ValueError, match=r"expert_action_slice \(5, 7\) must cover 3 values"):
        MADDPG("MlpPolicy", make_vec_env(WrongLayoutEnv, n_agents=2), **TINY, bc_coef=0.5)


# -- the scheme objects -------------------------------------------------------------------------------
def test_scheme_of_each_action_space():
    assert tuple(ACTION_SCHEMES) == ("gaussian_argmax", "gumbel_softmax")
    box = spaces.Box(-1.0, 1.0, (2,), np.float32)
    assert action_scheme_class("gumbel_softmax", box) is BoxActions
    assert action_scheme_class("gaussian_argmax", spaces.Discrete(3)) is GaussianArgmax
    assert action_scheme_class("gumbel_softmax", spaces.Discrete(3)) is GumbelSoftmax
    assert (BoxActions.squash, GaussianArgmax.squash, GumbelSoftmax.squash) == (True, True, False)
    with pytest.raises(
        ValueError, match=r"action_scheme must be one of \('gaussian_argmax', 'gumbel_softmax'\)"
    ):
        action_scheme_class("softmax", spaces.Discrete(3))
    with pytest.raises(ValueError, match="Unsupported action space"):
        action_scheme_class("gumbel_softmax", spaces.MultiDiscrete([2, 2]))


def test_box_actions_scale_to_the_bounds_and_back():
    scheme = BoxActions(spaces.Box(np.float32([-2.0, 0.0]), np.float32([2.0, 1.0]), dtype=np.float32))
    vectors = np.array([[-1.0, 1.0], [0.0, 0.0], [0.5, -0.5]], dtype=np.float32)
    np.testing.assert_array_equal(scheme.to_env(vectors), [[-2.0, 1.0], [0.0, 0.5], [1.0, 0.25]])
    np.testing.assert_array_equal(scheme.encode(scheme.to_env(vectors)), vectors)
    out = th.tensor([[0.3, -0.2]])
    assert th.equal(BoxActions.greedy(out), out) and th.equal(scheme.relax(out), out)
    with pytest.raises(ValueError, match="needs a Discrete action space"):
        scheme.bc_loss(out, th.tensor([0]))


def test_box_exploration_uses_the_action_noise_when_given():
    scheme = BoxActions(spaces.Box(-1.0, 1.0, (2,), np.float32), exploration_std=0.0)
    out = np.array([[0.5, 0.9]], dtype=np.float32)
    actions, vectors = scheme.explore(out)  # std 0: the actor output itself
    np.testing.assert_array_equal(vectors, out)
    _, vectors = scheme.explore(out, action_noise=lambda: np.array([[0.25, 0.5]]))
    np.testing.assert_array_equal(vectors, [[0.75, 1.0]])  # clipped to the [-1, 1] box


def test_target_smoothing_is_clipped_and_absent_without_noise():
    out = th.tensor([[0.95, -0.2, 0.0]]).repeat(1000, 1)
    assert th.equal(GaussianArgmax(spaces.Discrete(3)).target(out), out)
    smoothed = GaussianArgmax(spaces.Discrete(3), target_noise=1.0, target_noise_clip=0.1).target(out)
    assert (smoothed - out).abs().max() <= 0.1 + 1e-6 and smoothed.max() <= 1.0
    assert smoothed[:, 0].max() == 1.0 and smoothed.std(dim=0).min() > 0.05  # noise, clipped at the box


def test_gaussian_argmax_vectors_execute_their_argmax():
    scheme = GaussianArgmax(spaces.Discrete(4), exploration_std=0.0)
    actions = np.array([2, 0, 3])
    np.testing.assert_array_equal(scheme.encode(actions), 2.0 * np.eye(4)[actions] - 1.0)
    noisy = GaussianArgmax(spaces.Discrete(4), exploration_std=5.0)
    vectors = noisy.encode(np.arange(4).repeat(50))
    assert np.all(np.abs(vectors) <= 1.0)
    np.testing.assert_array_equal(noisy.to_env(vectors), np.arange(4).repeat(50))
    warmup_actions, warmup_vectors = noisy.random(64)
    np.testing.assert_array_equal(warmup_actions, warmup_vectors.argmax(-1))


def test_gumbel_softmax_one_hots_and_straight_through_gradient():
    scheme = GumbelSoftmax(spaces.Discrete(3), temperature=0.5)
    logits = th.tensor([[2.0, 0.0, -1.0], [0.0, 0.0, 3.0]], requires_grad=True)
    assert th.equal(scheme.target(logits), th.tensor([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]))
    relaxed = scheme.relax(logits)
    assert th.equal(relaxed.sum(-1), th.ones(2)) and set(relaxed.flatten().tolist()) <= {0.0, 1.0}
    (relaxed * th.tensor([1.0, 2.0, 3.0])).sum().backward()
    assert logits.grad is not None and logits.grad.abs().sum() > 0  # straight-through: soft gradient
    actions, vectors = scheme.explore(np.array([[50.0, 0.0, 0.0]]))  # a near-certain action
    assert actions.tolist() == [0] and vectors.tolist() == [[1.0, 0.0, 0.0]]
    # cross-entropy of uniform logits is ln(3) whatever the label
    bc = scheme.bc_loss(th.zeros(2, 4, 3), th.tensor([[0, 1, 2, 0], [1, 1, 1, 2]]))
    assert math.isclose(bc.item(), math.log(3), rel_tol=1e-6)


def test_a_new_scheme_is_one_class():
    class GreedyGumbel(GumbelSoftmax, name="greedy_gumbel"):
        """Gumbel-softmax training, but rollouts take the actor's argmax (no exploration noise)."""

        def explore(self, actor_out, action_noise=None):
            actions = np.argmax(actor_out, axis=-1)
            return actions, self._one_hot(actions)

    try:
        venv = make_vec_env(ToyParallelEnv, n_envs=1, seed=0, n_agents=2)
        model = MATD3("MlpPolicy", venv, action_scheme="greedy_gumbel", **TINY).learn(90)
        assert type(model.scheme) is GreedyGumbel and model._n_updates > 0
        obs = th.as_tensor(venv.reset(), dtype=th.float32)
        actions, vectors = model.scheme.explore(model.actor(obs).detach().numpy())
        np.testing.assert_array_equal(actions, model.predict(obs.numpy())[0])
    finally:
        del ACTION_SCHEMES["greedy_gumbel"]


# -- the independent critic as a policy alias ---------------------------------------------------------
@pytest.mark.parametrize("algo", [MADDPG, MATD3])
def test_independent_policy_alias(algo, tmp_path):
    venv = make_vec_env(ToyParallelEnv, n_envs=1, seed=0, n_agents=3)
    model = algo("IndependentPolicy", venv, **TINY)
    assert type(model.policy) is IndependentPolicy and isinstance(model.critic, IndependentCritic)
    model.save(tmp_path / "m.zip")
    assert type(algo.load(tmp_path / "m.zip", device="cpu").policy) is IndependentPolicy


# -- devices ------------------------------------------------------------------------------------------
DEVICES = [
    "cpu",
    pytest.param(
        "cuda",
        marks=pytest.mark.skipif(
            not th.cuda.is_available(), reason="no CUDA device (torch.cuda.is_available())"
        ),
    ),
]


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize(
    "name", ["maddpg_gaussian_argmax_guided", "matd3_gumbel_softmax_guided", "matd3_box_action_noise"]
)
def test_learn_keeps_every_tensor_on_the_model_device(device, name):
    model = train_run(name, total_timesteps=120, device=device)
    assert model.device.type == device
    assert {p.device.type for p in model.policy.parameters()} == {device}
    assert model.critic.rotation.device.type == device
    data = model.replay_buffer.sample(4)
    assert {t.device.type for t in data} == {device}
    assert model.scheme.target(model.actor_target(data.next_observations)).device.type == device
    actions, _ = model.predict(np.zeros((5, model.observation_space.shape[0]), dtype=np.float32))
    assert isinstance(actions, np.ndarray) and actions.shape[0] == 5
