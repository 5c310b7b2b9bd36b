"""The plain-data codec: exact round trips with shared references; a closed set of what a file may name."""

from __future__ import annotations

import collections
import io

import numpy as np
import pytest
import torch as th
from gymnasium import spaces

from sb3_mapf.envs.rewards import RewardWeights
from sb3_mapf.maddpg.buffers import ObsSegment
from sb3_mapf.plain_data import PlainDataError, decode, encode, read_npz, write_npz


def round_trip(value, objects=True):
    tree, arrays = encode(value, objects=objects)
    buf = io.BytesIO()
    write_npz(buf, tree, arrays)
    buf.seek(0)
    tree, arrays = read_npz(buf)
    return decode(tree, arrays, objects=objects)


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
        encode(value, objects=True)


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
    ],
)
def test_a_file_cannot_name_code(node):
    with pytest.raises(PlainDataError):
        decode(node, objects=True)


def test_instances_need_objects_and_classes_must_be_modules():
    tree, arrays = encode(RewardWeights(), objects=True)
    with pytest.raises(PlainDataError, match="no objects are allowed"):
        decode(tree, arrays)
    assert decode({"$": "class", "v": "torch.nn.modules.activation:ReLU"}) is th.nn.ReLU
