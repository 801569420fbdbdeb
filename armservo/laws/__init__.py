"""Error laws, selectable by name (DESIGN §4): ``classic``, ``paper``, ``on_ellipse``, ``phase``.

Each law turns the observations into a task error ``e`` and its interaction matrix ``L``
(``ė = L v_c``), in the manner of ViSP's ``vpServo`` (explicit choice of feature and matrix).
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any

from armservo.laws.base import ErrorLaw, LawInput, LawOutput, LawStatus, inactive
from armservo.laws.classic import ClassicLaw
from armservo.laws.on_ellipse import OnEllipseLaw
from armservo.laws.paper import PaperLaw
from armservo.laws.phase import PhaseLaw
from armservo.laws.trajectory import TrajectoryLaw
from armservo.traces import TraceEstimator

#: Law constructors by name.
LAWS: dict[str, Callable[..., ErrorLaw]] = {
    "classic": ClassicLaw,
    "paper": PaperLaw,
    "on_ellipse": OnEllipseLaw,
    "phase": PhaseLaw,
}

DEFAULT_LAW = "phase"


def keeps_traces(name: str) -> bool:
    """Whether the law of that name keeps and fits traces (a :class:`TrajectoryLaw`; all but
    ``classic``). False for an unknown name."""
    law = LAWS.get(name)
    return isinstance(law, type) and issubclass(law, TrajectoryLaw)


def law_option_names(name: str) -> frozenset[str]:
    """The options the law of that name takes: its constructor's keywords, and for a law that
    keeps traces (:func:`keeps_traces`) those of :class:`~armservo.traces.TraceEstimator`.

    Raises:
        ValueError: unknown name.
    """
    if name not in LAWS:
        raise ValueError(f"unknown law {name!r}; known laws: {', '.join(sorted(LAWS))}")
    kinds = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    own = {p.name for p in inspect.signature(LAWS[name]).parameters.values() if p.kind in kinds}
    if keeps_traces(name):
        own |= {p.name for p in inspect.signature(TraceEstimator).parameters.values()
                if p.kind in kinds} - {"k", "fps"}  # (given by setup)
    return frozenset(own)


def make_law(name: str | ErrorLaw, **options: Any) -> ErrorLaw:
    """Law by name, built with ``options`` (or an :class:`ErrorLaw` passed through as it is).

    Raises:
        ValueError: unknown name (the message lists the known ones).
        TypeError: ``name`` neither a string nor an :class:`ErrorLaw`, an option the law does not
            take (:func:`law_option_names`), or options given with an :class:`ErrorLaw` (already
            built: they would be ignored).
    """
    if isinstance(name, ErrorLaw):
        if options:
            raise TypeError(f"law options ({', '.join(sorted(options))}) were given with a law "
                            f"already built ({type(name).__name__}); pass them to its constructor")
        return name
    if not isinstance(name, str):
        raise TypeError(f"law must be a law name or an ErrorLaw, got {type(name).__name__}")
    unknown = sorted(set(options) - law_option_names(name))
    if unknown:
        raise TypeError(f"unknown option{'s' * (len(unknown) > 1)} {', '.join(map(repr, unknown))} "
                        f"of the {name} law; its options: {', '.join(sorted(law_option_names(name)))}")
    return LAWS[name](**options)


__all__ = [
    "DEFAULT_LAW",
    "LAWS",
    "ClassicLaw",
    "ErrorLaw",
    "LawInput",
    "LawOutput",
    "LawStatus",
    "OnEllipseLaw",
    "PaperLaw",
    "PhaseLaw",
    "TrajectoryLaw",
    "inactive",
    "keeps_traces",
    "law_option_names",
    "make_law",
]
