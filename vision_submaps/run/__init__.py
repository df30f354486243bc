"""Running the pipeline over a sequence: the per-frame pipeline, the runner, results, plots and the viewer.

The names below are imported on first use (PEP 562): a module that needs only the configuration does not load
the plots (matplotlib) or the runner.
"""

from __future__ import annotations

from vision_submaps.core.lazy import lazy_exports

#: Public name -> the module of the package that defines it.
_EXPORTS = {
    "FrameRecord": "pipeline",
    "FrontEndOutput": "pipeline",
    "Pipeline": "pipeline",
    "PipelineConfig": "pipeline",
    "make_detector": "pipeline",
    "plot_with_truth": "plots",
    "FRAME_COLUMNS": "results",
    "ResultsWriter": "results",
    "read_run": "results",
    "RunSummary": "runner",
    "run_sequence": "runner",
    "single_threaded_libraries": "runner",
}

__all__ = sorted(_EXPORTS)

__getattr__ = lazy_exports(__name__, _EXPORTS)
