"""No entry point runs code from a model or checkpoint file: a crafted pickle payload (an object whose
``__reduce__`` writes a marker file) is put into each place a file can carry one, and every loader is
called on it. The marker must never appear, except where the test opts in with trust_pickle (which
shows the payload is live)."""

from __future__ import annotations

import base64
import json
import pickle
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch as th

from sb3_mapf import MADDPG, MATD3, load, make_vec_env
from sb3_mapf.cli import main
from sb3_mapf.maddpg.model_file import PLAIN_MEMBER, ModelFileError, PickleRequiredError
from sb3_mapf.training.atomic import file_digest
from sb3_mapf.training.checkpoints import MANIFEST, latest_checkpoint

th.set_num_threads(1)
QUICKSTART = str(Path(__file__).resolve().parents[1] / "configs" / "quickstart.yaml")
RUN = [
    "train.total_timesteps=240", "train.checkpoint_freq=120", "train.n_envs=1", "env.n_agents=2",
    "algo.learning_starts=40", "algo.batch_size=16", "algo.buffer_size=1000", "algo.actor_net=[16]",
    "algo.critic_net=[16]", "env.max_steps=20", "train.progress_bar=false", "train.verbose=0",
    "train.loggers=[csv]", "algo.device=cpu", "curriculum.stages.0.episodes=4", "eval.enabled=false",
    "render.enabled=false",
]  # fmt: skip


class Payload:
    """Unpickling this runs ``exec``, which writes the marker file."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self):
        return (exec, (f"open({self.marker!r}, 'w').write('payload ran')",))


def pickled_entry(marker: Path) -> dict[str, str]:
    """A ``data`` entry in SB3's cloudpickle format that runs the payload when deserialized."""
    return {":type:": "<class 'gymnasium.spaces.box.Box'>",
            ":serialized:": base64.b64encode(pickle.dumps(Payload(marker))).decode()}  # fmt: skip


