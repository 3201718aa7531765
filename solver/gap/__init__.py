"""Sim-to-real gap diagnosis (docs/design.md §8, docs/gap.md).

Where the gap between a model and data lies, which unmodelled effect causes it,
and how far it shrinks once the effect is added, judged on held-out groups.

>>> from solver.gap import candidate_names
>>> sorted(candidate_names())[:2]
['lateral_bulldozing:eq5.20', 'lateral_bulldozing:sidewall']
"""

from .base import ClosedFormBase, Evaluator, KimaBase
from .candidates import Candidate, Param, candidate_names, register, registry
from .data import Campaign, combine, load_campaign
from .diagnose import GapConfig, diagnose, make_folds
from .report import build_report, write_report

__all__ = ["load_campaign", "combine", "Campaign", "KimaBase", "ClosedFormBase", "Evaluator", "Candidate",
           "Param", "register", "registry", "candidate_names", "GapConfig", "diagnose", "make_folds",
           "build_report", "write_report", "run_gap"]


def run_gap(paths, out=None, base=None, config=None, plots=True, progress=None, control=None):
    """Load campaign file(s), diagnose against ``base`` (default KIMA) and write the report.

    Parameters
    ----------
    paths : str, Path or list
        Campaign CSV file(s); several files are stacked (a channel missing in one file is unmeasured there).
    out : str or Path, optional
        Output folder; None: no files written.
    base : base model, optional
        Default :class:`KimaBase` with the test-field soil and the Bridgestone tire.
    config : GapConfig, optional
    plots : bool
        Write PNG plots.
    progress : callable, optional
        Stage messages.
    control : str, Path or list, optional
        Control campaign file(s): the control-aware diagnosis
        (:func:`solver.gap.control.diagnose_with_control`). Default None: off.

    Returns
    -------
    dict
        The report (``report.json`` content).
    """
    if isinstance(paths, (str, bytes)) or hasattr(paths, "is_file"):
        paths = [paths]
    camp = combine([load_campaign(p) for p in paths])
    if control is not None:
        from .control import diagnose_with_control

        if isinstance(control, (str, bytes)) or hasattr(control, "is_file"):
            control = [control]
        an = diagnose_with_control(camp, combine([load_campaign(p) for p in control]), base or KimaBase(), config,
                                   progress)
    else:
        an = diagnose(camp, base or KimaBase(), config, progress)
    if out is None:
        return build_report(an)
    return write_report(an, out, plots=plots)
