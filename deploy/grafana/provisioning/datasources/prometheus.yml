# The cell's Prometheus (deploy/docker-compose.yml, host networking).
apiVersion: 1
datasources:
  - name: Prometheus
    uid: visforce-prometheus
    type: prometheus
    access: proxy
    url: http://127.0.0.1:9090
    isDefault: true