def rewrite_zip(src: Path, dst: Path, key: str | None, entry: dict | None, keep_member: bool = True) -> Path:
    """Copy a model zip, setting ``data[key] = entry`` and optionally dropping the plain member."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for name in zin.namelist():
            if name == PLAIN_MEMBER and not keep_member:
                continue
            content = zin.read(name)
            if name == "data" and key is not None:
                data = json.loads(content)
                data[key] = entry
                content = json.dumps(data).encode()
            zout.writestr(name, content)
    return dst


@pytest.fixture(scope="module")
def model_file(tmp_path_factory) -> Path:
    venv = make_vec_env("mapf_v0", n_envs=1, seed=0, map_name="env1", n_agents=2)
    model = MADDPG("MlpPolicy", venv, learning_starts=10, batch_size=8, buffer_size=200, seed=0, device="cpu",
                   policy_kwargs=dict(net_arch=dict(pi=[16], qf=[16])))  # fmt: skip
    model.learn(40)
    path = tmp_path_factory.mktemp("model") / "model.zip"
    model.save(path)
    return path


# the crafted model files: (how it is made, does a safe load succeed)
CRAFTED = {
    # a pickled entry the plain member does not describe: refused, naming it
    "undescribed_entry": lambda src, dst, m: rewrite_zip(src, dst, "evil", pickled_entry(m)),
    # a described entry's pickle replaced: the plain description is used, the pickle never read
    "described_entry": lambda src, dst, m: rewrite_zip(src, dst, "observation_space", pickled_entry(m)),
    # an old-style file (no plain member) with the payload in a space: refused
    "old_style": lambda src, dst, m: rewrite_zip(src, dst, "observation_space", pickled_entry(m), False),
}
LOADS = {"described_entry": True, "undescribed_entry": False, "old_style": False}


def _eval_cli(path: Path, tmp: Path) -> int:
    return main(["evaluate", str(path), "--maps", "env1", "--agents", "2", "--episodes", "1",
                 "--out", str(tmp / "eval"), "--set", "env.max_steps=5"])  # fmt: skip


def _render_cli(path: Path, tmp: Path) -> int:
    return main(["render", str(path), "--map", "env1", "--agents", "2", "--out", str(tmp / "r.png"),
                 "--set", "env.max_steps=5"])  # fmt: skip


ENTRY_POINTS = {
    # MATD3.load is the same method (MADDPG inherits it); it refuses this MADDPG file for its class
    "MADDPG.load": lambda path, tmp: MADDPG.load(path, device="cpu"),
    "sb3_mapf.load": lambda path, tmp: load(path),
    "sb3-mapf evaluate": _eval_cli,
    "sb3-mapf render": _render_cli,
}


@pytest.mark.parametrize("entry", list(ENTRY_POINTS))
@pytest.mark.parametrize("kind", list(CRAFTED))
def test_no_loader_runs_a_payload_in_a_model_file(model_file, tmp_path, capsys, entry, kind):
    marker = tmp_path / "marker"
    path = CRAFTED[kind](model_file, tmp_path / "crafted.zip", marker)
    call = ENTRY_POINTS[entry]
    if entry.startswith("sb3-mapf"):
        rc = call(path, tmp_path)
        err = capsys.readouterr().err
        if LOADS[kind]:
            assert rc == 0, err
        else:
            assert rc == 2 and "--trust-pickle" in err and str(path) in err, err
    elif LOADS[kind]:
        call(path, tmp_path)
    else:
        with pytest.raises(PickleRequiredError, match="trust_pickle=True") as info:
            call(path, tmp_path)
        assert str(path) in str(info.value)
        assert ("evil" if kind == "undescribed_entry" else "observation_space") in str(info.value)
    assert not marker.exists(), f"{entry} ran the payload of a {kind} file"


def test_the_payload_is_live_when_trusted(model_file, tmp_path):
    """The opt-in is the only way in: SB3's own load runs the payload of the file that MADDPG.load
    reads safely, and with trust_pickle the old-style file runs it too."""
    from stable_baselines3.common.base_class import BaseAlgorithm

    described = CRAFTED["described_entry"](model_file, tmp_path / "described.zip", tmp_path / "sb3_marker")
    with pytest.raises(Exception):  # noqa: B017 - the payload returns None instead of a space
        BaseAlgorithm.load.__func__(MADDPG, described, device="cpu")
    assert (tmp_path / "sb3_marker").read_text() == "payload ran"
    marker = tmp_path / "marker"
    path = CRAFTED["old_style"](model_file, tmp_path / "old.zip", marker)
    with pytest.raises(Exception):  # noqa: B017 - the payload returns None instead of a space
        MADDPG.load(path, device="cpu", trust_pickle=True)
    assert marker.read_text() == "payload ran"


def test_an_old_style_file_loads_with_trust_pickle(model_file, tmp_path, capsys):
    old = rewrite_zip(model_file, tmp_path / "old.zip", None, None, keep_member=False)
    with pytest.raises(PickleRequiredError, match=r"no sb3_mapf\.json"):
        load(old)
    assert _eval_cli(old, tmp_path) == 2 and "--trust-pickle" in capsys.readouterr().err
    new, loaded = MADDPG.load(model_file, device="cpu"), load(old, trust_pickle=True)
    assert loaded.observation_space == new.observation_space and loaded.num_timesteps == new.num_timesteps
    for (k, a), (_, b) in zip(
        new.policy.state_dict().items(), loaded.policy.state_dict().items(), strict=True
    ):
        assert th.equal(a, b), k
    assert main(["evaluate", str(old), "--trust-pickle", "--maps", "env1", "--agents", "2", "--episodes", "1",
                 "--out", str(tmp_path / "e"), "--set", "env.max_steps=5"]) == 0  # fmt: skip
    # saving it again gives a file that loads without trust
    loaded.save(tmp_path / "resaved.zip")
    assert MADDPG.load(tmp_path / "resaved.zip").num_timesteps == new.num_timesteps


def test_a_foreign_sb3_model_is_named_as_such(tmp_path):
    from stable_baselines3 import DQN

    DQN("MlpPolicy", "CartPole-v1", learning_starts=0).save(tmp_path / "dqn.zip")
    with pytest.raises(ModelFileError, match="not a MADDPG/MATD3 model of sb3-mapf"):
        load(tmp_path / "dqn.zip", trust_pickle=True)


def test_saved_model_round_trips_every_pickled_entry_as_plain_data(tmp_path):
    """What save describes comes back equal: spaces (with bounds), schedule, train_freq, noise, _last_obs."""
    from stable_baselines3.common.noise import OrnsteinUhlenbeckActionNoise
    from toy_envs import ToyParallelEnv

    venv = make_vec_env(ToyParallelEnv, n_envs=2, seed=0, n_agents=2, action="box")
    noise = OrnsteinUhlenbeckActionNoise(np.zeros(2), np.full(2, 0.3))
    model = MATD3("MlpPolicy", venv, learning_starts=8, batch_size=8, buffer_size=100, seed=0, device="cpu",
                  action_noise=noise, train_freq=(2, "step"),
                  policy_kwargs=dict(net_arch=dict(pi=[8], qf=[8]), activation_fn=th.nn.Tanh))  # fmt: skip
    model.learn(40)
    model.save(tmp_path / "m.zip")
    plain = json.loads(zipfile.ZipFile(tmp_path / "m.zip").read(PLAIN_MEMBER))
    assert plain["undescribed"] == {} and "policy_kwargs" in plain["entries"]
    loaded = MATD3.load(tmp_path / "m.zip", env=venv, force_reset=False)
    assert loaded.observation_space == model.observation_space and loaded.action_space == model.action_space
    assert loaded.train_freq == model.train_freq and loaded.lr_schedule(0.3) == model.lr_schedule(0.3)
    assert loaded.policy_kwargs["activation_fn"] is th.nn.Tanh
    np.testing.assert_array_equal(loaded._last_obs, model._last_obs)
    assert loaded._last_obs.dtype == model._last_obs.dtype
    assert list(loaded.ep_info_buffer) == list(model.ep_info_buffer)
    a, b = model.action_noise.noises[1], loaded.action_noise.noises[1]
    np.testing.assert_array_equal(a.noise_prev, b.noise_prev)
    assert (a._theta, a._dt) == (b._theta, b._dt)


# --------------------------------------------------------------------------- checkpoints


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("run") / "run"
    assert (
        main(["train", "--config", QUICKSTART, "--run-dir", str(out), *sum((["--set", s] for s in RUN), [])])
        == 0
    )
    return out


def _rehash(checkpoint_dir: Path) -> None:
    """What an attacker does after replacing a file: the SHA-256 guards against corruption only."""
    manifest = json.loads((checkpoint_dir / MANIFEST).read_text())
    for name in manifest["files"]:
        size, digest = file_digest(checkpoint_dir / name)
        manifest["files"][name] = {"size": size, "sha256": digest}
    (checkpoint_dir / MANIFEST).write_text(json.dumps(manifest))


def _payload_npz(path: Path, marker: Path) -> None:
    """Every array member of a plain-data .npz replaced by an object array holding the payload."""
    with np.load(path, allow_pickle=False) as archive:
        members = {name: archive[name] for name in archive.files}
    for name in members:
        if name != "__tree__":
            members[name] = np.array([Payload(marker)], dtype=object)
    with path.open("wb") as fh:
        np.savez(fh, **members)


def _old_format(ckpt: Path, marker: Path) -> None:
    """A format-1 checkpoint (pickled state and buffer) whose pickles are the payload."""
    for name in ("state.npz", "replay_buffer.npz"):
        (ckpt / name).unlink()
    for name in ("state.pkl", "replay_buffer.pkl"):
        (ckpt / name).write_bytes(pickle.dumps(Payload(marker)))
    manifest = json.loads((ckpt / MANIFEST).read_text())
    manifest["format"] = 1
    manifest["files"] = {n: {} for n in ("model.zip", "replay_buffer.pkl", "state.pkl")}
    (ckpt / MANIFEST).write_text(json.dumps(manifest))


CHECKPOINT_CRAFT = {
    "model.zip undescribed entry": lambda c, m: rewrite_zip(
        shutil.copy(c / "model.zip", c / "orig.zip"), c / "model.zip", "evil", pickled_entry(m)),
    "model.zip old style": lambda c, m: rewrite_zip(
        shutil.copy(c / "model.zip", c / "orig.zip"), c / "model.zip", "observation_space", pickled_entry(m),
        keep_member=False),
    "replay_buffer.npz object array": lambda c, m: _payload_npz(c / "replay_buffer.npz", m),
    "state.npz object array": lambda c, m: _payload_npz(c / "state.npz", m),
    "format-1 state.pkl and replay_buffer.pkl": _old_format,
}  # fmt: skip


@pytest.mark.parametrize("where", list(CHECKPOINT_CRAFT))
def test_train_resume_runs_no_payload_from_a_checkpoint(run_dir, tmp_path, capsys, where):
    run, marker = tmp_path / "run", tmp_path / "marker"
    shutil.copytree(run_dir, run)
    ckpt = latest_checkpoint(run / "checkpoints").path
    CHECKPOINT_CRAFT[where](ckpt, marker)
    (ckpt / "orig.zip").unlink(missing_ok=True)
    _rehash(ckpt)
    assert main(["train", "--resume", str(run), "--set", "train.total_timesteps=360"]) == 2
    err = capsys.readouterr().err
    assert str(ckpt) in err, err
    assert not marker.exists(), f"train --resume ran the payload in {where}"
    if where.startswith("format-1"):  # the documented opt-in reaches the pickles (the payload is live)
        assert "--trust-pickle" in err
        assert main(["train", "--resume", str(run), "--trust-pickle"]) != 0
        assert marker.read_text() == "payload ran"


def test_a_checkpoint_of_this_version_resumes_with_nothing_opted_in(run_dir, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(run_dir, run)
    assert latest_checkpoint(run / "checkpoints").manifest["env_state"] == "exact"
    assert main(["train", "--resume", str(run), "--set", "train.total_timesteps=360"]) == 0
    assert json.loads((run / "train_info.json").read_text())["num_timesteps"] == 360


# --------------------------------------------------------------------------- classes named by a file

#: A class outside the package, reached before by walking attributes from an allowed module: when it
#: is garbage-collected it unlinks the path the file gave it (Python 3.11's tempfile closer).
WALKED = "sb3_mapf.maddpg.action_schemes:th._utils_internal.tempfile._TemporaryFileCloser"


def _deleting_node(victim: Path) -> dict:
    inner = {"$": "object", "class": WALKED, "state": {"$": "dict", "v": [["file", None], ["name", "x"],
             ["delete", False], ["close_called", False]]}}  # fmt: skip
    state = [["file", inner], ["name", str(victim)], ["delete", True], ["close_called", False]]
    return {"$": "object", "class": WALKED, "state": {"$": "dict", "v": state}}


def _plant(npz: Path, node: dict) -> None:
    """Put ``node`` into a plain-data ``.npz``'s tree, as one more entry of its top-level state dict."""
    with np.load(npz, allow_pickle=False) as archive:
        members = {name: archive[name] for name in archive.files}
    tree = json.loads(bytes(members["__tree__"]).decode())
    tree["state"]["v"].append([{"$": "tuple", "v": ["planted"]}, node])
    members["__tree__"] = np.frombuffer(json.dumps(tree).encode(), dtype=np.uint8)
    with npz.open("wb") as fh:
        np.savez(fh, **members)


