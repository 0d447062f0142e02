# canyon1: the seed's first urban canyon (street 22 m wide, buildings 35 m), in Hong Kong TST.
# US 12,123,961 B2 embodiment 2 evaluates CR-WLS in two canyons; this is the wider one.
name: canyon1
# Ground under the UrbanNav-HK-Data20190428 TST drive (WGS84; h = ellipsoidal height of the road).
origin: {lat_deg: 22.30115, lon_deg: 114.17900, h_m: 4.7}
# The UrbanNav 2019 TST data were taken 2019-04-28 12:44-13:06 GPST; its HKSC broadcast
# GPS (.19n) and BeiDou (.19b) files are GPL and not bundled: from a fresh clone run
#   canyon sim --preset canyon1 --out DIR --nav tests/data/nagoya_static/base.nav \
#              --start 2024-06-24T08:10:00
# (the MIT multi-GNSS file bundled in tests/data; GPS and BeiDou both valid 08:00-09:00).
start_gpst: "2019-04-28T12:45:00"
duration_s: 330
interval_s: 1.0
nav:
  - "${CANYON_SHARED_DATA}/urbannav_hk_20190428_tst/hksc1180.19n"
  - "${CANYON_SHARED_DATA}/urbannav_hk_20190428_tst/hksc1180.19b"
systems: [gps, beidou]
seed: 1

# Street A runs east along y = 0 (22 m between facades), street B north along x = 500;
# rows of 20 m deep blocks line both, 10 m side streets between blocks, heights
# 31-39 m (mean 35.0 m). Footprints in the scene ENU frame (m).
buildings:
  # street A north side
  - {footprint_m: [[-150, 11], [-98, 11], [-98, 31], [-150, 31]], height_m: 35, reflectivity: 0.5}
  - {footprint_m: [[-88, 11], [-24, 11], [-24, 31], [-88, 31]], height_m: 33, reflectivity: 0.5}
  - {footprint_m: [[-14, 11], [27, 11], [27, 31], [-14, 31]], height_m: 37, reflectivity: 0.5}
  - {footprint_m: [[37, 11], [95, 11], [95, 31], [37, 31]], height_m: 35, reflectivity: 0.5}
  - {footprint_m: [[105, 11], [175, 11], [175, 31], [105, 31]], height_m: 31, reflectivity: 0.5}
  - {footprint_m: [[185, 11], [232, 11], [232, 31], [185, 31]], height_m: 39, reflectivity: 0.5}
  - {footprint_m: [[242, 11], [297, 11], [297, 31], [242, 31]], height_m: 36, reflectivity: 0.5}
  - {footprint_m: [[307, 11], [369, 11], [369, 31], [307, 31]], height_m: 34, reflectivity: 0.5}
  - {footprint_m: [[379, 11], [423, 11], [423, 31], [379, 31]], height_m: 35, reflectivity: 0.5}
  - {footprint_m: [[433, 11], [489, 11], [489, 31], [433, 31]], height_m: 35, reflectivity: 0.5}
  # street A south side
  - {footprint_m: [[-150, -31], [-92, -31], [-92, -11], [-150, -11]], height_m: 33, reflectivity: 0.5}
  - {footprint_m: [[-82, -31], [-12, -31], [-12, -11], [-82, -11]], height_m: 37, reflectivity: 0.5}
  - {footprint_m: [[-2, -31], [45, -31], [45, -11], [-2, -11]], height_m: 35, reflectivity: 0.5}
  - {footprint_m: [[55, -31], [110, -31], [110, -11], [55, -11]], height_m: 31, reflectivity: 0.5}
  - {footprint_m: [[120, -31], [182, -31], [182, -11], [120, -11]], height_m: 39, reflectivity: 0.5}
  - {footprint_m: [[192, -31], [236, -31], [236, -11], [192, -11]], height_m: 36, reflectivity: 0.5}
  - {footprint_m: [[246, -31], [312, -31], [312, -11], [246, -11]], height_m: 34, reflectivity: 0.5}
  - {footprint_m: [[322, -31], [374, -31], [374, -11], [322, -11]], height_m: 35, reflectivity: 0.5}
  - {footprint_m: [[384, -31], [448, -31], [448, -11], [384, -11]], height_m: 35, reflectivity: 0.5}
  - {footprint_m: [[458, -31], [499, -31], [499, -11], [458, -11]], height_m: 33, reflectivity: 0.5}
  - {footprint_m: [[509, -31], [531, -31], [531, -11], [509, -11]], height_m: 37, reflectivity: 0.5}
  # street B west side
  - {footprint_m: [[469, 41], [489, 41], [489, 101], [469, 101]], height_m: 35, reflectivity: 0.5}
  - {footprint_m: [[469, 111], [489, 111], [489, 156], [469, 156]], height_m: 31, reflectivity: 0.5}
  - {footprint_m: [[469, 166], [489, 166], [489, 234], [469, 234]], height_m: 39, reflectivity: 0.5}
  - {footprint_m: [[469, 244], [489, 244], [489, 294], [469, 294]], height_m: 36, reflectivity: 0.5}
  - {footprint_m: [[469, 304], [489, 304], [489, 361], [469, 361]], height_m: 34, reflectivity: 0.5}
  - {footprint_m: [[469, 371], [489, 371], [489, 413], [469, 413]], height_m: 35, reflectivity: 0.5}
  - {footprint_m: [[469, 423], [489, 423], [489, 486], [469, 486]], height_m: 35, reflectivity: 0.5}
  - {footprint_m: [[469, 496], [489, 496], [489, 520], [469, 520]], height_m: 33, reflectivity: 0.5}
  # street B east side
  - {footprint_m: [[511, -11], [531, -11], [531, 57], [511, 57]], height_m: 37, reflectivity: 0.5}
  - {footprint_m: [[511, 67], [531, 67], [531, 117], [511, 117]], height_m: 35, reflectivity: 0.5}
  - {footprint_m: [[511, 127], [531, 127], [531, 184], [511, 184]], height_m: 31, reflectivity: 0.5}
  - {footprint_m: [[511, 194], [531, 194], [531, 236], [511, 236]], height_m: 39, reflectivity: 0.5}
  - {footprint_m: [[511, 246], [531, 246], [531, 309], [511, 309]], height_m: 36, reflectivity: 0.5}
  - {footprint_m: [[511, 319], [531, 319], [531, 379], [511, 379]], height_m: 34, reflectivity: 0.5}
  - {footprint_m: [[511, 389], [531, 389], [531, 434], [511, 434]], height_m: 35, reflectivity: 0.5}
  - {footprint_m: [[511, 444], [531, 444], [531, 512], [511, 512]], height_m: 35, reflectivity: 0.5}

