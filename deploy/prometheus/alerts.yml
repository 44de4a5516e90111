# Alerts of one cell, on the series the services export (see each
# service's /metrics; names visforce_<service>_<what>). Unit tests:
# alerts_test.yml (promtool test rules).
groups:
  - name: visforce
    rules:
      - alert: VisforceServiceDown
        expr: up{job=~"visforce-.*", job!="visforce-cellsim"} == 0
        for: 30s
        labels: {severity: critical}
        annotations:
          summary: "{{ $labels.job }} is down ({{ $labels.instance }})"
          description: "Prometheus has not scraped {{ $labels.job }} for 30 s: the process is not running or its metrics port is not reachable."

      - alert: RsiDisconnected
        expr: visforce_motion_rsi_connected == 0
        for: 10s
        labels: {severity: critical}
        annotations:
          summary: "RSI link to the KR C4 is down"
          description: "visforce-motion has had no RSI telegram for 10 s: the robot cannot be moved (RSI stopped on the controller, cable, or a restart is needed)."

      - alert: RsiLateRepliesRising
        expr: increase(visforce_motion_rsi_late_replies_total[1m]) > 5
        labels: {severity: warning}
        annotations:
          summary: "RSI replies later than the budget ({{ $value | printf \"%.0f\" }} in 1 min)"
          description: "visforce-motion answered more than 5 RSI telegrams in the last minute later than rsi.reply_budget_s; the KR C4 stops RSI after controller_max_late_packets in a row. Check CPU load and the RSI thread's SCHED_FIFO (GetState rsi.realtime)."

      - alert: RsiMissedCyclesRising
        expr: increase(visforce_motion_rsi_missed_cycles_total[1m]) > 0
        labels: {severity: warning}
        annotations:
          summary: "RSI cycles missed ({{ $value | printf \"%.0f\" }} in 1 min)"
          description: "Telegrams from the KR C4 went missing (IPOC gaps): network loss or a late controller."

      - alert: WrenchStale
        expr: rate(visforce_sensor_samples_total[30s]) < 100
        for: 10s
        labels: {severity: critical}
        annotations:
          summary: "F/T samples arrive at {{ $value | printf \"%.0f\" }}/s"
          description: "visforce-sensor receives fewer than 100 Net F/T samples per second (the box streams at its RDT rate, 1000/s and more): force control has no live wrench."

      - alert: TrackingStale
        expr: visforce_tracking_device_connected == 0 or rate(visforce_tracking_frames_total[30s]) == 0
        for: 10s
        labels: {severity: critical}
        annotations:
          summary: "No tracker frames"
          description: "visforce-tracking has no NatNet frames from Motive: visual guidance and probing have no poses."

      - alert: TrackingFrameRateLow
        expr: rate(visforce_tracking_frames_total[1m]) > 0 and rate(visforce_tracking_frames_total[1m]) < 100
        for: 30s
        labels: {severity: warning}
        annotations:
          summary: "Tracker frame rate {{ $value | printf \"%.0f\" }} Hz"
          description: "Motive streams fewer than 100 frames/s (the cell runs at 240 Hz): check the camera rate and the network."

      - alert: TrackingFramesMissing
        expr: increase(visforce_tracking_frames_missing_total[1m]) > 24
        labels: {severity: warning}
        annotations:
          summary: "{{ $value | printf \"%.0f\" }} tracker frames missing in 1 min"
          description: "More than 0.1 s of NatNet frames per minute were lost (frame-number gaps)."

      - alert: VisforceJobFailed
        expr: increase(visforce_coordinator_jobs_total{result="failed"}[10m]) > 0
        labels: {severity: warning}
        annotations:
          summary: "An assembly job failed ({{ $value | printf \"%.0f\" }} in 10 min)"
          description: "visforce-coordinator ended a job FAILED (the robot was stopped): `visforce job list FAILED` names it, and its report (`visforce job report JOB_ID`, or report_dir) says at which step and why."
