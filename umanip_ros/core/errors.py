"""The package's exception family.

Every error the core raises on bad input is a :class:`UmanipError`, so callers (the CLI, the ROS
nodes) can catch one type, report its message and keep running.  Messages name the file, the topic
or the parameter and say what was expected.
"""


class UmanipError(Exception):
    """Base class of every error umanip_ros raises on purpose."""


class BagFormatError(UmanipError):
    """A bag is missing, unreadable, empty, or does not follow the bag schema."""


class ConfigError(UmanipError):
    """A parameter, scenario file or saved model is invalid."""


class DataError(UmanipError):
    """Arrays handed to an estimator have the wrong shape or hold NaN / inf."""
