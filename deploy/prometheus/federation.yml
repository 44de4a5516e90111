# The fleet's Prometheus: federates every cell's Prometheus (one compose
# stack per cell, deploy/docker-compose.yml). Each cell's server labels its
# series with its external label `cell`, which /federate keeps; list the
# cells' servers here. Checked by promtool in CI.
global:
  scrape_interval: 15s
  evaluation_interval: 15s

scrape_configs:
  - job_name: visforce-cells
    honor_labels: true
    metrics_path: /federate
    params:
      'match[]':
        - '{job=~"visforce-.*"}'
        - '{__name__=~"ALERTS|ALERTS_FOR_STATE"}'
    static_configs:
      - targets: ["cell-01.cell.example:9090"]
        labels: {cell: cell-01}
      - targets: ["cell-02.cell.example:9090"]
        labels: {cell: cell-02}
