"""Python objects as plain data: a JSON tree plus numpy arrays, so that reading a file never runs code.

Pickle (and SB3's cloudpickle entries) rebuild objects by calling whatever callable the file names,
so a crafted file runs arbitrary code when loaded. This codec stores a closed set of kinds instead:

* JSON scalars (``None``, ``bool``, ``int``, ``float``, ``str``), lists, tuples, dicts (any encodable
  keys), sets, deques, slices, bytes;
* numpy arrays and scalars (numeric and bool dtypes only: ``np.load(allow_pickle=False)`` reads them),
  numpy dtypes, ``Generator`` / ``RandomState`` RNGs (as their bit-generator state), CPU torch tensors;
* gymnasium spaces ``Box``, ``Discrete``, ``MultiDiscrete``, ``MultiBinary``, ``Dict``, ``Tuple``
  (rebuilt through their public constructors, with their RNG state);
* instances of the classes of the caller's ``classes`` table, an explicit ``{name in the file:
  class}`` mapping (e.g. the MAPF env's world and map): stored by their ``__dict__`` or
  ``__getstate__``, rebuilt with ``object.__new__`` and the saved attributes, never ``__init__`` or
  ``__reduce__``;
* references to the classes (not instances) of the caller's ``references`` table (policy classes,
  ``activation_fn``, ``optimizer_class``, buffer classes); :data:`LIBRARY_CLASSES` lists the torch
  and SB3 ones.

A class is found by looking its name up in a table and written by looking the class itself up
(identity): nothing is imported and no attribute is followed on a file's say-so, so a file can
name no class outside the tables. Reading is bounded (:mod:`sb3_mapf.untrusted`): the nesting depth,
the tree's size, and each array member's size against what its header declares.

Anything else raises :class:`PlainDataError` (naming where in the object it sits) when encoding, so
a caller can fall back or ask for trust. Shared references and cycles are kept (an object that
appears twice comes back as one object). :mod:`sb3_mapf.plain_npz` puts a tree and its arrays into
one ``.npz`` file.
"""

from __future__ import annotations

import collections
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces

from sb3_mapf.untrusted import MAX_DEPTH, UntrustedFileError, quote

__all__ = [
    "LIBRARY_CLASSES",
    "PlainDataError",
    "class_table",
    "decode",
    "encode",
]

BIT_GENERATORS = ("PCG64", "PCG64DXSM", "MT19937", "Philox", "SFC64")
#: Tag -> hook: extra kinds a caller knows how to rebuild (e.g. SB3 schedules in a model file)
Hooks = dict[str, Callable[[dict[str, Any], Callable[[Any], Any]], Any]]


class PlainDataError(UntrustedFileError):
    """An object cannot be stored as plain data, or a file's tree is not one this codec wrote."""


def _class_name(cls: type) -> str:
    return f"{cls.__module__}:{cls.__qualname__}"


def class_table(*classes: type) -> dict[str, type]:
    """``{"module:qualname": class}`` for ``classes``: a table for :func:`encode` / :func:`decode`
    whose names are where the classes live now (a class that moves keeps its old name by an explicit
    entry instead, so files written before still read)."""
    return {_class_name(cls): cls for cls in classes}


