"""The trained models shipped in the package, loadable by name without training: the one registry.

Each entry names its file (package data beside this module), the config it was trained with (the
run's resolved ``config.yaml``, shipped beside it), the commands that made it, what it is, and the
SHA-256 of the file, which is checked before every load (an edited or damaged copy is refused,
naming the file and both digests). ``pretrained:NAME`` works wherever a model path does::

    import sb3_mapf
    model = sb3_mapf.load("pretrained:movingai")       # checked, no unpickling

    from sb3_mapf import MADDPG, models
    model = MADDPG.load(models.path("movingai"))      # path() checks the digest first

    sb3-mapf evaluate pretrained:movingai yield --maps random-32-32-10 --agents 8 16 32

The files hold plain data only (:mod:`sb3_mapf.maddpg.model_file`), so they load without
``trust_pickle``; the algorithm class is the one the file records. The loader of every model file,
shipped or not, is :mod:`sb3_mapf.models.loading` (``sb3_mapf.load``). This module imports neither
torch nor SB3.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "MODELS",
    "PREFIX",
    "PretrainedModel",
    "UnknownModelError",
    "check_digest",
    "config_path",
    "get",
    "is_pretrained",
    "names",
    "path",
    "sha256_of",
    "shipped_file",
]

#: ``pretrained:NAME`` names a shipped model wherever a model path is accepted.
PREFIX = "pretrained:"
#: Where the shipped files are (package data).
HERE = Path(__file__).resolve().parent


class UnknownModelError(ValueError):
    """No shipped model has that name (the message lists the names there are)."""


@dataclass(frozen=True)
class PretrainedModel:
    """One shipped model.

    :param name: what ``pretrained:NAME`` and :func:`path` take
    :param file: the model zip, relative to this package
    :param config: the resolved config it was trained with (the run's ``config.yaml``), relative to this
        package; ``sb3-mapf evaluate pretrained:NAME`` evaluates with its env settings
    :param command: the commands that made the file, from a checkout's root
    :param description: what it is and what it does not do
    :param sha256: hex digest of ``file``, checked at every load
    """

    name: str
    file: str
    config: str
    command: str
    description: str
    sha256: str

    @property
    def file_path(self) -> Path:
        return HERE / self.file

    @property
    def config_path(self) -> Path:
        return HERE / self.config


MODELS: dict[str, PretrainedModel] = {
    model.name: model
    for model in (
        PretrainedModel(
            name="movingai",
            file="movingai.zip",
            config="movingai.yaml",
            command=(
                "sb3-mapf train --config configs/movingai-train.yaml --run-dir runs/movingai-train && "
                "python -m sb3_mapf.models ship runs/movingai-train movingai"
            ),
            description=(
                "MADDPG (Gumbel-softmax) shared actor [128, 128] for teams of any size, trained on "
                "generated random / room / maze / warehouse maps (seeds 1-3) with 8 robots, the yield "
                "guide's warm-up, behaviour-cloning pretrain and BC term, and the k-nearest central "
                "critic; its observation needs env guide='yield'. It reproduces the yield guide "
                "(docs/PRETRAINED.md has its figures): it is no better than the guide."
            ),
            sha256="f412bf8f20233e822e53147960acef5365c5fd1391a094d6c6c92b6ff523f658",
        ),
        PretrainedModel(
            name="movingai-pibt",
            file="movingai-pibt.zip",
            config="movingai-pibt.yaml",
            command=(
                "python -m sb3_mapf.training.shield_imitation --out runs/shield-imitation --rounds 8 "
                "--episodes 10 --steps 2500 --agents 8 16 24 --time-budget 960 && "
                "python -m sb3_mapf.models ship runs/shield-imitation movingai-pibt"
            ),
            description=(
                "MADDPG-shaped shared actor whose 9 outputs rank each robot's moves for the pibt shield "
                "(its config: env shield='pibt', obs_extras=['cost_to_go']): imitation of LaCAM's next "
                "move first and the rest by cost-to-go, the 8 grid symmetries, DAgger through the shield, "
                "on generated random and room maps with 8-24 robots. It matches PIBT with greedy "
                "preferences under the same shield, no more (docs/results/SHIELD_PREFERENCES.md): the "
                "greedy rule learned; its critic is untrained."
            ),
            sha256="3b00db5ef4bb68974b4e68b596843b4085d1b573727ac45c987db7b3095e478a",
        ),
    )
}


def names() -> tuple[str, ...]:
    """The names of the shipped models."""
    return tuple(MODELS)


def get(name: str) -> PretrainedModel:
    """The registry entry of ``name``.

    :raises UnknownModelError: naming ``name`` and the models there are
    """
    try:
        return MODELS[name]
    except (KeyError, TypeError):
        raise UnknownModelError(
            f"no shipped model named {name!r}; available: {', '.join(PREFIX + n for n in MODELS)}"
        ) from None


def sha256_of(file: str | Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(file, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def shipped_file(name: str) -> Path:
    """The shipped file of model ``name``, not checked yet (:func:`check_digest` does that).

    :raises UnknownModelError: no such model (listing the names)
    :raises FileNotFoundError: the package was installed without its model files
    """
    file = get(name).file_path
    if not file.is_file():
        raise FileNotFoundError(
            f"shipped model {PREFIX}{name}: {file} is missing (the package was installed without its "
            "model files; reinstall sb3-mapf)"
        )
    return file


def check_digest(name: str, actual: str) -> None:
    """Refuse a shipped file of model ``name`` whose hex SHA-256 ``actual`` is not the registry's.

    :raises ModelFileError: naming the file and both digests (edited, damaged or replaced)
    """
    entry = get(name)
    if actual != entry.sha256:
        from sb3_mapf.maddpg.model_file import ModelFileError

        raise ModelFileError(
            f"{entry.file_path}: shipped model {PREFIX}{name} fails its SHA-256 check (expected "
            f"{entry.sha256}, file has {actual}): the file was edited or damaged; reinstall sb3-mapf"
        )


def path(name: str) -> Path:
    """The shipped file of model ``name``, after checking its SHA-256 (for ``MADDPG.load(path(name))``).

    :raises UnknownModelError: no such model (listing the names)
    :raises FileNotFoundError: the package was installed without its model files
    :raises ModelFileError: the file's digest is not the registry's (edited, damaged or replaced)
    """
    file = shipped_file(name)
    check_digest(name, sha256_of(file))
    return file


def config_path(name: str) -> Path:
    """The config model ``name`` was trained with (a YAML for :func:`sb3_mapf.config.load_config`)."""
    return get(name).config_path


def is_pretrained(spec: object) -> bool:
    """Whether ``spec`` is a ``pretrained:NAME`` string (``Path`` objects never are)."""
    return isinstance(spec, str) and spec.startswith(PREFIX)