# Street trees: GNSS loss through the crown diameter (dB), LiDAR return probability.
trees:
  - {xy_m: [20, 9.5], trunk_radius_m: 0.15, crown: sphere, crown_radius_m: 2.5, crown_center_m: 6.5,
     attenuation_db: 8, lidar_hit_probability: 0.6}
  - {xy_m: [60, 9.5], trunk_radius_m: 0.15, crown: sphere, crown_radius_m: 2.5, crown_center_m: 6.5,
     attenuation_db: 8, lidar_hit_probability: 0.6}
  - {xy_m: [100, 9.5], trunk_radius_m: 0.15, crown: sphere, crown_radius_m: 2.5, crown_center_m: 6.5,
     attenuation_db: 8, lidar_hit_probability: 0.6}
  - {xy_m: [140, 9.5], trunk_radius_m: 0.15, crown: sphere, crown_radius_m: 2.5, crown_center_m: 6.5,
     attenuation_db: 8, lidar_hit_probability: 0.6}
  - {xy_m: [230, 9.5], trunk_radius_m: 0.15, crown: sphere, crown_radius_m: 2.5, crown_center_m: 6.5,
     attenuation_db: 8, lidar_hit_probability: 0.6}
  - {xy_m: [270, 9.5], trunk_radius_m: 0.15, crown: sphere, crown_radius_m: 2.5, crown_center_m: 6.5,
     attenuation_db: 8, lidar_hit_probability: 0.6}
  - {xy_m: [310, 9.5], trunk_radius_m: 0.15, crown: sphere, crown_radius_m: 2.5, crown_center_m: 6.5,
     attenuation_db: 8, lidar_hit_probability: 0.6}
  - {xy_m: [350, 9.5], trunk_radius_m: 0.15, crown: sphere, crown_radius_m: 2.5, crown_center_m: 6.5,
     attenuation_db: 8, lidar_hit_probability: 0.6}

