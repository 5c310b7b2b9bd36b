"""SB3's own objects in a model's attributes as plain data: ``train_freq``, schedules, action noise.

:func:`encode_hook` turns each into a ``{"$": tag, ...}`` node of :mod:`sb3_mapf.plain_data`, and
:data:`HOOKS` rebuilds it through its public constructor (never by unpickling).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from stable_baselines3.common.noise import (
    NormalActionNoise,
    OrnsteinUhlenbeckActionNoise,
    VectorizedActionNoise,
)
from stable_baselines3.common.type_aliases import TrainFreq, TrainFrequencyUnit
from stable_baselines3.common.utils import ConstantSchedule, FloatSchedule, LinearSchedule

from sb3_mapf.plain_data import PlainDataError, encode

__all__ = ["HOOKS", "encode_hook"]


def encode_hook(value: Any) -> dict[str, Any] | None:
    """Plain nodes for the SB3 objects a model's attributes hold (see :func:`_hooks` for the way back)."""
    if isinstance(value, TrainFreq):
        return {"$": "train_freq", "n": int(value.frequency), "unit": TrainFrequencyUnit(value.unit).value}
    if isinstance(value, FloatSchedule):
        inner = encode_hook(value.value_schedule)
        return None if inner is None else {"$": "schedule", "kind": "float", "v": inner}
    if isinstance(value, ConstantSchedule) and isinstance(value.val, int | float):
        return {"$": "schedule", "kind": "constant", "val": float(value.val)}
    if isinstance(value, LinearSchedule):
        args = (value.start, value.end, value.end_fraction)
        if all(isinstance(v, int | float) for v in args):
            return {"$": "schedule", "kind": "linear", "args": [float(v) for v in args]}
        return None
    if type(value) is NormalActionNoise:
        return {"$": "noise", "kind": "normal", "mean": _arr(value._mu), "sigma": _arr(value._sigma),
                "dtype": np.dtype(value._dtype).str}  # fmt: skip
    if type(value) is OrnsteinUhlenbeckActionNoise:
        initial = None if value.initial_noise is None else _arr(value.initial_noise)
        return {"$": "noise", "kind": "ou", "mean": _arr(value._mu), "sigma": _arr(value._sigma),
                "theta": float(value._theta), "dt": float(value._dt), "initial": initial,
                "prev": _arr(value.noise_prev), "dtype": np.dtype(value._dtype).str}  # fmt: skip
    if type(value) is VectorizedActionNoise:
        parts = [encode_hook(value.base_noise), *(encode_hook(n) for n in value.noises)]
        if any(p is None for p in parts):
            return None
        return {"$": "noise", "kind": "vectorized", "base": parts[0], "noises": parts[1:]}
    return None


def _arr(value: Any) -> dict[str, Any]:
    tree, _ = encode(np.asarray(value), inline_arrays=True)
    return tree


def _schedule(node: dict[str, Any], dec: Callable[[Any], Any]) -> Any:
    kind = node["kind"]
    if kind == "float":
        return FloatSchedule(dec(node["v"]))
    if kind == "constant":
        return ConstantSchedule(float(node["val"]))
    if kind == "linear":
        return LinearSchedule(*(float(v) for v in node["args"]))
    raise PlainDataError(f"unknown schedule {kind!r}")


def _noise(node: dict[str, Any], dec: Callable[[Any], Any]) -> Any:
    kind = node["kind"]
    if kind == "vectorized":
        noise = VectorizedActionNoise(_noise(node["base"], dec), len(node["noises"]))
        noise._noises = [_noise(n, dec) for n in node["noises"]]  # the setter would reset them
        return noise
    dtype = np.dtype(node["dtype"])
    if dtype.kind != "f":
        raise PlainDataError(f"action noise dtype {dtype}")
    if kind == "normal":
        return NormalActionNoise(dec(node["mean"]), dec(node["sigma"]), dtype=dtype)
    if kind == "ou":
        initial = None if node["initial"] is None else dec(node["initial"])
        noise = OrnsteinUhlenbeckActionNoise(
            dec(node["mean"]), dec(node["sigma"]), float(node["theta"]), float(node["dt"]), initial, dtype
        )
        noise.noise_prev = dec(node["prev"])
        return noise
    raise PlainDataError(f"unknown action noise {kind!r}")


def _train_freq(node: dict[str, Any], dec: Callable[[Any], Any]) -> TrainFreq:
    return TrainFreq(int(node["n"]), TrainFrequencyUnit(str(node["unit"])))


HOOKS = {"train_freq": _train_freq, "schedule": _schedule, "noise": _noise}
