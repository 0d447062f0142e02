outputs:
  can:
    rate_hz: 0x10
    extended_ids: true
    status_id: 0x18FF0001
sources:
  cameras:
    - name: a
      kind: file
      path: /x
threads:
  estimator: {policy: fifo, priority: 99, cpu: 3}
