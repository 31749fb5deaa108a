"""Running a training: the run config and its presets, the jit-able trainer, data parallelism,
checkpoints, run directories, logs, and what train.py says at the start and end of a run."""
