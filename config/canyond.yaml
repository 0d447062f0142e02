# canyond example configuration: install as /etc/canyon/canyond.yaml.
# `canyond --check-config /etc/canyon/canyond.yaml` validates it and prints every effective value
# with its unit and range. Unknown keys are errors. Numbers accept 0x hexadecimal (CAN ids).

sources:
  ubx:                      # u-blox F9P/X20 raw measurements (RXM-RAWX, RXM-SFRBX)
    enabled: true
    kind: serial            # serial | file
    device: /dev/ttyACM0
    baud: 460800
  rtcm3:                    # base-station corrections
    enabled: false
    kind: ntrip             # ntrip | serial
    host: caster.example.net
    port: 2101
    mountpoint: BASE0
    user: canyon
    password_file: /etc/canyon/ntrip.password   # mode 0600, owner canyon (--check-config: others may not read it)
  velodyne:
    enabled: true
    kind: udp               # udp | pcap
    model: vlp16            # vlp16 | hdl32e
    bind_address: 0.0.0.0
    data_port: 2368
    position_port: 8308
    max_clock_offset_s: 0.1 # no position packets: sensor vs receive clock bound, (0, 1800] s
  xsens:
    enabled: true
    kind: serial            # serial | file
    device: /dev/ttyUSB0
    baud: 921600
  cameras:
    - name: sky
      kind: v4l2            # v4l2 | file
      device: /dev/video0
      width_px: 1280
      height_px: 720
      rate_hz: 10

estimator:
  mode: auto                # auto (RTK -> CR-WLS -> WLS -> hold, with the sources there are) | rtk | cr_wls | wls
  latency_ms: 200           # L: a GNSS epoch at t is processed at t + L
  ubx_delay_ms: 60
  rtcm3_delay_ms: 1500
  velodyne_delay_ms: 110
  xsens_delay_ms: 5
  camera_delay_ms: 80
  output_rate_hz: 50
  hold_max_s: 10
  systems: GRECJ            # constellations for WLS / CR-WLS (letters of GRECJ)
  elevation_mask_deg: 10
  seeda_config: ""          # seed-A YAML (lidar, nlos, weighting, extrinsic); "" = built-in
  fusion: false             # IMU fusion rung on top of the GNSS rungs (needs sources.xsens)
  fusion_max_dead_reckoning_s: 30  # the fusion rung dead-reckons through GNSS loss this long
  lio: false                # seed A's LiDAR-inertial odometry under the CR-WLS rung (its position, fed back by the fixes)
  rtk_lio: false            # seed A embodiment 1 as the RTK rung: RTK-NE + LIO-map landmark satellites, fed back to the LIO (needs base, LiDAR, IMU; not with lio)
  rtk_ig: false             # seed B (no camera) as the top rung: RTK + IMU in the fusion window, solved on a worker thread (needs base, IMU; not with rtk_lio / lio)
  rtk_ig_max_age_s: 2.5     # rtk_ig: a window solution older than this is not published (the ladder steps down)
  lidar_timeout_s: 2        # no LiDAR scan for this long: CR-WLS steps aside for WLS
  # The sky camera in the CR-WLS rung: which sensor classifies the satellites. camera and fused
  # need the camera (sources.cameras entry "sky", or fisheye/images.csv in a replay folder).
  nlos_source: lidar        # lidar | camera | fused
  camera_segmenter: unet    # unet (OpenCV dnn, camera_model_path) | otsu (Otsu on the blue channel)
  camera_model_path: /usr/share/canyon/models/skyseg_unet.onnx
  camera_fisheye: ""        # camera model + mount (a scenario's fisheye keys); "" = replay folder's scenario.yaml
  camera_max_mask_age_s: 0.6  # [0, 10] s: older newest mask -> the epoch is LiDAR only (counted)
  camera_budget_ms: 100     # [1, 5000] ms: a frame that waited longer for the worker is dropped
  # RTK rung (when sources.rtcm3 is enabled; base.obs in a replay folder). mode: auto puts it on
  # top of the ladder, rtk requires it, cr_wls / wls leave it out.
  rtk_accept: dgnss         # lowest quality the rung publishes: dgnss | rtk_float | rtk_fixed
  rtk_max_base_age_s: 10    # older base data: the rung steps down ("base: no data 12.0 s")
  rtk_ratio_threshold: 3    # LAMBDA ratio test
  rtk_elevation_mask_deg: 15
  rtk_code_sigma_m: 1       # zenith code sigma of the RTK model (~1 mass-market, 0.3 geodetic)
  base_lat_deg: 0           # base antenna position; all three 0 = from RTCM 1005/1006 (or the
  base_lon_deg: 0           #   base RINEX header in a replay)
  base_height_m: 0

