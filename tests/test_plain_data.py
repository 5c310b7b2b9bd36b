"""The plain-data codec: exact round trips with shared references; a closed set of what a file may name."""

from __future__ import annotations

import collections
import io

import numpy as np
import pytest
import torch as th
from gymnasium import spaces

from sb3_mapf.envs import STATE_CLASSES
from sb3_mapf.envs.rewards import RewardWeights
from sb3_mapf.maddpg.buffers import BUFFER_STATE_CLASSES, ObsSegment
from sb3_mapf.maddpg.model_file import MODEL_CLASSES
from sb3_mapf.plain_data import LIBRARY_CLASSES, PlainDataError, decode, encode
from sb3_mapf.plain_npz import read_npz, write_npz

CLASSES = {**STATE_CLASSES, **BUFFER_STATE_CLASSES}


def round_trip(value, classes=CLASSES):
    tree, arrays = encode(value, classes=classes)
    buf = io.BytesIO()
    write_npz(buf, tree, arrays)
    buf.seek(0)
    tree, arrays = read_npz(buf)
    return decode(tree, arrays, classes=classes)


def test_round_trip_is_exact_and_keeps_shared_references():
    shared = np.arange(6, dtype=np.float32).reshape(2, 3) / 3
    rng = np.random.default_rng(7)
    rng.random(5)
    cyclic: list = [1]
    cyclic.append(cyclic)
    value = {
        "a": shared, "b": shared, (1, "k"): (np.int16(-3), np.float64(0.1), 2**80, float("inf")),
        "rng": rng, "slice": slice(2, None, 3), "dq": collections.deque([{"r": 1.5}], maxlen=4),
        "set": {1, 2}, "bytes": b"\x00\xff", "torch": th.tensor([1, 2], dtype=th.uint8),
        "dtype": np.dtype("int8"),
        "box": spaces.Box(-1.0, np.array([1.0, 2.0], dtype=np.float32)), "disc": spaces.Discrete(9, start=1),
        "weights": RewardWeights(), "segment": ObsSegment(0, 4, "uint8", 0.5), "cyclic": cyclic,
    }  # fmt: skip
    back = round_trip(value)
    assert back["a"] is back["b"] and back["a"].dtype == np.float32
    np.testing.assert_array_equal(back["a"], shared)
    assert back[(1, "k")] == value[(1, "k")] and type(back[(1, "k")][0]) is np.int16
    assert back["rng"].random() == rng.random()
    assert back["slice"] == slice(2, None, 3) and back["dq"].maxlen == 4 and list(back["dq"]) == [{"r": 1.5}]
    assert back["set"] == {1, 2} and back["bytes"] == b"\x00\xff" and th.equal(back["torch"], value["torch"])
    assert back["box"] == value["box"] and back["disc"] == value["disc"] and back["dtype"] == np.dtype("int8")
    assert back["weights"] == RewardWeights() and back["segment"] == ObsSegment(0, 4, "uint8", 0.5)
    assert back["cyclic"][1] is back["cyclic"]


@pytest.mark.parametrize(
    "value, where",
    [
        (lambda: 0, "function"),
        ({"f": open}, "builtin"),
        (np.array([object()]), "dtype object"),
        (io.BytesIO(), "BytesIO"),
    ],
)
def test_what_is_not_plain_data_is_refused_when_encoding(value, where):
    with pytest.raises(PlainDataError):
        encode(value, classes=CLASSES)


