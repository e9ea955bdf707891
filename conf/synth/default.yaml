# motp-data synth: the synthetic driving town written as a nuScenes-format dataroot.
# Every number here shapes the simulated world; `python -m streammotp.world.realism` measures the result
# against real nuScenes-mini (docs/realism.md). Units: metres, seconds, m/s, m/s^2, radians.
seed: 0
num_train_scenes: 32
num_tune_scenes: 8        # the last 8 train scenes form synth_tune (tracker tuning, model selection), not synth_train
                          # (at most half the train scenes): 24 synth_train + 8 synth_tune + 8 synth_val
num_val_scenes: 8
frames_per_scene: 40
detectors: [gt, centerpoint, megvii]
version: v1.0-trainval

keyframes:
  interval_s: 0.5         # nominal keyframe spacing (2 Hz)
  offgrid_prob: 0.15      # probability that a keyframe lands one lidar sweep early or late
  sweep_s: 0.05           # lidar sweep period (20 Hz)
  jitter_std_s: 0.004     # microsecond-level timestamp noise on top
sim:
  dt: 0.2                 # simulation step (keyframes are interpolated between steps)
  warmup_s: 8.0          # traffic settles before the first keyframe

town:
  block_min_m: 70.0
  block_max_m: 160.0
  lane_width_m: 3.5
  two_lane_prob: 0.55      # probability that a road has two lanes per direction (else one)
  sidewalk_width_m: 3.0
  building_setback_m: 2.0  # gap between sidewalk and building footprint
  signal_prob: 0.35        # probability that an intersection has traffic lights
  signal_green_s: [12.0, 25.0]
  signal_amber_s: 3.0
  spawn_margin_m: 90.0     # agents are spawned within this distance of the ego's route
  annotation_range_m: 65.0 # objects are annotated while within this xy distance of the ego
  global_offset_m: [300.0, 2500.0]  # town origin in the global frame (random per scene)

ego:
  v0: [9.0, 16.0]          # desired speed range
  stationary_prob: 0.05     # ego waits (parked at the curb) for the whole scene
  lidar_height_m: 1.84
  lidar_forward_m: 0.94

idm:
  time_headway_s: 1.1
  min_gap_m: 2.0
  accel_exponent: 4.0
  comfort_decel: 2.2
  max_decel: 8.0
  lateral_margin_m: 0.4    # lateral clearance that makes an object ahead a leader
  lookahead_m: 60.0

route:
  straight_prob: 0.6
  left_prob: 0.17          # the rest turn right
  lane_change_prob: 0.25   # per straight stretch of a two-lane road
  lane_change_len_m: 40.0
  right_turn_radius_m: [6.0, 10.0]
  left_turn_radius_m: [11.0, 17.0]
  bus_stop_prob: 0.4       # buses make a stop on their route
  bus_stop_s: [6.0, 15.0]

pedestrian:
  standing_prob: 0.25      # pedestrians who wait in place the whole scene
  speed_mean: 1.3
  speed_std: 0.25
  pause_rate_per_s: 0.05   # walkers stop now and then ...
  pause_s: [2.0, 8.0]      # ... for this long
  cross_prob: 0.5          # at an intersection: cross the road (else turn the corner)
  jaywalk_prob: 0.1        # per walker: one mid-block crossing
  speed_noise_std: 0.12
  heading_noise_std: 0.03  # standing pedestrians turn in place (rad per keyframe)
  walk_heading_std: 0.03   # walkers' body heading wanders around their path direction (rad)

annotation_noise:
  pos_std_m: 0.01          # moving objects only: static ones keep one box, as annotators do
  yaw_std_rad: 0.002
  pedestrian_yaw_std_rad: 0.01
  size_std_frac: 0.0       # annotators keep one size per instance

lidar:
  points_per_m2_at_10m: 130.0   # expected lidar points per visible m^2 at 10 m (falls as 1/d^2)
  radar_points_vehicle: 5.0     # expected radar points of a fully visible vehicle at 0 m (falls with range)
  radar_range_m: 70.0
  occluder_height_frac: 0.7     # an object occludes another only if at least this fraction of its height

prediction:
  classes: [car, truck, bus, trailer, motorcycle, bicycle]   # the prediction challenge selects vehicles
  past_s: 2.0
  future_s: 6.0

# Per tracking class: categories (weights), size mean/std [w, l, h], densities and kinematics.
# moving_per_km: moving agents per km of lane (vehicles) or sidewalk (pedestrians) around the ego route;
# parked_per_km: parked / static ones per km of curb.
classes:
  car:
    categories: {vehicle.car: 0.96, vehicle.emergency.police: 0.04}
    size_mean: [1.95, 4.62, 1.73]
    size_std: [0.12, 0.35, 0.15]
    moving_per_km: 30.0
    parked_per_km: 42.0
    v0: [11.0, 17.0]
    a_max: 2.0
  truck:
    categories: {vehicle.truck: 1.0}
    size_mean: [2.5, 6.9, 2.8]
    size_std: [0.25, 1.6, 0.4]
    moving_per_km: 3.0
    parked_per_km: 4.0
    v0: [7.0, 12.0]
    a_max: 1.0
  bus:
    categories: {vehicle.bus.rigid: 0.85, vehicle.bus.bendy: 0.15}
    size_mean: [2.95, 11.2, 3.45]
    size_std: [0.1, 1.2, 0.2]
    moving_per_km: 4.0
    parked_per_km: 0.6
    v0: [7.0, 11.0]
    a_max: 0.9
  trailer:
    categories: {vehicle.trailer: 1.0}
    size_mean: [2.9, 10.0, 3.6]
    size_std: [0.2, 2.0, 0.4]
    moving_per_km: 0.0      # moving trailers are towed by trucks (tow_prob)
    parked_per_km: 1.2
    tow_prob: 0.03           # probability that a moving truck tows a trailer
    v0: [0.0, 0.0]
    a_max: 0.0
  motorcycle:
    categories: {vehicle.motorcycle: 1.0}
    size_mean: [0.8, 2.1, 1.45]
    size_std: [0.1, 0.2, 0.1]
    moving_per_km: 2.0
    parked_per_km: 2.5
    v0: [9.0, 15.0]
    a_max: 2.5
  bicycle:
    categories: {vehicle.bicycle: 1.0}
    size_mean: [0.6, 1.7, 1.3]
    size_std: [0.06, 0.1, 0.1]
    moving_per_km: 0.8
    parked_per_km: 1.2
    v0: [3.5, 6.0]
    a_max: 1.0
  pedestrian:
    categories: {human.pedestrian.adult: 0.93, human.pedestrian.child: 0.03,
                 human.pedestrian.construction_worker: 0.03, human.pedestrian.police_officer: 0.01}
    size_mean: [0.67, 0.73, 1.75]
    size_std: [0.1, 0.12, 0.12]
    moving_per_km: 40.0
    parked_per_km: 0.0
    v0: [0.0, 0.0]
    a_max: 0.0

# Non-tracking objects: construction zones of cones / barriers (with a parked construction vehicle).
statics:
  zones_per_scene: 1.5      # expected zones beside the ego's route ...
  min_zones_per_scene: 1    # ... but at least this many
  cones_per_zone: [4, 10]
  barriers_per_zone: [2, 6]
  construction_vehicle_prob: 0.4
  cone_size: [0.41, 0.41, 1.07]
  barrier_size: [2.4, 0.5, 0.98]
  construction_size: [2.8, 6.5, 3.2]
