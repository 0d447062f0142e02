# seedb1: shaped after seed B's urban canyon 1 (US vision-aided GNSS-RTK patent, "a typical urban
# canyon in Hong Kong": static buildings, trees, double-decker buses; its Table 3: 12.64 GPS/BeiDou
# signals per epoch, 10.59 left after the sky camera's NLOS exclusion) with the calibrated u-blox
# M8T receiver of config/receivers/m8t.yaml. The street was tuned (not the receiver) until the
# simulated counts over the whole drive came within 20 % of those two (README "seed-B-like street").
name: seedb1
# Ground under the UrbanNav-HK-Data20190428 TST drive (WGS84; h = ellipsoidal height of the road).
origin: {lat_deg: 22.30115, lon_deg: 114.17900, h_m: 4.7}
# The UrbanNav 2019 TST data were taken 2019-04-28 12:44-13:06 GPST; its HKSC broadcast
# GPS (.19n) and BeiDou (.19b) files are GPL and not bundled: from a fresh clone run
#   canyon sim --preset seedb1 --out DIR --nav tests/data/nagoya_static/base.nav \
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

# A 30 m wide main road, one side high-rise and one side low-rise: street A runs east along y = 0,
# towers of 60-80 m (mean 70 m) on its south side, two- and three-storey shop-houses of 8.5-11.5 m
# (mean 10 m) on its north side; at x = 500 the drive turns left into street B (north), towers on
# its east side, shop-houses on its west side. 20 m deep blocks, 10 m side streets between them.
# Why one low side: with the m8t's 4 dB reflection loss every blocked satellite that has a facade
# to reflect from is tracked, so streets walled on both sides (9 variants, 20-36 m high, 10-40 m
# gaps) tracked 17.9-20.0 signals per epoch against the seed's 12.6; a low opposite side leaves the
# blocked satellites without a specular path. Footprints in the scene ENU frame (m).
buildings:
  # street A north side
  - {footprint_m: [[-150, 15], [-98, 15], [-98, 35], [-150, 35]], height_m: 10, reflectivity: 0.5}
  - {footprint_m: [[-88, 15], [-24, 15], [-24, 35], [-88, 35]], height_m: 8.5, reflectivity: 0.5}
  - {footprint_m: [[-14, 15], [27, 15], [27, 35], [-14, 35]], height_m: 11.5, reflectivity: 0.5}
  - {footprint_m: [[37, 15], [95, 15], [95, 35], [37, 35]], height_m: 9.5, reflectivity: 0.5}
  - {footprint_m: [[105, 15], [175, 15], [175, 35], [105, 35]], height_m: 11, reflectivity: 0.5}
  - {footprint_m: [[185, 15], [232, 15], [232, 35], [185, 35]], height_m: 9, reflectivity: 0.5}
  - {footprint_m: [[242, 15], [297, 15], [297, 35], [242, 35]], height_m: 10.5, reflectivity: 0.5}
  - {footprint_m: [[307, 15], [369, 15], [369, 35], [307, 35]], height_m: 10, reflectivity: 0.5}
  - {footprint_m: [[379, 15], [423, 15], [423, 35], [379, 35]], height_m: 8.5, reflectivity: 0.5}
  - {footprint_m: [[433, 15], [485, 15], [485, 35], [433, 35]], height_m: 11.5, reflectivity: 0.5}
  # street A south side
  - {footprint_m: [[-150, -35], [-92, -35], [-92, -15], [-150, -15]], height_m: 66.5, reflectivity: 0.5}
  - {footprint_m: [[-82, -35], [-12, -35], [-12, -15], [-82, -15]], height_m: 77, reflectivity: 0.5}
  - {footprint_m: [[-2, -35], [45, -35], [45, -15], [-2, -15]], height_m: 63, reflectivity: 0.5}
  - {footprint_m: [[55, -35], [110, -35], [110, -15], [55, -15]], height_m: 73.5, reflectivity: 0.5}
  - {footprint_m: [[120, -35], [182, -35], [182, -15], [120, -15]], height_m: 70, reflectivity: 0.5}
  - {footprint_m: [[192, -35], [236, -35], [236, -15], [192, -15]], height_m: 59.5, reflectivity: 0.5}
  - {footprint_m: [[246, -35], [302, -35], [302, -15], [246, -15]], height_m: 80.5, reflectivity: 0.5}
  - {footprint_m: [[312, -35], [378, -35], [378, -15], [312, -15]], height_m: 66.5, reflectivity: 0.5}
  - {footprint_m: [[388, -35], [438, -35], [438, -15], [388, -15]], height_m: 77, reflectivity: 0.5}
  - {footprint_m: [[448, -35], [500, -35], [500, -15], [448, -15]], height_m: 63, reflectivity: 0.5}
  - {footprint_m: [[510, -35], [535, -35], [535, -15], [510, -15]], height_m: 73.5, reflectivity: 0.5}
  # street B west side
  - {footprint_m: [[465, 45], [485, 45], [485, 92], [465, 92]], height_m: 9, reflectivity: 0.5}
  - {footprint_m: [[465, 102], [485, 102], [485, 157], [465, 157]], height_m: 10.5, reflectivity: 0.5}
  - {footprint_m: [[465, 167], [485, 167], [485, 229], [465, 229]], height_m: 10, reflectivity: 0.5}
  - {footprint_m: [[465, 239], [485, 239], [485, 283], [465, 283]], height_m: 8.5, reflectivity: 0.5}
  - {footprint_m: [[465, 293], [485, 293], [485, 349], [465, 349]], height_m: 11.5, reflectivity: 0.5}
  - {footprint_m: [[465, 359], [485, 359], [485, 425], [465, 425]], height_m: 9.5, reflectivity: 0.5}
  - {footprint_m: [[465, 435], [485, 435], [485, 485], [465, 485]], height_m: 11, reflectivity: 0.5}
  - {footprint_m: [[465, 495], [485, 495], [485, 520], [465, 520]], height_m: 9, reflectivity: 0.5}
  # street B east side
  - {footprint_m: [[515, -15], [535, -15], [535, 29], [515, 29]], height_m: 59.5, reflectivity: 0.5}
  - {footprint_m: [[515, 39], [535, 39], [535, 95], [515, 95]], height_m: 80.5, reflectivity: 0.5}
  - {footprint_m: [[515, 105], [535, 105], [535, 171], [515, 171]], height_m: 66.5, reflectivity: 0.5}
  - {footprint_m: [[515, 181], [535, 181], [535, 231], [515, 231]], height_m: 77, reflectivity: 0.5}
  - {footprint_m: [[515, 241], [535, 241], [535, 293], [515, 293]], height_m: 63, reflectivity: 0.5}
  - {footprint_m: [[515, 303], [535, 303], [535, 367], [515, 367]], height_m: 73.5, reflectivity: 0.5}
  - {footprint_m: [[515, 377], [535, 377], [535, 418], [515, 418]], height_m: 70, reflectivity: 0.5}
  - {footprint_m: [[515, 428], [535, 428], [535, 486], [515, 486]], height_m: 59.5, reflectivity: 0.5}
  - {footprint_m: [[515, 496], [535, 496], [535, 520], [515, 520]], height_m: 80.5, reflectivity: 0.5}