@pytest.mark.parametrize(
    "node",
    [
        {"$": "object", "class": "os:system", "state": {"$": "dict", "v": []}},
        {"$": "object", "class": "subprocess:Popen", "state": {"$": "dict", "v": []}},
        {"$": "class", "v": "subprocess:Popen"},
        {"$": "class", "v": "stable_baselines3.common.logger:CSVOutputFormat"},  # not a Module/optimizer
        {"$": "class", "v": "torch.utils.bottleneck:main"},  # module not loaded: not imported
        {"$": "generator", "bit": "os", "state": None},
        {"$": "array", "dtype": "|O", "shape": [1], "data": [None]},
        {"$": "exec", "v": "print(1)"},
        # an allowed module, then attributes walked to the stdlib (the class deletes its path when
        # collected): the name is looked up whole, never walked
        {"$": "object", "class": "sb3_mapf.maddpg.action_schemes:th._utils_internal.tempfile."
         "_TemporaryFileCloser", "state": {"$": "dict", "v": []}},
        {"$": "object", "class": "sb3_mapf.envs.world:np.random.mtrand.pickle.Unpickler",
         "state": {"$": "dict", "v": []}},
        {"$": "class", "v": "sb3_mapf.maddpg.policies:th.nn.modules.module.subprocess.Popen"},
        {"$": "class", "v": "torch:_dynamo.eval_frame.OptimizedModule"},
        {"$": "object", "class": "sb3_mapf.__main__:X", "state": {"$": "dict", "v": []}},
        {"$": "object", "class": ["sb3_mapf.envs.world:World"], "state": {"$": "dict", "v": []}},
    ],
)  # fmt: skip
def test_a_file_cannot_name_code(node):
    with pytest.raises(PlainDataError, match="may be rebuilt|unknown node|bit generator|dtype"):
        decode(node, classes=CLASSES)


def test_instances_need_their_class_in_the_table_and_references_theirs():
    tree, arrays = encode(RewardWeights(), classes=STATE_CLASSES)
    with pytest.raises(PlainDataError, match="may be rebuilt"):
        decode(tree, arrays)  # no table: no instance of any class
    with pytest.raises(PlainDataError, match="RewardWeights instance|cannot be stored"):
        encode(RewardWeights(), classes=BUFFER_STATE_CLASSES)
    assert decode({"$": "class", "v": "torch.nn.modules.activation:ReLU"}) is th.nn.ReLU
    with pytest.raises(PlainDataError, match="may be rebuilt"):  # a model's own class needs its table
        decode({"$": "class", "v": "sb3_mapf.maddpg.policies:MATD3Policy"})
    assert decode({"$": "class", "v": "sb3_mapf.maddpg.policies:MATD3Policy"}, references=MODEL_CLASSES)


def test_the_tables_are_exactly_these_classes():
    """What a crafted file can make us build: widening a table is a decision this test makes visible."""
    options = ["EnvOptions", "EpisodeOptions", "GuidanceOptions", "ObservationOptions", "PhysicsOptions",
               "RewardOptions", "TeamOptions"]  # fmt: skip
    assert sorted(STATE_CLASSES) == sorted([
        "sb3_mapf.envs.layout:ObsLayout", "sb3_mapf.envs.maps:GridMap", "sb3_mapf.envs.rewards:RewardWeights",
        "sb3_mapf.envs.rewards:EpisodeCounters", "sb3_mapf.envs.world:World",
        "sb3_mapf.envs.physics.mpe:MPEWorld",
        *(f"sb3_mapf.envs.options:{name}" for name in options),
    ])  # fmt: skip
    assert sorted(BUFFER_STATE_CLASSES) == ["sb3_mapf.maddpg.buffers:ObsSegment"]
    own = sorted(n for n in MODEL_CLASSES if n.startswith("sb3_mapf"))
    assert own == [
        "sb3_mapf.maddpg.buffers:JointReplayBuffer", "sb3_mapf.maddpg.policies:IndependentPolicy",
        "sb3_mapf.maddpg.policies:KNearestPolicy", "sb3_mapf.maddpg.policies:MATD3Policy",
    ]  # fmt: skip
    for name, cls in LIBRARY_CLASSES.items():
        assert name.split(":")[0].split(".")[0] in ("torch", "stable_baselines3"), name
        assert issubclass(cls, th.nn.Module | th.optim.Optimizer) or "Buffer" in cls.__name__, name