def _library_classes() -> dict[str, type]:
    from stable_baselines3.common import buffers, policies, torch_layers
    from stable_baselines3.dqn.policies import DQNPolicy
    from stable_baselines3.dqn.policies import MultiInputPolicy as DQNMultiInputPolicy
    from stable_baselines3.td3.policies import TD3Policy

    nn, optim = th.nn, th.optim
    return class_table(
        # activation functions
        nn.ReLU, nn.Tanh, nn.ELU, nn.LeakyReLU, nn.GELU, nn.SiLU, nn.Sigmoid, nn.Softplus, nn.Mish,
        nn.SELU, nn.CELU, nn.Hardtanh, nn.Identity,
        # optimizers
        optim.Adam, optim.AdamW, optim.SGD, optim.RMSprop, optim.Adagrad, optim.Adamax, optim.NAdam,
        optim.RAdam,
        # SB3's policies, feature extractors and buffers (the benchmark's PPO/DQN baselines)
        policies.ActorCriticPolicy, policies.ActorCriticCnnPolicy, policies.MultiInputActorCriticPolicy,
        DQNPolicy, DQNMultiInputPolicy, TD3Policy,
        torch_layers.FlattenExtractor, torch_layers.NatureCNN, torch_layers.CombinedExtractor,
        buffers.ReplayBuffer, buffers.DictReplayBuffer, buffers.RolloutBuffer, buffers.DictRolloutBuffer,
    )  # fmt: skip


#: The torch and SB3 classes a file may name (``activation_fn``, ``optimizer_class``, policy and
#: buffer classes); callers add their own (e.g. ``sb3_mapf``'s policies) for their files.
LIBRARY_CLASSES: Mapping[str, type] = _library_classes()


def _custom_getstate(cls: type) -> Callable[[Any], Any] | None:
    getstate = getattr(cls, "__getstate__", None)
    return None if getstate is None or getstate is getattr(object, "__getstate__", None) else getstate


