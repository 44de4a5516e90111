# Prometheus of one cell: scrapes the eight visforce services (and the cell
# twin when it runs) on this host. The stack runs with host networking
# (deploy/docker-compose.yml says why), so every /metrics endpoint is on
# 127.0.0.1 at the service's default metrics port (README, "Services and
# ports"). Checked by promtool in CI (tests/deploy_test.sh).
global:
  scrape_interval: 5s
  evaluation_interval: 5s
  # Carried into the fleet's federation (federation.yml): which cell.
  external_labels:
    cell: cell-01

rule_files:
  - alerts.yml

scrape_configs:
  - job_name: visforce-coordinator
    static_configs: [{targets: ["127.0.0.1:9150"]}]
  - job_name: visforce-tracking
    static_configs: [{targets: ["127.0.0.1:9151"]}]
  - job_name: visforce-sensor
    static_configs: [{targets: ["127.0.0.1:9152"]}]
  - job_name: visforce-calibration
    static_configs: [{targets: ["127.0.0.1:9153"]}]
  - job_name: visforce-metrology
    static_configs: [{targets: ["127.0.0.1:9154"]}]
  - job_name: visforce-planning
    static_configs: [{targets: ["127.0.0.1:9155"]}]
  - job_name: visforce-motion
    static_configs: [{targets: ["127.0.0.1:9156"]}]
  # The cell twin (compose profile "twin"); down on a real cell, which the
  # service-down alert ignores.
  - job_name: visforce-cellsim
    static_configs: [{targets: ["127.0.0.1:9159"]}]
