"""Evaluation against ground truth: area transitions, trajectory error, landmark partitions."""