class _Encoder:
    def __init__(
        self,
        inline_arrays: bool,
        classes: Mapping[str, type],
        references: Mapping[str, type],
        hook: Callable[[Any], dict | None] | None,
    ):
        self.arrays: list[np.ndarray] = []
        self.inline_arrays = inline_arrays
        # by identity: the name a class has in this table, whatever its module is called today
        self.classes = {cls: name for name, cls in classes.items()}
        self.references = {cls: name for name, cls in references.items()}
        self.hook = hook
        self.memo: dict[int, int] = {}
        self.keep: list[Any] = []  # keeps memoized objects alive, so their ids stay unique

    def array(self, value: np.ndarray, where: str) -> dict[str, Any]:
        if value.dtype.kind not in "biuf" or value.dtype.fields is not None:
            raise PlainDataError(f"{where}: array of dtype {value.dtype} (only numeric and bool arrays)")
        if self.inline_arrays:
            return {
                "$": "array",
                "dtype": value.dtype.str,
                "shape": list(value.shape),
                "data": value.ravel().tolist(),
            }
        # not np.ascontiguousarray: it turns a 0-d array (a numpy scalar) into shape (1,)
        self.arrays.append(value if value.flags.c_contiguous else value.copy(order="C"))
        return {"$": "array", "i": len(self.arrays) - 1}

    def __call__(self, value: Any, where: str = "") -> Any:  # noqa: C901 - one branch per kind
        if value is None or isinstance(value, bool | str):
            return value
        if isinstance(value, int | float) and type(value) in (int, float):
            return value
        if self.hook is not None:
            node = self.hook(value)
            if node is not None:
                return node
        if id(value) in self.memo:
            return {"$": "ref", "n": self.memo[id(value)]}
        node = self._new(value, where)
        return node

    def _remember(self, value: Any) -> int:
        self.memo[id(value)] = n = len(self.memo)
        self.keep.append(value)
        return n

    def _new(self, value: Any, where: str) -> Any:  # noqa: C901
        enc = self
        if isinstance(value, np.generic):
            return {"$": "scalar", "v": enc.array(np.asarray(value), where)}
        if isinstance(value, np.ndarray):
            return {"#": self._remember(value), **enc.array(value, where)}
        if isinstance(value, th.Tensor):
            if value.device.type != "cpu":
                value = value.cpu()
            return {"$": "tensor", "v": enc.array(value.detach().numpy(), where)}
        if isinstance(value, np.dtype):
            return {"$": "dtype", "v": value.str}
        if isinstance(value, slice):
            return {"$": "slice", "v": [enc(value.start), enc(value.stop), enc(value.step)]}
        if isinstance(value, bytes):
            return {"$": "bytes", "v": value.hex()}
        if isinstance(value, np.random.Generator):
            name = type(value.bit_generator).__name__
            if name not in BIT_GENERATORS:
                raise PlainDataError(f"{where}: numpy Generator on {name}")
            n = self._remember(value)
            return {"#": n, "$": "generator", "bit": name, "state": enc(value.bit_generator.state, where)}
        if isinstance(value, np.random.RandomState):
            n = self._remember(value)
            return {"#": n, "$": "random_state", "state": enc(value.get_state(legacy=False), where)}
        if isinstance(value, spaces.Space):
            return self._space(value, where)
        if isinstance(value, type):
            if value not in self.references:
                raise PlainDataError(f"{where}: class {_class_name(value)} cannot be named in plain data")
            return {"$": "class", "v": self.references[value]}
        if isinstance(value, tuple) and hasattr(value, "_fields"):  # NamedTuple
            cls = type(value)
            if cls not in self.classes:
                raise PlainDataError(f"{where}: {_class_name(cls)} instance")
            return {"$": "namedtuple", "class": self.classes[cls], "v": [enc(v, where) for v in value]}
        if isinstance(value, list):
            n = self._remember(value)
            return {"#": n, "$": "list", "v": [enc(v, f"{where}[{i}]") for i, v in enumerate(value)]}
        if isinstance(value, tuple):
            return {"$": "tuple", "v": [enc(v, f"{where}[{i}]") for i, v in enumerate(value)]}
        if isinstance(value, collections.deque):
            n = self._remember(value)
            return {"#": n, "$": "deque", "maxlen": value.maxlen, "v": [enc(v, where) for v in value]}
        if isinstance(value, set | frozenset):
            kind = "set" if isinstance(value, set) else "frozenset"
            return {"$": kind, "v": [enc(v, where) for v in value]}
        if type(value) is dict:
            n = self._remember(value)
            items = [[enc(k, where), enc(v, f"{where}.{k}")] for k, v in value.items()]
            return {"#": n, "$": "dict", "v": items}
        cls = type(value)
        if cls in self.classes:
            n = self._remember(value)
            getstate = _custom_getstate(cls)
            if getstate is not None:
                state = getstate(value)
            elif hasattr(value, "__dict__"):
                state = dict(vars(value))
            else:
                raise PlainDataError(f"{where}: {_class_name(cls)} has neither __dict__ nor __getstate__")
            return {"#": n, "$": "object", "class": self.classes[cls], "state": enc(state, where)}
        raise PlainDataError(
            f"{where or 'value'}: {cls.__module__}.{cls.__qualname__} cannot be stored as plain data"
        )

    def _space(self, space: spaces.Space, where: str) -> dict[str, Any]:
        rng = self(space._np_random, where) if space._np_random is not None else None
        if type(space) is spaces.Box:
            args = {"low": self.array(space.low, where), "high": self.array(space.high, where),
                    "dtype": space.dtype.str}  # fmt: skip
        elif type(space) is spaces.Discrete:
            args = {"n": int(space.n), "start": int(space.start)}
        elif type(space) is spaces.MultiDiscrete:
            args = {"nvec": self.array(space.nvec, where), "start": self.array(space.start, where)}
        elif type(space) is spaces.MultiBinary:
            args = {"n": self(space.n, where)}
        elif type(space) is spaces.Dict:
            args = {
                "keys": list(space.spaces),
                "spaces": [self._space(s, where) for s in space.spaces.values()],
            }
        elif type(space) is spaces.Tuple:
            args = {"spaces": [self._space(s, where) for s in space.spaces]}
        else:
            raise PlainDataError(f"{where}: space {type(space).__name__} cannot be stored as plain data")
        return {"$": "space", "type": type(space).__name__, "args": args, "rng": rng}


