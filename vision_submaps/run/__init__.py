"""Running the pipeline over a sequence: the per-frame pipeline, the runner, results, plots and the viewer."""

from vision_submaps.run.pipeline import FrameRecord, FrontEndOutput, Pipeline, PipelineConfig, make_detector
from vision_submaps.run.plots import plot_with_truth
from vision_submaps.run.results import FRAME_COLUMNS, ResultsWriter, read_run
from vision_submaps.run.runner import RunSummary, run_sequence, single_threaded_libraries

__all__ = [
    "FRAME_COLUMNS",
    "FrameRecord",
    "FrontEndOutput",
    "Pipeline",
    "PipelineConfig",
    "ResultsWriter",
    "RunSummary",
    "make_detector",
    "plot_with_truth",
    "read_run",
    "run_sequence",
    "single_threaded_libraries",
]
