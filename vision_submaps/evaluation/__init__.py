"""Evaluation against ground truth: area transitions, trajectory error, landmark partitions."""

from vision_submaps.evaluation.config import EvaluationConfig
from vision_submaps.evaluation.evaluate import evaluate_results, summary_row
from vision_submaps.evaluation.partitions import partition_scores
from vision_submaps.evaluation.results import detector_name, read_results, read_run_json
from vision_submaps.evaluation.trajectory import associate_poses, trajectory_errors, umeyama_alignment
from vision_submaps.evaluation.transitions import match_transitions, split_consistency, travel_along_truth
from vision_submaps.evaluation.truth import Truth, read_truth
from vision_submaps.evaluation.truth_check import match_run_and_truth

__all__ = [
    "EvaluationConfig",
    "Truth",
    "associate_poses",
    "detector_name",
    "evaluate_results",
    "match_run_and_truth",
    "match_transitions",
    "partition_scores",
    "read_results",
    "read_run_json",
    "read_truth",
    "split_consistency",
    "summary_row",
    "trajectory_errors",
    "travel_along_truth",
    "umeyama_alignment",
]