def encode(
    value: Any,
    inline_arrays: bool = False,
    classes: Mapping[str, type] | None = None,
    hook: Callable[[Any], dict | None] | None = None,
    references: Mapping[str, type] = LIBRARY_CLASSES,
) -> tuple[Any, list[np.ndarray]]:
    """``value`` as a JSON-serializable tree and the list of arrays it refers to.

    :param inline_arrays: put arrays into the tree as lists (exact for numeric dtypes; for small data)
    :param classes: ``{name: class}``: the classes whose instances may be stored (attribute by
        attribute), under their names in this table; instances of any other class are refused
    :param references: ``{name: class}``: the classes that may be stored as references (not instances)
    :param hook: called first on every non-scalar value; a dict it returns is the value's node
        (a ``{"$": tag, ...}`` that the decoding side's ``hooks[tag]`` rebuilds)
    :raises PlainDataError: naming the first part that is none of the kinds of the module docstring
    """
    encoder = _Encoder(inline_arrays, classes or {}, references, hook)
    return encoder(value), encoder.arrays


class _Decoder:
    def __init__(
        self, arrays: Any, classes: Mapping[str, type], references: Mapping[str, type], hooks: Hooks | None
    ):
        self.arrays = arrays
        self.classes = classes
        self.references = references
        self.hooks = hooks or {}
        self.memo: dict[int, Any] = {}
        self.depth = 0

    def array(self, node: dict[str, Any]) -> np.ndarray:
        if "data" in node:
            dtype = np.dtype(node["dtype"])
            if dtype.kind not in "biuf":
                raise PlainDataError(f"array of dtype {dtype}")
            return np.asarray(node["data"], dtype=dtype).reshape(node["shape"])
        value = self.arrays[f"a{int(node['i'])}"]
        if value.dtype.kind not in "biuf":
            raise PlainDataError(f"array of dtype {value.dtype}")
        return value

    def _keep(self, node: dict[str, Any], value: Any) -> Any:
        if "#" in node:
            self.memo[int(node["#"])] = value
        return value

    def __call__(self, node: Any) -> Any:
        if node is None or isinstance(node, bool | int | float | str):
            return node
        if self.depth >= MAX_DEPTH:
            raise PlainDataError(f"nested more than {MAX_DEPTH} deep")
        self.depth += 1
        try:
            return self._node(node)
        finally:
            self.depth -= 1

    def _lookup(self, table: Mapping[str, type], name: Any, what: str) -> type:
        cls = table.get(name) if isinstance(name, str) else None
        if cls is None:
            raise PlainDataError(f"{what} {quote(name)} is not one that may be rebuilt from a file")
        return cls

    def _node(self, node: Any) -> Any:  # noqa: C901 - one branch per kind
        if not isinstance(node, dict) or "$" not in node:
            raise PlainDataError(f"not a node of this codec: {quote(node)}")
        tag = node["$"]
        if tag in self.hooks:
            return self.hooks[tag](node, self)
        if tag == "ref":
            return self.memo[int(node["n"])]
        if tag == "array":
            return self._keep(node, self.array(node))
        if tag == "scalar":
            return self.array(node["v"])[()]
        if tag == "tensor":
            return th.from_numpy(np.array(self.array(node["v"])))
        if tag == "dtype":
            dtype = np.dtype(str(node["v"]))
            if dtype.kind not in "biuf":
                raise PlainDataError(f"dtype {dtype}")
            return dtype
        if tag == "slice":
            return slice(*(self(v) for v in node["v"]))
        if tag == "bytes":
            return bytes.fromhex(node["v"])
        if tag == "generator":
            if node["bit"] not in BIT_GENERATORS:
                raise PlainDataError(f"bit generator {node['bit']!r}")
            rng = self._keep(node, np.random.Generator(getattr(np.random, node["bit"])()))
            rng.bit_generator.state = self(node["state"])
            return rng
        if tag == "random_state":
            legacy = self._keep(node, np.random.RandomState())  # noqa: NPY002 - restoring a saved one
            legacy.set_state(self(node["state"]))
            return legacy
        if tag == "space":
            return self._space(node)
        if tag == "class":
            return self._lookup(self.references, node["v"], "class")
        if tag == "list":
            out: list[Any] = self._keep(node, [])
            out.extend(self(v) for v in node["v"])
            return out
        if tag == "tuple":
            return tuple(self(v) for v in node["v"])
        if tag == "deque":
            dq = self._keep(node, collections.deque(maxlen=node["maxlen"]))
            dq.extend(self(v) for v in node["v"])
            return dq
        if tag in ("set", "frozenset"):
            return (set if tag == "set" else frozenset)(self(v) for v in node["v"])
        if tag == "dict":
            mapping: dict[Any, Any] = self._keep(node, {})
            for key, value in node["v"]:
                mapping[self(key)] = self(value)
            return mapping
        if tag in ("namedtuple", "object"):
            cls = self._lookup(self.classes, node["class"], "an instance of class")
            if tag == "namedtuple":
                if not (issubclass(cls, tuple) and hasattr(cls, "_fields")):
                    raise PlainDataError(f"{node['class']!r} is not a NamedTuple")
                return cls._make(self(v) for v in node["v"])
            obj = self._keep(node, cls.__new__(cls))
            state = self(node["state"])
            if getattr(cls, "__setstate__", None) is not None:
                obj.__setstate__(state)
            elif isinstance(state, dict):
                obj.__dict__.update(state)
            else:
                raise PlainDataError(f"state of {quote(node['class'])} is not a dict")
            return obj
        raise PlainDataError(f"unknown node kind {quote(tag)}")

    def _space(self, node: dict[str, Any]) -> spaces.Space:
        args, kind = node["args"], node["type"]
        if kind == "Box":
            space: spaces.Space = spaces.Box(self.array(args["low"]), self.array(args["high"]),
                                             dtype=np.dtype(args["dtype"]))  # fmt: skip
        elif kind == "Discrete":
            space = spaces.Discrete(int(args["n"]), start=int(args["start"]))
        elif kind == "MultiDiscrete":
            space = spaces.MultiDiscrete(self.array(args["nvec"]), start=self.array(args["start"]))
        elif kind == "MultiBinary":
            space = spaces.MultiBinary(self(args["n"]))
        elif kind == "Dict":
            space = spaces.Dict(
                dict(zip(args["keys"], (self._space(s) for s in args["spaces"]), strict=True))
            )
        elif kind == "Tuple":
            space = spaces.Tuple([self._space(s) for s in args["spaces"]])
        else:
            raise PlainDataError(f"unknown space {quote(kind)}")
        if node.get("rng") is not None:
            space._np_random = self(node["rng"])
        return space


def decode(
    tree: Any,
    arrays: Any = None,
    classes: Mapping[str, type] | None = None,
    hooks: Hooks | None = None,
    references: Mapping[str, type] = LIBRARY_CLASSES,
) -> Any:
    """Inverse of :func:`encode`: ``arrays`` maps ``"a<i>"`` to the i-th array (an open ``.npz``).

    :param classes: ``{name: class}``: the only classes whose instances may be rebuilt (none by default)
    :param hooks: tag -> ``hook(node, decode)`` for the caller's own kinds
    :param references: ``{name: class}``: the only classes a ``class`` node may name
    :raises PlainDataError: for a node this codec does not know or does not allow, or a malformed one
        (whatever numpy, gymnasium or torch would raise for its values)
    """
    try:
        return _Decoder(arrays if arrays is not None else {}, classes or {}, references, hooks)(tree)
    except PlainDataError:
        raise
    except (KeyError, TypeError, IndexError, ValueError, AttributeError, OverflowError, RecursionError,
            MemoryError, RuntimeError) as exc:  # fmt: skip
        raise PlainDataError(f"malformed plain data ({type(exc).__name__}: {quote(str(exc))})") from None
