# One cell: the eight visforce services, Prometheus and Grafana; the twin
# profile adds the cell twin (visforce-cellsim).
#
#   docker build -f deploy/docker/Dockerfile -t visforce .
#   docker-compose -f deploy/docker-compose.yml up -d                  # the cell
#   VISFORCE_CONFIG=twin docker-compose -f deploy/docker-compose.yml --profile twin up -d
#
# Host networking, for every container: the KR C4 sends RSI (UDP) to a
# fixed address and port of this PC and expects the reply within the 4 ms
# cycle (no NAT or userland proxy on that path); Motive's NatNet frames
# may come by multicast, which Docker's bridge does not forward; the Net
# F/T box answers RDT (UDP) to the sender's address. So each service
# binds the host's interfaces at its default port (README, "Services and
# ports") and nothing is published or remapped.
#
# Configs: deploy/config/${VISFORCE_CONFIG:-cell}/<service>.textproto —
# `cell` holds the cell's device addresses (Motive in tracking, the Net
# F/T box in sensor, the KR C4's RSI in motion: one place each); `twin`
# points them at the twin on this host. Stores (SQLite) and reports live in
# the `visforce-data` volume.
#
# TLS with client certificates and authorization on every service (each
# config's server.tls / client_tls / authorization): the certificates come
# from ${VISFORCE_CERTS:-./certs} (deploy/certs), mounted read-only at
# /etc/visforce/certs: ca.crt and <service>.crt/.key for each service,
# readable by the containers' user (uid 10001). `scripts/dev-ca deploy/certs`
# makes a development set; a real cell uses the plant CA's (README, "Deploy
# on a cell"). Healthchecks trust ca.crt; health needs no client
# certificate.

x-service: &service
  image: visforce:latest
  build:
    context: ..
    dockerfile: deploy/docker/Dockerfile
    target: runtime
  network_mode: host
  restart: unless-stopped
  volumes:
    - visforce-data:/var/lib/visforce
    - ./config:/etc/visforce:ro
    - ${VISFORCE_CERTS:-./certs}:/etc/visforce/certs:ro
  stop_grace_period: 10s

services:
  # Motion first: the KR C4 stops RSI after controller_max_late_packets
  # unanswered cycles, so motion must answer before the robot starts RSI.
  motion:
    <<: *service
    command: ["visforce-motion", "--config=/etc/visforce/${VISFORCE_CONFIG:-cell}/motion.textproto"]
    # SCHED_FIFO for the thread that answers RSI (rsi.realtime_priority).
    cap_add: [SYS_NICE]
    ulimits:
      rtprio: 99
    healthcheck:
      test: ["CMD", "visforce", "--cacert=/etc/visforce/certs/ca.crt", "health", "127.0.0.1:50056"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 10s

  tracking:
    <<: *service
    command: ["visforce-tracking", "--config=/etc/visforce/${VISFORCE_CONFIG:-cell}/tracking.textproto"]
    healthcheck:
      test: ["CMD", "visforce", "--cacert=/etc/visforce/certs/ca.crt", "health", "127.0.0.1:50051"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 10s

  sensor:
    <<: *service
    command: ["visforce-sensor", "--config=/etc/visforce/${VISFORCE_CONFIG:-cell}/sensor.textproto"]
    healthcheck:
      test: ["CMD", "visforce", "--cacert=/etc/visforce/certs/ca.crt", "health", "127.0.0.1:50052"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 10s

  calibration:
    <<: *service
    command: ["visforce-calibration", "--config=/etc/visforce/${VISFORCE_CONFIG:-cell}/calibration.textproto"]
    healthcheck:
      test: ["CMD", "visforce", "--cacert=/etc/visforce/certs/ca.crt", "health", "127.0.0.1:50053"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 10s

  metrology:
    <<: *service
    command: ["visforce-metrology", "--config=/etc/visforce/${VISFORCE_CONFIG:-cell}/metrology.textproto"]
    depends_on: [tracking, calibration]
    healthcheck:
      test: ["CMD", "visforce", "--cacert=/etc/visforce/certs/ca.crt", "health", "127.0.0.1:50054"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 10s

  planning:
    <<: *service
    command: ["visforce-planning", "--config=/etc/visforce/${VISFORCE_CONFIG:-cell}/planning.textproto"]
    # The tool comes from motion (its one owner).
    depends_on: [calibration, motion]
    healthcheck:
      test: ["CMD", "visforce", "--cacert=/etc/visforce/certs/ca.crt", "health", "127.0.0.1:50055"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 10s

  coordinator:
    <<: *service
    command: ["visforce-coordinator", "--config=/etc/visforce/${VISFORCE_CONFIG:-cell}/coordinator.textproto"]
    depends_on: [motion, tracking, sensor, calibration, metrology, planning]
    healthcheck:
      test: ["CMD", "visforce", "--cacert=/etc/visforce/certs/ca.crt", "health", "127.0.0.1:50050"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 10s

  # The cell twin: the KR C4, the Net F/T box and Motive at the wire, on
  # this host (VISFORCE_CONFIG=twin points the services at it). It sends
  # RSI to motion, so it starts after motion.
  cellsim:
    <<: *service
    profiles: [twin]
    command: ["visforce-cellsim", "--config=/etc/visforce/twin/cellsim.textproto"]
    depends_on: [motion]
    cap_add: [SYS_NICE]
    ulimits:
      rtprio: 99
    healthcheck:
      test: ["CMD", "visforce", "--cacert=/etc/visforce/certs/ca.crt", "health", "127.0.0.1:50059"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 10s

  # Prometheus on 127.0.0.1:9090 (deploy/prometheus: the scrape config and
  # the alerts), Grafana on :3000 with the cell dashboard provisioned.
  # Prometheus from Debian 12's package (deploy/docker/Dockerfile, target
  # prometheus); Grafana is not packaged by Debian: its image is the
  # integrator's choice (GRAFANA_IMAGE).
  prometheus:
    image: visforce-prometheus:latest
    build:
      context: ..
      dockerfile: deploy/docker/Dockerfile
      target: prometheus
    network_mode: host
    restart: unless-stopped
    command: ["--config.file=/etc/prometheus/prometheus.yml", "--storage.tsdb.path=/var/lib/prometheus/metrics2", "--web.listen-address=127.0.0.1:9090"]
    volumes:
      - ./prometheus:/etc/prometheus:ro
      - prometheus-data:/var/lib/prometheus/metrics2

  grafana:
    image: ${GRAFANA_IMAGE:-grafana/grafana-oss:10.4.2}
    network_mode: host
    restart: unless-stopped
    environment:
      GF_SERVER_HTTP_PORT: "3000"
      GF_AUTH_ANONYMOUS_ENABLED: "true"
      GF_AUTH_ANONYMOUS_ORG_ROLE: Viewer
    volumes:
      - ./grafana/provisioning:/etc/grafana/provisioning:ro
      - ./grafana/dashboards:/var/lib/grafana/dashboards:ro
      - grafana-data:/var/lib/grafana
    depends_on: [prometheus]

volumes:
  visforce-data:
  prometheus-data:
  grafana-data:
