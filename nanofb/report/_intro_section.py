"""Report section: the title, what the paper proposes, the run sizes and the numbered conclusions."""

from __future__ import annotations

from ..validate import RunSettings
from ._markdown import conclusion_lines

__all__ = ["intro_markdown"]


def intro_markdown(*, quick: bool, settings: RunSettings, conclusions: list[tuple[str, str]]) -> str:
    """The report's head: title, summary of the paper, ensemble sizes and the conclusions.

    Parameters
    ----------
    quick : bool
        Whether the reproduction ran in quick mode (the text says so).
    settings : RunSettings
        Sizes of the ensembles at the paper's noise.
    conclusions : list of (str, str)
        ``(sentence, anchor)`` pairs (:func:`~nanofb.report._conclusions.conclusions`).

    Returns
    -------
    str
        Markdown.
    """
    s = settings
    mode = (
        "**QUICK MODE**: fewer paths, shorter runs and fewer sweep cells; statistics are rough. "
        if quick
        else ""
    )
    interval = f"{s.save_every:g} s" if s.save_every else "a few ms (see Runs)"
    return "\n".join([
        "# nanofb reproduction of Zhang et al., *Suppressing nano-scale stick-slip motion by feedback*",
        "",
        "The paper proposes a feedback that makes the tip of an atomic force microscope slide at a constant "
        "velocity over a crystal lattice instead of sticking and slipping. nanofb re-derives its analysis "
        "and re-simulates its model; every number below is computed by nanofb from the paper's equations "
        "(symbolic derivation) or from its nonlinear simulator, and the paper's quoted values appear only "
        "in the 'paper says' column.",
        "",
        f"{mode}Ensembles at the paper's noise: {s.n_paths} paths x {s.t_end:g} s per run, seed {s.seed}, "
        f"output every {interval}; the other regimes' sizes are stated where they are used.",
        "",
        '<a id="conclusions"></a>',
        "## Conclusions",
        "",
        *conclusion_lines(conclusions),
    ])
