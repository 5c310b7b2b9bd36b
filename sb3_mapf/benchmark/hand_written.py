"""Hand-written text on a generated results page, kept when the page's command rewrites it.

A results page under ``docs/results/`` (``MOVINGAI.md``, ``RESULTS.md``, ``PAPER.md``, ...) is the
generated tables of one command (``sb3-mapf benchmark --results PAGE``,
``python -m sb3_mapf.benchmark.paper_page ... --out PAGE``) followed by notes written by hand (what
the run shows and does not). Everything from the line :data:`MARKER` to the end of the old page is
hand-written: a rerun writes the new generated part and appends that text unchanged, so the notes
are not lost (their figures may then need updating by hand: they quote the old run). A page without
the marker is replaced whole.
"""

from __future__ import annotations

__all__ = ["MARKER", "keep_hand_written"]

#: The line that starts a page's hand-written part.
MARKER = "<!-- hand-written below: regenerating this page keeps everything from this line on -->"


def keep_hand_written(generated: str, old: str | None) -> str:
    """The page to write: ``generated``, followed by ``old``'s hand-written part if it has one.

    :param generated: the page the benchmark made (without a marker of its own)
    :param old: the page there now, or ``None`` if there is none
    """
    if old is None:
        return generated
    lines = old.splitlines(keepends=True)
    at = next((i for i, line in enumerate(lines) if line.strip() == MARKER), None)
    if at is None:
        return generated
    return generated.rstrip("\n") + "\n\n" + "".join(lines[at:])
