# A user-supplied detection-results JSON (nuScenes detection submission format).
name: json
path: ???