def test_decoding_imports_nothing():
    import subprocess
    import sys

    code = (
        "import sys; from sb3_mapf.plain_data import decode, PlainDataError; before = set(sys.modules)\n"
        "for n in ['sb3_mapf.__main__:X', 'torch:_dynamo.X', 'sb3_mapf.cli:main', 'json.tool:main']:\n"
        "    for node in ({'$': 'class', 'v': n}, {'$': 'object', 'class': n, 'state': None}):\n"
        "        try: decode(node)\n"
        "        except PlainDataError: pass\n"
        "print(sorted(set(sys.modules) - before))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_deep_nesting_and_huge_numbers_are_one_line_errors():
    node: dict = {"$": "list", "v": []}
    for _ in range(480):
        node = {"$": "list", "v": [node]}
    with pytest.raises(PlainDataError, match="nested more than"):
        decode(node)
    with pytest.raises(PlainDataError, match="malformed"):
        decode({"$": "space", "type": "Discrete", "args": {"n": 10**30, "start": 0}, "rng": None})
    with pytest.raises(PlainDataError, match="malformed"):
        decode({"$": "array", "dtype": "<f4", "shape": [3], "data": [1.0]})


def _npz_with(member: str, header_shape: tuple[int, ...], payload: bytes) -> io.BytesIO:
    """A valid plain-data ``.npz`` plus a deflated member whose ``.npy`` header declares ``header_shape``."""
    import zipfile

    tree, arrays = encode({"x": np.zeros(3)})
    buf = io.BytesIO()
    write_npz(buf, tree, arrays)
    head = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        head, {"descr": "<f8", "fortran_order": False, "shape": header_shape}
    )
    with zipfile.ZipFile(buf, "a", compression=zipfile.ZIP_DEFLATED) as archive:
        archive.writestr(member, head.getvalue() + payload)
    buf.seek(0)
    return buf


def test_an_array_header_that_declares_more_than_the_member_holds_is_refused_before_reading():
    buf = _npz_with("a9.npy", (2**27,), b"\0" * 64)  # 1 GiB declared, 64 bytes held
    tree, arrays = read_npz(buf)
    with pytest.raises(PlainDataError, match="declares 1073741824 bytes of data, it holds 64"):
        arrays["a9"]


def test_a_zip_bomb_member_is_refused_before_it_is_decompressed():
    buf = _npz_with("a9.npy", (2**24,), b"\0" * 8 * 2**24)  # 128 MiB of zeros, ~130 kB deflated
    with pytest.raises(PlainDataError, match="refused as a zip bomb"):
        read_npz(buf)


@pytest.mark.parametrize(
    "kwargs",
    [{}, {"guide": "yield", "shield": "yield"}, {"obs_extras": ("cost_to_go", "neighbour_motion")},
     {"max_accel": 1.0, "action_delay": (0, 2), "obs_noise": 0.1},
     {"map_name": "random-32-32-10", "scenario": "random-32-32-10-random-1.scen"}, {"physics": "mpe"}],
)  # fmt: skip
def test_a_running_env_is_plain_data_with_the_env_table(kwargs):
    """What a checkpoint stores of an env copy mid-episode: its table must cover every class in it,
    or resumed runs silently lose their exact env state."""
    from sb3_mapf.envs import PhysicsOptions, mapf_v0

    if "physics" in kwargs:
        kwargs = {**kwargs, "physics": PhysicsOptions(model=kwargs["physics"])}
    env = mapf_v0.parallel_env(n_agents=4, **kwargs)
    env.reset(seed=0)
    for _ in range(3):
        env.step({a: env.action_space(a).sample() for a in env.agents})
    state = dict(vars(env.unwrapped))
    back = round_trip(state, classes=STATE_CLASSES)
    assert sorted(back) == sorted(state)
    assert type(back["world"]) is type(state["world"])
    np.testing.assert_array_equal(back["world"].pos, state["world"].pos)
    if "physics" in kwargs:  # the particle world's own state: MPE's velocity
        np.testing.assert_array_equal(back["world"].p_vel, state["world"].p_vel)