# Double-decker buses (11 x 2.5 x 4.4 m); lanes start and end off the scene (buses wrap round).
bus_lanes:
  # westbound, both lanes of the south half
  - {from_m: [800, -2], to_m: [-300, -2], speed_m_s: 6, count: 3, spacing_m: 260, offset_m: 0,
     length_m: 11, width_m: 2.5, height_m: 4.4}
  # westbound kerb lane
  - {from_m: [800, -6], to_m: [-300, -6], speed_m_s: 4.5, count: 2, spacing_m: 400, offset_m: 150,
     length_m: 11, width_m: 2.5, height_m: 4.4}
  # eastbound kerb lane beside the ego lane
  - {from_m: [-300, 6], to_m: [800, 6], speed_m_s: 3, count: 2, spacing_m: 500, offset_m: 220,
     length_m: 11, width_m: 2.5, height_m: 4.4}
  # street B southbound (east half); wraps just before the junction
  - {from_m: [504, 800], to_m: [504, 0], speed_m_s: 5, count: 2, spacing_m: 380, offset_m: 90,
     length_m: 11, width_m: 2.5, height_m: 4.4}

# Drive on the left (Hong Kong): east on A, traffic-light stop, left turn into B, a second stop.
trajectory:
  antenna_height_m: 1.9
  turn_radius_m: 8
  max_accel_m_s2: 1.0
  max_lateral_accel_m_s2: 1.5
  waypoints:
    - {xy_m: [0, 2], speed_m_s: 3.5}
    - {xy_m: [170, 2], speed_m_s: 3.5, stop_s: 40}
    - {xy_m: [498, 2], speed_m_s: 3.5}
    - {xy_m: [498, 200], speed_m_s: 3.5, stop_s: 25}
    - {xy_m: [498, 360], speed_m_s: 3.5}

# Mass-market receiver (see tools/sim/scenario.h for every key, unit and range).
receiver:
  cn0_zenith_dbhz: 48
  cn0_horizon_dbhz: 32
  cn0_noise_db: 1.0
  acquisition_threshold_dbhz: 27
  tracking_threshold_dbhz: 22
  elevation_mask_deg: 0
  reflection_loss_db: 7
  max_reflection_distance_m: 150
  bus_reflections: true
  two_bounce_distance_m: 40
  dll_bandwidth_hz: 1.0
  correlator_spacing_chips: 0.5
  integration_time_s: 0.02
  pll_bandwidth_hz: 10
  doppler_noise_hz: 0.05
  clock_bias_s: 1.0e-4
  clock_drift_s_s: 5.0e-9
  clock_bias_rw_s: 3.0e-10
  clock_drift_rw_s_s: 2.0e-11

# Truth = broadcast model x (1 + error): what Klobuchar/Saastamoinen leave to the solver.
atmosphere: {iono_model_error: 0.2, tropo_model_error: 0.05}

# Open-sky reference receiver about 7 km north-west (RTK base).
base: {lat_deg: 22.35615, lon_deg: 114.14600, h_m: 30.0}

# Sensor extrinsics (sensor -> body; body = antenna phase centre, x forward, y left, z up), copied
# from UrbanNav-HK-Data20190428 extrinsic.yaml (body_T_LiDAR; the IMU is the body there).
mount:
  lidar_to_body:
    matrix: [2.67949e-08, -1, 0, 0,
             1, 2.67949e-08, 0, 0,
             0, 0, 1, -0.28,
             0, 0, 0, 1]
  imu_to_body: {translation_m: [0, 0, 0], rpy_deg: [0, 0, 0]}

lidar: {range_noise_m: 0.02, max_range_m: 100, rpm: 600}
imu: {rate_hz: 100, gyro_noise_rad_s: 1.0e-3, accel_noise_m_s2: 0.02, gyro_bias_rad_s: 2.0e-4,
      accel_bias_m_s2: 0.02, roll_pitch_sigma_rad: 0.0035, heading_drift_rad_per_s: 2.0e-4}

# Forward camera (UrbanNav calibration, looking ahead, 10 Hz): KLT-like feature tracks and the
# landmark truth in camera/ (tools/sim/forward_camera_sim.h); +1-1.5 % CPU of the run;
# --no-forward-camera skips it.
camera: {enabled: true}
