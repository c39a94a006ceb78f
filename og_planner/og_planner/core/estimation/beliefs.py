"""The belief of an execution, built from its filter choice (:func:`make_belief`).

The closed loop, the Monte Carlo and the tracker step a belief of N runs through one protocol
(``x``, ``P``, ``x_prior``, ``P_prior``, ``step``, ``runs``, ``finite``, ``predict(U)``,
``update(Z, rows, measured) -> BatchOutcome``, ``nees(X_true)``, ``filter_spec``): one
Gaussian per run for ``ekf``, ``iekf`` and ``slr``
(:class:`~og_planner.core.estimation.ekf.BeliefBatch`), a Gaussian sum for ``gsf``
(:class:`~og_planner.core.estimation.gaussian_sum.GaussianSumBatch`) and particles for ``pf``
(:class:`~og_planner.core.estimation.particle.ParticleBatch`). This factory is the only
place that tells them apart.

No rclpy import here.
"""

from __future__ import annotations

from typing import Any, Optional, Sequence, Union

from og_planner.core.estimation.ekf import BeliefBatch
from og_planner.core.estimation.filters import check_filter
from og_planner.core.estimation.gaussian_sum import GaussianSumBatch
from og_planner.core.estimation.particle import ParticleBatch
from og_planner.core.models.motion_model import MotionModel
from og_planner.core.models.observation_model import ObservationModel

__all__ = ["Belief", "make_belief"]

#: A belief of N runs (the protocol of the module docstring).
Belief = Union[BeliefBatch, GaussianSumBatch, ParticleBatch]


def make_belief(motion: MotionModel, observation: ObservationModel, mean: Any, covariance: Any,
                process_noise: Any, gate_probability: Optional[float] = None,
                filter: Any = "ekf", runs: Optional[int] = None,
                seeds: Optional[Sequence[int]] = None) -> Belief:
    """Build the belief of N runs at the prior ``N(mean, covariance)`` for a filter choice.

    Parameters
    ----------
    motion, observation, mean, covariance, process_noise, gate_probability, runs
        As for :class:`~og_planner.core.estimation.ekf.BeliefBatch`.
    filter : str or FilterSpec
        :func:`~og_planner.core.estimation.filters.check_filter`.
    seeds : sequence of int, optional
        The runs' seeds (the particle filter's streams; ignored by the others).

    Returns
    -------
    BeliefBatch, GaussianSumBatch or ParticleBatch
    """
    spec = check_filter(filter)
    if spec.name == "gsf":
        return GaussianSumBatch(motion, observation, mean, covariance, process_noise,
                                gate_probability, spec, runs=runs)
    if spec.name == "pf":
        return ParticleBatch(motion, observation, mean, covariance, process_noise,
                             gate_probability, spec, runs=runs, seeds=seeds)
    return BeliefBatch(motion, observation, mean, covariance, process_noise, gate_probability,
                       spec, runs=runs)
