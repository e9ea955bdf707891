"""Bird's-eye-view pictures of tracks and predicted futures (``motp-viz``).

- ``bev``: draw / render one keyframe (GT, detections, tracks by id + history, K modes, best mode,
  GT future) in metres from the ego, sized for a paper; PNG / PDF / SVG and GIF writers.
- ``inputs``: read a tracking submission, a prediction file, a detection file (docs/design.md formats).
- ``scene_figures``: chosen frames of a scene to files; ``log_figures`` for evaluation runs.
- ``cli``: ``motp-viz`` (from files or from an MLflow run's artifacts).
"""
