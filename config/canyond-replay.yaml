# canyond for HIL/CI replays (`canyond --config config/canyond-replay.yaml --replay DIR --fast`),
# run from the source tree: DDS on loopback only, no CAN, JSON lines to out/.
# With lidar.pcap and imu.xbus in DIR the ladder is CR-WLS (seed A, LiDAR NLOS aiding) -> WLS ->
# hold; with rover.obs + nav only it is WLS -> hold.
estimator:
  mode: auto
  latency_ms: 200
  output_rate_hz: 0         # one output per GNSS epoch (the .pos comparison); 50 on the vehicle
  systems: GRECJ
  elevation_mask_deg: 10
  seeda_config: ""          # seed-A YAML (lidar, nlos, weighting, extrinsic); "" = built-in
outputs:
  dds:
    enabled: true
    domain_id: 0
    config_path: config/cyclonedds-loopback.xml
    satellite_status: true
    wait_for_readers_s: 10  # `canyon listen` started first sees the first samples
  can:
    enabled: false          # no CAN on the bench machine (an absent bus is a start-up error);
    #                         sink: candump + candump_path: out/can.log writes the frames as a log
  nmea:                     # GGA/RMC/GST for gpsd: e.g. target tcp:127.0.0.1:10110
    enabled: false
    target: file:/tmp/canyond-replay.nmea
  json:
    enabled: true
    path: out/canyond-replay.jsonl
    wall_times: false       # with health off: byte-identical between two --fast runs
    health: false           # (health snapshots carry queue depths, timing-dependent)
logging:
  level: info
threads:                    # replays run unprivileged: default scheduler, any CPU
  estimator:
    policy: other
  lidar:                    # LiDAR worker (seed-A odometry off the estimator thread)
    policy: other
    cpu: -1
