"""Policies learned from demonstrations: BC and MDN estimators, normalisation, networks, saving.

Layer 2.  ``from umanip_ros.core.policy import BCPolicy, MDNPolicy, load_policy`` works without
importing torch: torch is imported by ``fit`` only, so a node that runs a saved policy never
loads it.
"""

from umanip_ros.core.policy.estimators import BCPolicy, MDNPolicy
from umanip_ros.core.policy.io import load_policy, save_policy

__all__ = ['BCPolicy', 'MDNPolicy', 'load_policy', 'save_policy']
