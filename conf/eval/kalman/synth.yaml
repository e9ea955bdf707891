# The Kalman baseline tuned on synth_tune (the 8 tuning scenes of the default synthetic dataroot, centerpoint
# detections): python -m streammotp.tracking.tune --preset legacy --dataroot data/synth --split synth_tune
# --detections data/synth/detections/centerpoint.json --grid '{"match_scale": [1.0, 1.5], "max_age": [4, 8, 12],
# "min_hits": [1, 2], "birth_score": [0.3, 0.5], "report_coasted": [false, true], "track_score_hits": [0.0, 3.0]}'
# (96 points). unknown_velocity_speed (tracks born without a velocity only, so the above is unchanged): the
# best of {6, 10, 15} m/s for cars (other classes in proportion) on synth_tune with every velocity of
# centerpoint.json set to 0. Results: docs/tracking.md.
defaults:
  - legacy
  - _self_
match_distance: {car: 3.0, truck: 3.75, bus: 4.5, trailer: 4.5, motorcycle: 3.0, bicycle: 2.25, pedestrian: 1.5}
max_age: 12
min_hits: 1
birth_score: 0.3
track_score_hits: 3.0
unknown_velocity_speed: {car: 6.0, truck: 5.0, bus: 5.0, trailer: 4.0, motorcycle: 6.0, bicycle: 3.0, pedestrian: 1.0}
