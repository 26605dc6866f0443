"""The shared parameter checks: what passes, what fails, and a message naming the parameter."""

import numpy as np
import pytest

from umanip_ros.core import checks
from umanip_ros.core.errors import ConfigError


def test_numbers_pass_as_plain_python_values():
    assert checks.positive(np.float64(0.5), 'x') == 0.5 and type(checks.positive(2, 'x')) is float
    assert checks.non_negative(0, 'x') == 0.0 and checks.number(-1.5, 'x') == -1.5
    assert checks.integer(np.int64(3), 'n') == 3 and checks.integer(0, 'n', low=0) == 0
    assert checks.one_of('paper', 'variant', ('consistent', 'paper')) == 'paper'
    assert checks.names(('x', 'y'), 'state_names') == ['x', 'y']


@pytest.mark.parametrize('check, value', [
    (checks.positive, 0), (checks.positive, -1.0), (checks.positive, float('nan')),
    (checks.positive, True), (checks.positive, 'six'), (checks.non_negative, -1e-9),
    (checks.number, float('inf')), (checks.integer, 0), (checks.integer, 1.0),
    (checks.integer, True), (checks.names, []), (checks.names, 'x'), (checks.names, ['x', 1]),
])
def test_bad_values_name_the_parameter(check, value):
    with pytest.raises(ConfigError, match="parameter 'p' must be"):
        check(value, 'p')


def test_the_owner_and_the_choices_are_in_the_message():
    with pytest.raises(ConfigError, match=r"^BCPolicy: parameter 'lr' must be a positive number"):
        checks.positive(-1, 'lr', owner='BCPolicy')
    with pytest.raises(ConfigError, match=r"one of \['consistent', 'paper'\], got 'best'"):
        checks.one_of('best', 'variant', ('consistent', 'paper'))
