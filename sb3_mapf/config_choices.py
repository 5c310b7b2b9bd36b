"""The allowed values of the config's named choices, read from the registries that define them.

Each choice list lives in the module whose code understands it; the config only points at it, so a new
guide, shield, observation channel, teacher, label source, action scheme or method is allowed the moment
it is registered there, and the config cannot fall out of step:

=======================  ==============================================================================
``env.guide``            :data:`sb3_mapf.envs.mapf_v0.GUIDES`
``env.shield``           :data:`sb3_mapf.envs.mapf_v0.SHIELDS`
``env.obs_extras``       :data:`sb3_mapf.envs.layout.OBS_EXTRAS`
``env.physics``          :data:`sb3_mapf.envs.physics.PHYSICS`
``env.arrival``          :data:`sb3_mapf.envs.options.ARRIVALS`
``env.teacher``          :data:`sb3_mapf.planners.teacher.TEACHERS`
``algo.bc_source``       :data:`sb3_mapf.maddpg.labels.BC_SOURCES`
``algo.action_scheme``   :data:`sb3_mapf.maddpg.action_schemes.ACTION_SCHEMES`
``algo.name``, ...       :mod:`sb3_mapf.methods` (``algo.policy``, ``benchmark.methods``)
=======================  ==============================================================================

A list is read when a value is validated, not when this module is imported: the planners (pymapf) and
the MADDPG family (torch) are imported only by a config that names a teacher, a label source or an action
scheme, and ``import sb3_mapf.config`` stays cheap. The error of a bad value reads like pydantic's own for
a ``Literal``: ``env.guide = 'astr': Input should be 'astar' or 'yield'``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Annotated

from pydantic import AfterValidator, BeforeValidator
from pydantic_core import PydanticCustomError

from sb3_mapf import methods

__all__ = [
    "ActionSchemeName",
    "AlgorithmName",
    "BcSourceName",
    "BenchmarkMethod",
    "GuideName",
    "ArrivalName",
    "MethodName",
    "ObsExtraName",
    "PhysicsName",
    "PolicyName",
    "ShieldName",
    "TeacherName",
    "one_of",
]


def one_of(allowed: Callable[[], Iterable[str]]) -> BeforeValidator:
    """Accept a value of ``allowed()``, looked up at validation time (a name registered after import counts).

    Checked before the type, so that a value of another type (YAML's ``no`` is ``False``) is answered
    with the allowed names too.

    :param allowed: returns the allowed values, in the order the error lists them
    """

    def check(value: object) -> object:
        options = tuple(allowed())
        if value not in options:
            raise PydanticCustomError(
                "literal_error", "Input should be {expected}", {"expected": methods.format_choices(options)}
            )
        return value

    return BeforeValidator(check)


def _guides() -> tuple[str, ...]:
    from sb3_mapf.envs.mapf_v0 import GUIDES

    return GUIDES


def _shields() -> tuple[str, ...]:
    from sb3_mapf.envs.mapf_v0 import SHIELDS

    return SHIELDS


def _arrivals() -> tuple[str, ...]:
    from sb3_mapf.envs.options import ARRIVALS

    return ARRIVALS


def _obs_extras() -> tuple[str, ...]:
    from sb3_mapf.envs.layout import OBS_EXTRAS

    return OBS_EXTRAS


def _physics() -> tuple[str, ...]:
    from sb3_mapf.envs.physics import PHYSICS

    return tuple(PHYSICS)


def _teachers() -> tuple[str, ...]:
    from sb3_mapf.planners.teacher import TEACHERS  # imports pymapf: only for a config that names one

    return TEACHERS


def _bc_sources() -> tuple[str, ...]:
    from sb3_mapf.maddpg.labels import BC_SOURCES

    return BC_SOURCES


def _action_schemes() -> tuple[str, ...]:
    from sb3_mapf.maddpg.action_schemes import ACTION_SCHEMES

    return tuple(ACTION_SCHEMES)


GuideName = Annotated[str, one_of(_guides)]
ShieldName = Annotated[str, one_of(_shields)]
ArrivalName = Annotated[str, one_of(_arrivals)]
ObsExtraName = Annotated[str, one_of(_obs_extras)]
PhysicsName = Annotated[str, one_of(_physics)]
TeacherName = Annotated[str, one_of(_teachers)]
BcSourceName = Annotated[str, one_of(_bc_sources)]
ActionSchemeName = Annotated[str, one_of(_action_schemes)]
#: ``algo.name``, ``algo.policy``, ``benchmark.method_kwargs`` keys: what :mod:`sb3_mapf.methods` allows.
AlgorithmName = Annotated[str, one_of(methods.algorithm_names)]
PolicyName = Annotated[str, one_of(methods.policy_names)]
MethodName = Annotated[str, one_of(methods.method_names)]


def _benchmark_method(value: str) -> str:
    """A registry name, or a trained model (``pretrained:NAME``, a model file or run directory) whose
    name and file are checked now (:func:`sb3_mapf.methods.model_method`), not after an hour of runs."""
    if methods.is_model_name(value):
        methods.model_method(value)  # ValueError: an unknown shipped model, a missing file
        return value
    options = methods.method_names()
    if value not in options:
        raise PydanticCustomError(
            "literal_error",
            "Input should be {expected}, or {models}",
            {"expected": methods.format_choices(options), "models": methods.MODEL_CHOICES},
        )
    return value


#: A ``benchmark.methods`` entry: a method of the registry or a trained model, evaluated as it is.
BenchmarkMethod = Annotated[str, AfterValidator(_benchmark_method)]
