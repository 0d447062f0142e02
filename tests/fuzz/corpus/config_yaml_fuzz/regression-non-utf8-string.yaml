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
    user: canyo»»»»»»»»»»»»»»»»»»»»»»»»»»»»»»»»»»»»»»»»»»»»»»»»»»»n
    password_file: /etc/canyon/ntrip.password
  velodyne:
    enabled: true
    kind: udp               # udp | pcap
    model: vlp16            # vlp16 | hdl32e
    bind_address: 0.0.0.0
    data_port: 2368
    position_port: 8308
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
  mode: auto                # auto (CR-WLS -> WLS -> hold ladder) | cr_wls | wls
  latency_ms: 200           # L: a GNSS epoch at t is processed%YAML:1.0
---

model_type: PINHOLE
camera_name: c at t + L
  ubx_delay_ms: 60
  rtcm3_delay_mames:r