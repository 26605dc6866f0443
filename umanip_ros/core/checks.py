"""The parameter checks of the whole package: one set of rules, one wording.

The core and the nodes check their parameters with these, so that a bad value fails the same way
everywhere: a :class:`ConfigError` naming the parameter and what was expected, e.g. ``parameter
'tau' must be a positive number, got -1``.  ``owner`` prefixes the message with who refused it
(``BCPolicy: parameter 'lr' ...``).  Booleans never pass as numbers (``True`` is no rate), NaN and
inf never pass; numpy scalars do.  Each check returns the value as a plain Python value.
"""

import math
import numbers

from umanip_ros.core.errors import ConfigError


def fail(name, expected, value, owner=None):
    """Raise the :class:`ConfigError` of parameter ``name``: ``expected``, got ``value``."""
    where = f'{owner}: ' if owner else ''
    raise ConfigError(f'{where}parameter {name!r} must be {expected}, got {value!r}')


def _real(value):
    return not isinstance(value, bool) and isinstance(value, numbers.Real) \
        and math.isfinite(value)


def number(value, name, owner=None):
    """A finite number, as a float."""
    if not _real(value):
        fail(name, 'a finite number', value, owner)
    return float(value)


def positive(value, name, owner=None):
    """A finite number > 0, as a float."""
    if not _real(value) or value <= 0:
        fail(name, 'a positive number', value, owner)
    return float(value)


def non_negative(value, name, owner=None):
    """A finite number >= 0, as a float."""
    if not _real(value) or value < 0:
        fail(name, 'a number >= 0', value, owner)
    return float(value)


def integer(value, name, low=1, owner=None):
    """An integer >= ``low``, as an int."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < low:
        fail(name, f'an integer >= {low}', value, owner)
    return int(value)


def one_of(value, name, choices, owner=None):
    """One of ``choices``, unchanged."""
    if not any(value == choice for choice in choices):
        fail(name, f'one of {list(choices)}', value, owner)
    return value


def names(value, name, owner=None):
    """A non-empty sequence of strings (field names), as a list."""
    if isinstance(value, str) or not value or not all(isinstance(v, str) for v in value):
        fail(name, 'a non-empty list of field names', value, owner)
    return list(value)
