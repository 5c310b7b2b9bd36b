"""The paper's hyperparameters that more than one layer needs, in one place (Chen et al. 2024, §5).

The env's terminal completion (``success_discount``), the config, the MADDPG family's signatures and the
benchmark's shared SB3 learners all read them from here, so that changing the discount or the widths is
one edit. Plain values only: this module imports nothing, so the env and the config pay for no torch.
"""

from __future__ import annotations

__all__ = ["ACTOR_NET", "CRITIC_NET", "GAMMA", "default_net_arch"]

#: The discount of the learners (and of the env's terminal completion, which must match it).
GAMMA = 0.95
#: Hidden widths of the shared actor.
ACTOR_NET: tuple[int, ...] = (256, 256)
#: Hidden widths of the central critic: the paper's "five layers of 512" read as five linear layers (four
#: hidden of 512 and the output).
CRITIC_NET: tuple[int, ...] = (512, 512, 512, 512)


def default_net_arch(actor: list[int] | None = None, critic: list[int] | None = None) -> dict[str, list[int]]:
    """The MADDPG family's ``net_arch``: ``pi`` the actor's widths, ``qf`` the critic's; the paper's where
    ``None``.

    :param actor: hidden widths of the shared actor
    :param critic: hidden widths of the critic
    """
    return {
        "pi": list(ACTOR_NET if actor is None else actor),
        "qf": list(CRITIC_NET if critic is None else critic),
    }
