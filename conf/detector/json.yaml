# A user-supplied detection-results JSON (nuScenes detection submission format): give it as
# `detector=json detector.path=FILE` (path has no default).
defaults: [schema, _self_]   # the keys, their types, meanings and defaults: streammotp/world/profile.py
name: json
profile: null    # a real detector's results: no noise model to apply
