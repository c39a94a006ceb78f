"""Physical plausibility of measurements (``og_planner.core.estimation.plausibility``, issue 12)."""
import math

import numpy as np
import pytest

from og_planner.core.models.errors import ProblemError
from og_planner.core.estimation.plausibility import (
    KINDS,
    check_max_range,
    implausible,
    implausible_reason,
    implausible_runs,
    reason_kind,
)


def test_impossible_values_by_model():
    assert implausible('range_squared', [-5.0, 0.5, 1e3], 50.0) == [
        (0, 'negative range_squared')]
    assert implausible('range_squared', [1251.0], 50.0)[0][1].startswith('beyond max_range 50 m')
    assert implausible('range', [-0.1, 51.0, 3.0], 50.0) == [
        (0, 'negative range'), (1, 'beyond max_range 50 m')]
    assert implausible('bearing', [3.2, -3.0], 50.0) == [(0, 'bearing outside [-pi, pi]')]
    assert implausible('range', [math.nan, math.inf], 50.0) == [
        (0, 'non-finite'), (1, 'non-finite')]
    assert implausible('range', [1e9], math.inf) == []


def test_noise_tolerance():
    """The simulated sensor adds Gaussian noise: -0.09 near a landmark is a measurement."""
    sigma = math.sqrt(0.1)
    assert implausible('range_squared', [-0.09], 50.0) == [(0, 'negative range_squared')]
    assert implausible('range_squared', [-0.09], 50.0, [sigma]) == []
    assert implausible('range_squared', [-5.0], 50.0, [sigma]) == [(0, 'negative range_squared')]
    assert implausible('bearing', [math.pi + 0.05], 50.0, [0.02]) == []
    assert implausible('bearing', [math.pi + 0.2], 50.0, [0.02]) != []


def test_per_row_kinds():
    """range_bearing: each value by its kind; without kinds only the finiteness."""
    kinds = ['range', 'bearing', 'bearing', 'range']
    values = [-0.5, 3.5, math.nan, 0.2]
    assert implausible('range_bearing', values, 50.0, kinds=kinds) == [
        (0, 'negative range'), (1, 'bearing outside [-pi, pi]'), (2, 'non-finite')]
    assert implausible('range_bearing', values, 50.0) == [(2, 'non-finite')]
    assert implausible('range_bearing', [-0.05, 3.2], 50.0, [0.1, 0.1],
                       kinds=['range', 'bearing']) == []  # within 5 sigma of the bounds
    assert implausible('range_bearing', [-0.05, 3.2], 50.0, [0.1, 0.01],
                       kinds=['range', 'bearing']) == [(1, 'bearing outside [-pi, pi]')]
    Z = np.array([[1.0, 3.0], [-1.0, 0.0], [1.0, -3.2], [math.inf, 0.0]])
    assert implausible_runs('range_bearing', Z, kinds=['range', 'bearing']).tolist() == [
        False, True, True, True]
    assert 'landmark 7: bearing outside' in implausible_reason(
        'range_bearing', [7, 7], [1.0, 4.0], 50.0, kinds=['range', 'bearing'])


def test_reason_kind_and_text():
    for kind in KINDS:
        assert reason_kind(kind) == kind
    assert reason_kind('negative range_squared') == 'negative range_squared'
    assert reason_kind('beyond max_range 50 m') == 'beyond max_range'
    with pytest.raises(ValueError):
        reason_kind('gated')
    text = implausible_reason('range_squared', [0, 1, 2], [-5.0, 1.0, -6.0], 50.0)
    assert 'landmark 0: negative range_squared (-5)' in text and 'landmark 2' in text


@pytest.mark.parametrize('value', [0.0, -1.0, math.nan, math.inf, 'x', True])
def test_max_range_is_checked(value):
    with pytest.raises(ProblemError, match='max_range'):
        check_max_range(value)
    assert check_max_range(math.inf, allow_inf=True) == math.inf
