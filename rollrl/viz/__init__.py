"""Visualization of rollouts with rerun (.rrd recordings)."""

from rollrl.viz.rerun_log import RolloutRecorder, read_recording_entities, read_scalar_series

__all__ = ["RolloutRecorder", "read_recording_entities", "read_scalar_series"]
