"""Problem descriptions as text: parse YAML (or JSON, a YAML subset) into a PlanningProblem.

The one parser of problem files, shared by the bundled scenarios
(:mod:`~og_planner.core.models.scenarios`), the scenario library
(:mod:`~og_planner.core.models.scenario_library`) and problem files given by path.
"""

from __future__ import annotations

import json
from typing import Any, Mapping

from og_planner.core.models.errors import ProblemError
from og_planner.core.models.problem import PlanningProblem

__all__ = ["problem_from_text"]


def problem_from_text(text: str, source: str = "<text>") -> PlanningProblem:
    """Parse a YAML (or JSON, a YAML subset) problem description.

    Parameters
    ----------
    text : str
    source : str, optional
        Name used in error messages.

    Returns
    -------
    PlanningProblem
        Not yet validated (call :meth:`PlanningProblem.validate`).

    Raises
    ------
    ProblemError
        Unparsable text or bad fields.
    """
    data: Any
    try:
        import yaml  # optional dependency, only needed here

        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            msg = " ".join(str(exc).split())
            raise ProblemError.for_field("problem_file", source,
                                         f"not valid YAML/JSON: {msg}") from None
    except ImportError:  # pragma: no cover - PyYAML is a declared dependency
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ProblemError.for_field("problem_file", source, f"not valid JSON: {exc}") from None
    if not isinstance(data, Mapping):
        raise ProblemError.for_field("problem_file", source,
                                     "top level must be a mapping of fields")
    return PlanningProblem.from_dict(data)
