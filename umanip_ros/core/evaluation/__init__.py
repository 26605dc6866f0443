"""Evaluating policies: point-mass rollouts, trials on the arm, results, experiments (layer 4)."""