@pytest.mark.parametrize("member", ["state.npz", "replay_buffer.npz"])
def test_a_crafted_checkpoint_deletes_no_file(run_dir, tmp_path, capsys, member):
    run, victim = tmp_path / "run", tmp_path / "victim.txt"
    victim.write_text("keep me")
    shutil.copytree(run_dir, run)
    ckpt = latest_checkpoint(run / "checkpoints").path
    _plant(ckpt / member, _deleting_node(victim))
    _rehash(ckpt)
    assert main(["train", "--resume", str(run), "--set", "train.total_timesteps=360"]) == 2
    err = capsys.readouterr().err
    assert str(ckpt) in err and "may be rebuilt" in err and len(err.strip().splitlines()) == 1, err
    import gc

    gc.collect()
    assert victim.read_text() == "keep me"


def test_load_replay_buffer_of_a_crafted_file_deletes_no_file(run_dir, tmp_path):
    victim, npz = tmp_path / "victim.txt", tmp_path / "buffer.npz"
    victim.write_text("keep me")
    shutil.copy(latest_checkpoint(run_dir / "checkpoints").path / "replay_buffer.npz", npz)
    _plant(npz, _deleting_node(victim))
    model = MADDPG.load(run_dir / "model.zip", device="cpu")
    with pytest.raises(ValueError, match="may be rebuilt"):
        model.load_replay_buffer(npz)
    import gc

    gc.collect()
    assert victim.read_text() == "keep me"
