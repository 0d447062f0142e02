# example: a small, fully commented scenario showing every section of the simulator's scenario
# file (tools/sim/scenario.h documents every key, its unit, range and default). Unknown keys are
# rejected and out-of-range values are reported as "key: value outside [min, max] unit".
#
# Runs from a fresh clone: the nav file is the MIT-licensed multi-GNSS broadcast file bundled in
# tests/data (relative paths are relative to this file), and start_gpst lies inside its
# GPS + BeiDou validity (2024-06-24 08:00-09:00 GPST):
#   canyon sim --scenario config/scenarios/example.yaml --out /tmp/example
name: example

# Scene origin (x east, y north, z up, metres; ground z = 0 at this point). WGS84 degrees and
# ellipsoidal height of the ground.
origin: {lat_deg: 35.13470, lon_deg: 136.97758, h_m: 103.0}

start_gpst: "2024-06-24T08:10:00"   # GPST
duration_s: 120                     # GNSS epochs at 0, interval_s, ..., duration_s
interval_s: 1.0
nav: ["../../tests/data/nagoya_static/base.nav"]   # or "${CANYON_SHARED_DATA}/..." (--shared-data)
systems: [gps, beidou]              # gps, beidou, galileo, qzss
seed: 42                            # same scenario + seed => byte-identical output files

# Extruded polygons: footprint vertices (any orientation, simple polygon), height, LiDAR
# reflectivity. Facades reflect GNSS signals (image method), roofs and facades block them.
buildings:
  - {footprint_m: [[-40, 9], [40, 9], [40, 29], [-40, 29]], height_m: 30, reflectivity: 0.5}
  - {footprint_m: [[50, 9], [120, 9], [120, 29], [50, 29]], height_m: 24, reflectivity: 0.4}
  - {footprint_m: [[-40, -29], [120, -29], [120, -9], [-40, -9]], height_m: 40, reflectivity: 0.5}
  # An L-shaped block (non-convex footprints are fine).
  - {footprint_m: [[130, 9], [170, 9], [170, 60], [150, 60], [150, 29], [130, 29]], height_m: 28}

# Trees: trunk cylinder + crown (sphere at crown_center_m, or cylinder crown_bottom_m..top_m).
# attenuation_db = GNSS loss through the crown's full diameter (scaled by the chord length);
# lidar_hit_probability = chance a LiDAR ray through the full diameter returns from the crown.
trees:
  - {xy_m: [10, 7.5], trunk_radius_m: 0.15, crown: sphere, crown_radius_m: 2.5, crown_center_m: 6,
     attenuation_db: 8, lidar_hit_probability: 0.6}
  - {xy_m: [60, -7.5], crown: cylinder, crown_radius_m: 2, crown_bottom_m: 3, crown_top_m: 9,
     attenuation_db: 6, lidar_hit_probability: 0.5}

# Buses: boxes moving from from_m to to_m at speed_m_s, wrapping round to from_m (let lanes start
# and end off the scene); count buses spacing_m apart, the first at offset_m at t = 0.
bus_lanes:
  - {from_m: [300, -3], to_m: [-200, -3], speed_m_s: 6, count: 2, spacing_m: 200, offset_m: 50,
     length_m: 11, width_m: 2.5, height_m: 4.4}

# Waypoints with the speed of the leg each one starts and optional standstill (stop_s); corners
# are circular fillets of turn_radius_m, speeds limited by max_lateral_accel_m_s2 in turns.
trajectory:
  antenna_height_m: 1.9
  turn_radius_m: 6
  max_accel_m_s2: 1.0
  max_lateral_accel_m_s2: 1.5
  waypoints:
    - {xy_m: [-20, 3], speed_m_s: 5}
    - {xy_m: [60, 3], speed_m_s: 5, stop_s: 15}
    - {xy_m: [140, 3], speed_m_s: 4}
    - {xy_m: [140, -5], speed_m_s: 3}

# Receiver model (all optional; these are the defaults).
receiver:
  cn0_zenith_dbhz: 48          # C/N0 = horizon + (zenith - horizon) sqrt(sin el), direct signal
  cn0_horizon_dbhz: 32
  cn0_noise_db: 1.0            # white noise on the reported C/N0
  acquisition_threshold_dbhz: 27  # a lost signal is reacquired above this
  tracking_threshold_dbhz: 22     # and kept down to this
  elevation_mask_deg: 0
  reflection_loss_db: 7        # per specular bounce
  max_reflection_distance_m: 150
  bus_reflections: true        # bus sides reflect too
  two_bounce_distance_m: 40    # facade-facade-antenna paths for blocked signals (0 = off)
  edge_diffraction: true       # knife-edge diffraction over the blocking facade's roof edge
  dll_bandwidth_hz: 1.0        # code noise: Kaplan & Hegarty DLL thermal noise
  correlator_spacing_chips: 0.5  # and the early-minus-late multipath error envelope
  integration_time_s: 0.02
  pll_bandwidth_hz: 10         # carrier-phase thermal noise
  doppler_noise_hz: 0.05       # at 45 dB-Hz
  clock_bias_s: 1.0e-4         # receiver clock: initial bias and drift, random walks per sqrt(s)
  clock_drift_s_s: 5.0e-9
  clock_bias_rw_s: 3.0e-10
  clock_drift_rw_s_s: 2.0e-11

# The true ionosphere/troposphere are the broadcast models times (1 + error).
atmosphere: {iono_model_error: 0.2, tropo_model_error: 0.05}

# Open-sky base station (no scene around it), written as base.obs.
base: {lat_deg: 35.19770, lon_deg: 136.97758, h_m: 120.0}

# Sensor -> body extrinsics (body: x forward, y left, z up, origin = GNSS antenna): a 4x4
# row-major matrix (as UrbanNav's extrinsic.yaml) or translation + roll/pitch/yaw (deg, ZYX).
mount:
  lidar_to_body: {translation_m: [0, 0, 0.3], rpy_deg: [0, 0, 90]}
  imu_to_body: {matrix: [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, -0.2, 0, 0, 0, 1]}

lidar: {range_noise_m: 0.02, max_range_m: 100, rpm: 600}   # calibration: HDL-32E file (optional)
imu: {rate_hz: 100, gyro_noise_rad_s: 1.0e-3, accel_noise_m_s2: 0.02, gyro_bias_rad_s: 2.0e-4,
      accel_bias_m_s2: 0.02, roll_pitch_sigma_rad: 0.0035, heading_drift_rad_per_s: 2.0e-4}
