"""The curation parameters, their defaults and what they mean: the one home of all three.

:class:`ConflictResolver`'s defaults, the ``umanip`` command line's help and the curator node's
declared parameters (with :data:`DESCRIPTIONS`) are read from here; ``config/curator.yaml``
repeats the defaults as ROS parameters, and a test checks that the two agree.  The paper's values
are tau 0.4, m 6, r 0.1 and a KDE bandwidth of 0.15; by default tau adapts to the data instead
(``tau`` 0: ``tau_factor`` times the data set's noise floor, see ``resolver``).  This module
imports nothing heavy (no torch, scikit-learn or scipy), so reading the defaults costs nothing.
"""

import dataclasses
from dataclasses import dataclass, field

from umanip_ros.core import checks
from umanip_ros.core.data.schema import DEFAULT_ACTION, DEFAULT_STATE
from umanip_ros.core.errors import ConfigError

#: ``'consistent'`` (the default) or ``'paper'`` (exactly Algorithm 1); see ``resolver``.
VARIANTS = ('consistent', 'paper')
#: The paper's tau, used by ``variant='paper'`` when no tau is given.
PAPER_TAU = 0.4


@dataclass
class CurationParams:
    """Everything ``umanip curate`` and the curator node let a user set."""

    tau: float = 0.0
    tau_factor: float = 4.0
    m: float = 6.0
    r: float = 0.1
    bandwidth: float = 0.15
    min_samples: int = 3
    variant: str = 'consistent'
    max_passes: int = 4
    random_state: int = 0
    state_names: list = field(default_factory=lambda: list(DEFAULT_STATE))
    action_names: list = field(default_factory=lambda: list(DEFAULT_ACTION))
    uncertainty_steps: int = 800
    policy_steps: int = 1000

    def validate(self):
        """Check every field (:mod:`umanip_ros.core.checks`); returns self."""
        checks.non_negative(self.tau, 'tau')
        for name in ('tau_factor', 'm', 'r', 'bandwidth'):
            checks.positive(getattr(self, name), name)
        for name in ('min_samples', 'max_passes', 'uncertainty_steps', 'policy_steps'):
            checks.integer(getattr(self, name), name)
        checks.one_of(self.variant, 'variant', VARIANTS)
        for name in ('state_names', 'action_names'):
            checks.names(getattr(self, name), name)
        return self

    def to_dict(self):
        """The fields as a dict (lists copied)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, values):
        """Build from a mapping, rejecting unknown keys by name."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ConfigError(f'unknown curation parameter(s) {unknown}; known: {sorted(known)}')
        return cls(**values).validate()


#: One line per field: the command line's help and the curator node's parameter descriptions.
DESCRIPTIONS = {
    'tau': 'uncertainty threshold; 0 adapts it to the data (tau_factor x the noise floor)',
    'tau_factor': 'an adapted tau is this many times the median uncertainty',
    'm': 'DBSCAN radius = m * eps',
    'r': 'radius of the kept action choice around a_s',
    'bandwidth': 'Gaussian KDE bandwidth',
    'min_samples': 'DBSCAN min points; smallest cluster and action choice',
    'variant': 'consistent, or paper (exactly Algorithm 1)',
    'max_passes': 'largest number of resolve passes',
    'random_state': 'seed of the networks',
    'state_names': 'pose fields of the state (x y z qx qy qz qw)',
    'action_names': 'twist fields of the action (vx vy vz wx wy wz)',
    'uncertainty_steps': 'training steps of each uncertainty network',
    'policy_steps': 'training steps of the retrained policy',
}

#: The defaults, for signatures and help texts that show them.
DEFAULTS = CurationParams()
