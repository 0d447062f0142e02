# canyond replay with the WLS rung only (see canyond-replay.yaml).
# Run from the source tree; the comparison row for tools/run-default.sh.
estimator:
  mode: wls                 # the WLS rung alone (the comparison row)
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
    target: file:/tmp/canyond-replay-wls.nmea
  json:
    enabled: true
    path: out/canyond-replay-wls.jsonl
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