# Street trees along the shop-house kerbs: GNSS loss through the crown diameter (dB), LiDAR return probability.
trees:
  - {xy_m: [20, 13.5], trunk_radius_m: 0.15, crown: sphere, crown_radius_m: 3, crown_center_m: 6.5,
     attenuation_db: 8, lidar_hit_probability: 0.6}
  - {xy_m: [60, 13.5], trunk_radius_m: 0.15, crown: sphere, crown_radius_m: 3, crown_center_m: 6.5,
     attenuation_db: 8, lidar_hit_probability: 0.6}
  - {xy_m: [100, 13.5], trunk_radius_m: 0.15, crown: sphere, crown_radius_m: 3, crown_center_m: 6.5,
     attenuation_db: 8, lidar_hit_probability: 0.6}
  - {xy_m: [140, 13.5], trunk_radius_m: 0.15, crown: sphere, crown_radius_m: 3, crown_center_m: 6.5,
     attenuation_db: 8, lidar_hit_probability: 0.6}
  - {xy_m: [230, 13.5], trunk_radius_m: 0.15, crown: sphere, crown_radius_m: 3, crown_center_m: 6.5,
     attenuation_db: 8, lidar_hit_probability: 0.6}
  - {xy_m: [270, 13.5], trunk_radius_m: 0.15, crown: sphere, crown_radius_m: 3, crown_center_m: 6.5,
     attenuation_db: 8, lidar_hit_probability: 0.6}
  - {xy_m: [310, 13.5], trunk_radius_m: 0.15, crown: sphere, crown_radius_m: 3, crown_center_m: 6.5,
     attenuation_db: 8, lidar_hit_probability: 0.6}
  - {xy_m: [350, 13.5], trunk_radius_m: 0.15, crown: sphere, crown_radius_m: 3, crown_center_m: 6.5,
     attenuation_db: 8, lidar_hit_probability: 0.6}
  - {xy_m: [420, 13.5], trunk_radius_m: 0.15, crown: sphere, crown_radius_m: 3, crown_center_m: 6.5,
     attenuation_db: 8, lidar_hit_probability: 0.6}
  - {xy_m: [486.5, 60], trunk_radius_m: 0.15, crown: sphere, crown_radius_m: 3, crown_center_m: 6.5,
     attenuation_db: 8, lidar_hit_probability: 0.6}
  - {xy_m: [486.5, 120], trunk_radius_m: 0.15, crown: sphere, crown_radius_m: 3, crown_center_m: 6.5,
     attenuation_db: 8, lidar_hit_probability: 0.6}
  - {xy_m: [486.5, 250], trunk_radius_m: 0.15, crown: sphere, crown_radius_m: 3, crown_center_m: 6.5,
     attenuation_db: 8, lidar_hit_probability: 0.6}
  - {xy_m: [486.5, 300], trunk_radius_m: 0.15, crown: sphere, crown_radius_m: 3, crown_center_m: 6.5,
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

# The calibrated u-blox M8T-class receiver: the keys of config/receivers/m8t.yaml (issue 19 item 3),
# then the presets' values of the keys m8t leaves alone (a scenario cannot name a receiver model,
# so they are copied; a test checks that --receiver m8t changes no byte of this preset's output).
receiver:
  cn0_zenith_dbhz: 40
  cn0_horizon_dbhz: 22
  tracking_threshold_dbhz: 14
  acquisition_threshold_dbhz: 21
  reflection_loss_db: 4
  diffraction_loss_db: 10
  cn0_fade_sigma_db: 3
  cn0_fade_tau_s: 600
  scatter_loss_db: 22
  scatter_excess_mean_m: 80
  scatter_excess_min_m: 15
  blocker_rate_hz: 0
  blocker_max_elevation_deg: 60
  blocker_duration_s: 10
  blocker_loss_db: 25
  cn0_noise_db: 1
  diffuse_scattering: true
  elevation_mask_deg: 0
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

# Seed B's sky-pointing fisheye (185 deg), true masks beside the renders; --no-fisheye skips it.
fisheye: {enabled: true, rate_hz: 2}

# Forward camera (UrbanNav calibration, looking ahead, 10 Hz): KLT-like feature tracks and the
# landmark truth in camera/ (tools/sim/forward_camera_sim.h); +1-1.5 % CPU of the run;
# --no-forward-camera skips it.
camera: {enabled: true}
