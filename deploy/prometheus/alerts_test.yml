# promtool test rules alerts_test.yml — one case per alert, firing and not.
rule_files:
  - alerts.yml
evaluation_interval: 5s

tests:
  - name: a service down for 30 s fires, the twin down does not
    interval: 5s
    input_series:
      - series: 'up{job="visforce-motion", instance="127.0.0.1:9156"}'
        values: '1 1 0x10'
      - series: 'up{job="visforce-cellsim", instance="127.0.0.1:9159"}'
        values: '0x12'
    alert_rule_test:
      - eval_time: 20s
        alertname: VisforceServiceDown
        exp_alerts: []
      - eval_time: 45s
        alertname: VisforceServiceDown
        exp_alerts:
          - exp_labels: {severity: critical, job: visforce-motion, instance: "127.0.0.1:9156"}
            exp_annotations:
              summary: "visforce-motion is down (127.0.0.1:9156)"
              description: "Prometheus has not scraped visforce-motion for 30 s: the process is not running or its metrics port is not reachable."

  - name: RSI disconnected for 10 s
    interval: 5s
    input_series:
      - series: 'visforce_motion_rsi_connected{job="visforce-motion"}'
        values: '1 1 0 0 0 0'
    alert_rule_test:
      - eval_time: 10s
        alertname: RsiDisconnected
        exp_alerts: []
      - eval_time: 20s
        alertname: RsiDisconnected
        exp_alerts:
          - exp_labels: {severity: critical, job: visforce-motion}
            exp_annotations:
              summary: "RSI link to the KR C4 is down"
              description: "visforce-motion has had no RSI telegram for 10 s: the robot cannot be moved (RSI stopped on the controller, cable, or a restart is needed)."

  - name: late RSI replies and missed cycles rising
    interval: 10s
    input_series:
      # 1 late reply per 20 s (3 a minute: fine), then 3 per 10 s.
      - series: 'visforce_motion_rsi_late_replies_total{job="visforce-motion"}'
        values: '0 0 1 1 2 2 3 6 9 12 15 18 21'
      - series: 'visforce_motion_rsi_missed_cycles_total{job="visforce-motion"}'
        values: '0x6 0+2x6'
    alert_rule_test:
      - eval_time: 60s
        alertname: RsiLateRepliesRising
        exp_alerts: []
      - eval_time: 120s
        alertname: RsiLateRepliesRising
        exp_alerts:
          - exp_labels: {severity: warning, job: visforce-motion}
            exp_annotations:
              summary: "RSI replies later than the budget (18 in 1 min)"
              description: "visforce-motion answered more than 5 RSI telegrams in the last minute later than rsi.reply_budget_s; the KR C4 stops RSI after controller_max_late_packets in a row. Check CPU load and the RSI thread's SCHED_FIFO (GetState rsi.realtime)."
      - eval_time: 60s
        alertname: RsiMissedCyclesRising
        exp_alerts: []
      - eval_time: 120s
        alertname: RsiMissedCyclesRising
        exp_alerts:
          - exp_labels: {severity: warning, job: visforce-motion}
            exp_annotations:
              summary: "RSI cycles missed (10 in 1 min)"
              description: "Telegrams from the KR C4 went missing (IPOC gaps): network loss or a late controller."

  - name: the wrench goes stale
    interval: 5s
    input_series:
      # 1000 samples/s, then the stream stops.
      - series: 'visforce_sensor_samples_total{job="visforce-sensor"}'
        values: '0+5000x12 60000x12'
    alert_rule_test:
      - eval_time: 55s
        alertname: WrenchStale
        exp_alerts: []
      - eval_time: 120s
        alertname: WrenchStale
        exp_alerts:
          - exp_labels: {severity: critical, job: visforce-sensor}
            exp_annotations:
              summary: "F/T samples arrive at 0/s"
              description: "visforce-sensor receives fewer than 100 Net F/T samples per second (the box streams at its RDT rate, 1000/s and more): force control has no live wrench."

  - name: tracking stale, slow and losing frames
    interval: 5s
    input_series:
      - series: 'visforce_tracking_device_connected{job="visforce-tracking"}'
        values: '1x30 0x10'
      # 240 Hz for 1 min, then 60 Hz, with 10 frames lost per 5 s.
      - series: 'visforce_tracking_frames_total{job="visforce-tracking"}'
        values: '0+1200x12 14400+300x28'
      - series: 'visforce_tracking_frames_missing_total{job="visforce-tracking"}'
        values: '0x12 0+10x28'
    alert_rule_test:
      - eval_time: 60s
        alertname: TrackingFrameRateLow
        exp_alerts: []
      - eval_time: 150s
        alertname: TrackingFrameRateLow
        exp_alerts:
          - exp_labels: {severity: warning, job: visforce-tracking}
            exp_annotations:
              summary: "Tracker frame rate 60 Hz"
              description: "Motive streams fewer than 100 frames/s (the cell runs at 240 Hz): check the camera rate and the network."
      - eval_time: 150s
        alertname: TrackingStale
        exp_alerts: []
      - eval_time: 175s
        alertname: TrackingStale
        exp_alerts:
          - exp_labels: {severity: critical, job: visforce-tracking}
            exp_annotations:
              summary: "No tracker frames"
              description: "visforce-tracking has no NatNet frames from Motive: visual guidance and probing have no poses."
      - eval_time: 60s
        alertname: TrackingFramesMissing
        exp_alerts: []
      - eval_time: 150s
        alertname: TrackingFramesMissing
        exp_alerts:
          - exp_labels: {severity: warning, job: visforce-tracking}
            exp_annotations:
              summary: "120 tracker frames missing in 1 min"
              description: "More than 0.1 s of NatNet frames per minute were lost (frame-number gaps)."

  # One job fails at 60 s: the alert fires at once and clears 10 min later.
  - name: job failed
    interval: 15s
    input_series:
      - series: 'visforce_coordinator_jobs_total{job="visforce-coordinator", result="failed"}'
        values: '0x3 1x60'
      - series: 'visforce_coordinator_jobs_total{job="visforce-coordinator", result="succeeded"}'
        values: '0+1x63'
    alert_rule_test:
      - eval_time: 45s
        alertname: VisforceJobFailed
        exp_alerts: []
      - eval_time: 2m
        alertname: VisforceJobFailed
        exp_alerts:
          - exp_labels: {severity: warning, job: visforce-coordinator, result: failed}
            exp_annotations:
              summary: "An assembly job failed (1 in 10 min)"
              description: "visforce-coordinator ended a job FAILED (the robot was stopped): `visforce job list FAILED` names it, and its report (`visforce job report JOB_ID`, or report_dir) says at which step and why."
      - eval_time: 12m
        alertname: VisforceJobFailed
        exp_alerts: []

