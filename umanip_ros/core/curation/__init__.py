"""The curation: parameters, aleatoric uncertainty, conflict resolution, the job and its report.

Layer 3.  :mod:`params` imports nothing heavy (no torch, scikit-learn or scipy), so the command
line and the curator node can read the defaults without loading the algorithm.
"""
