"""Environments: the pose-following task (single and vectorized)."""
