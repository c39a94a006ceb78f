"""The paper's three planning scenarios (Section V) and problem-file loading.

The data lives in YAML files shipped inside this package
(``og_planner/core/models/scenario_files/*.yaml``, read with :mod:`importlib.resources`),
one per scenario, every value exactly as printed in the paper; modelling
choices are documented as comments in those files:

* ``paper_range_squared`` - Section V-A, range-squared, 3 landmarks;
* ``paper_range`` - Section V-B, range, 2 landmarks;
* ``paper_range_low_noise`` - Section V-C, range, 3 landmarks, low noise;
* ``diff_drive_range`` - a unicycle (dt 0.05 s, K = 100) among 3 range beacons;
* ``diff_drive_range_bearing`` - the same robot with range and heading-relative bearing
  of 3 beacons whose positions are uncertain (5 cm).

Common data of the paper's scenarios (:data:`PAPER_SCENARIOS`): single integrator,
``K = 7``, ``r_u = 0.8``, ``r_g = 0.1``,
``x_g = (-1, 2.25)``, ``x_hat_0 = (-1.5, -0.5)``, ``W = 0`` and the initial
three-segment path through ``(-1.5,-0.5), (-1.4,0.21), (-1.1,1.369), (-1,2.25)``
walked in 2, 3, 2 steps.

:func:`load_scenario` also loads the problems of the scenario library
(:mod:`~og_planner.core.models.scenario_library`: rooms, corridors, beacon lines and fields,
long horizons, diff-drive; ``og-scenarios list``) by name, and problem files by path.
"""

from __future__ import annotations

import os
from importlib import resources
from typing import List, Union

from og_planner.core.models.errors import ProblemError
from og_planner.core.models.problem import PlanningProblem
from og_planner.core.models.problem_text import problem_from_text
from og_planner.core.models.scenario_library import LIBRARY, load_library_problem

__all__ = ["SCENARIOS", "PAPER_SCENARIOS", "load_scenario", "list_scenarios", "load_problem_file"]

#: The paper's three scenarios (Section V): the report's paper claims are about these.
PAPER_SCENARIOS = ("paper_range_squared", "paper_range", "paper_range_low_noise")

#: Every bundled scenario: the paper's and the diff-drive robot's (issue 17).
SCENARIOS = PAPER_SCENARIOS + ("diff_drive_range", "diff_drive_range_bearing")

_DATA_DIR = "scenario_files"


def list_scenarios() -> List[str]:
    """Names of the bundled scenarios (:data:`SCENARIOS`)."""
    return list(SCENARIOS)


def load_problem_file(path: Union[str, os.PathLike]) -> PlanningProblem:
    """Load a problem from a YAML or JSON file.

    Raises
    ------
    ProblemError
        Missing/unreadable file, bad syntax, bad fields.
    """
    try:
        with open(path, "r", encoding="utf-8") as fh:
            text = fh.read()
    except OSError as exc:
        raise ProblemError.for_field("problem_file", str(path),
                                     f"cannot read: {exc.strerror}") from None
    return problem_from_text(text, source=str(path))


def load_scenario(name_or_path: Union[str, os.PathLike] = "paper_range_squared") -> PlanningProblem:
    """Load a bundled scenario or a library problem by name, or a problem file by path.

    Parameters
    ----------
    name_or_path : str or path-like
        One of :data:`SCENARIOS`, one of the scenario library's problems
        (:data:`~og_planner.core.models.scenario_library.LIBRARY`), or a path to a YAML/JSON
        problem file.

    Returns
    -------
    PlanningProblem
        Validated; bundled scenarios carry ``initial_controls`` = the paper's
        three-segment initial path, library problems their feasible initial path.

    Raises
    ------
    ProblemError
        Unknown name (and no such file) or invalid content.
    """
    key = str(name_or_path)
    if key in SCENARIOS:
        text = (resources.files(__package__) / _DATA_DIR / f"{key}.yaml").read_text(
            encoding="utf-8")
        problem = problem_from_text(text, source=f"{key}.yaml")
    elif key in LIBRARY:
        return load_library_problem(key)
    elif os.path.isfile(key):
        problem = load_problem_file(key)
    else:
        raise ProblemError.for_field(
            "scenario", key, f"neither a bundled scenario {SCENARIOS}, nor one of the "
            f"{len(LIBRARY)} library problems (og-scenarios list), nor an existing file"
        )
    return problem.validate()
