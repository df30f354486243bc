"""Running the pipeline over a sequence: the per-frame pipeline, the runner, results, plots and the viewer."""
