"""The synthetic driving world: a simulated town written as a genuine nuScenes-format dataroot.

town (road grid) -> paths (routes) -> traffic (IDM) + scene (spawning, keyframes) -> sensing
(occlusion, point counts) -> writer (the 13 tables, splits, prediction set) + detections (detector
profiles); ``synth`` ties them together, ``cli`` is ``motp-data synth``, ``realism`` measures the result.
"""