integrity:                  # protection levels of every output (core/integrity/protection_level.h)
  integrity_risk: 0.0001    # P(error > PL) per epoch, H + V
  horizontal_share: 0.5     # of the integrity risk and of the false-alert rate
  false_alert_rate: 0.001   # P_FA per epoch of the solution-separation tests
  max_unmonitored_share: 0.5  # unmonitored fault prior above this share of the risk: unavailable
  horizontal_alert_limit_m: 10  # HPL above it: alert
  vertical_alert_limit_m: 0     # 0 = vertical not monitored (VPL still published)
  p_los: 0.001              # fault priors per satellite and epoch, by line-of-sight class
  p_multipath: 0.01
  p_cnlos: 0.01             # corrected NLOS (wrong reflector)
  p_nlos: 0.05              # blocked, used de-weighted
  p_unknown: 0.001          # not classified (no aiding)
  risk_elevation_deg: 30    # below it the prior rises, risk_elevation_decades at the horizon
  risk_elevation_decades: 1
  risk_cn0_dbhz: 40         # below it the prior rises, risk_cn0_decades over risk_cn0_span_db
  risk_cn0_span_db: 15
  risk_cn0_decades: 1
  p_max: 0.2
  p_constellation: 0.00001
  pair_threshold: 0.001     # satellites at least this risky get pair hypotheses
  max_pair_satellites: 16
  fault_groups: 8           # too much left unmonitored by the pairs: every pair of 8 azimuth groups instead
  cnlos_sigma_m: 2          # CR-WLS correction uncertainty: max(this, fraction x delay)
  cnlos_sigma_fraction: 0.25
  float_correlation_s: 30   # RTK float: code-error correlation time; its published covariance x the
                            #   variance-of-the-mean factor over the filter's span (0 = off)
  overbound_table: default  # nominal errors fitted to data: default (the street table compiled in,
                            #   config/integrity/overbound_sim_canyon1_lidar_classes.csv), none
                            #   (the weights alone) or a CSV, e.g. config/integrity/overbound_urbannav_tst_2019.csv
  inflate_covariance: true  # publish at least the nominal model's covariance (WLS / CR-WLS and
                            #   the positions anchored to them)

outputs:
  dds:
    enabled: true
    domain_id: 0
    config_path: ""         # Cyclone DDS XML; empty = CYCLONEDDS_URI or Cyclone's defaults
    satellite_status: true
    health_rate_hz: 1
    wait_for_readers_s: 0   # replays: wait this long for a NavSolution subscriber first
  can:
    enabled: true
    sink: socket            # socket: SocketCAN on `bus` | candump: `candump -L` log lines to candump_path
    # candump_path: /var/log/canyon/can.log  # sink candump: "(sec.usec) <bus> ID#DATA" appended, same
    #                       # frames and cycle as the socket (canplayer/log2asc read it); stamped with
    #                       # the output's GNSS time as UTC in --replay --fast, CLOCK_REALTIME otherwise
    bus: can0               # interface (socket), or the bus name written in the log (candump)
    fd: false
    extended_ids: false
    rate_hz: 10
    position_id: 0x300      # ids as in /usr/share/canyon/canyon.dbc
    altitude_id: 0x301
    velocity_id: 0x302
    accuracy_id: 0x303
    status_id: 0x304
    integrity_id: 0x305
  nmea:                     # GGA/RMC/GST for gpsd and legacy consumers
    enabled: true
    target: tcp:127.0.0.1:10110   # serial:/dev/ttyS1 | tcp:<address>:<port> | pty:/run/canyon/nmea | file:/path
    baud: 9600
    # GGA altitude above mean sea level = ellipsoidal height - N, N (field 11) from this GTX
    # geoid grid (EGM96 15', Debian proj-data). Missing file: start-up error. "" = no geoid:
    # the ellipsoidal height is sent as the altitude with separation 0 (and a start-up warning).
    geoid_path: /usr/share/proj/egm96_15.gtx
  json:                     # every output as JSON lines; SIGHUP reopens (logrotate)
    enabled: false
    path: /var/log/canyon/canyond.jsonl
    wall_times: true
    health: true

logging:
  level: info               # trace | debug | info | warn | error | critical | off
  rate_limit_per_s: 1
  rate_limit_burst: 5

threads:                    # policy fifo: priority up to the rtprio limit (90 in canyond.service)
  lock_memory: true         # mlockall at start: no page fault on an epoch (LimitMEMLOCK=infinity)
  estimator:
    policy: fifo
    priority: 50
    cpu: 1
  ubx:
    policy: fifo
    priority: 40
  velodyne:
    policy: other
    cpu: 0
  lidar:                    # LiDAR worker: seed-A odometry, 30-80 ms per scan (30-80 % of a core)
    policy: other           # SCHED_FIFO here would starve SCHED_OTHER threads on its CPU
    cpu: 0                  # beside the sources, away from the estimator's CPU
