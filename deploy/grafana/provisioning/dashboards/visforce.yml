apiVersion: 1
providers:
  - name: visforce
    folder: visforce
    type: file
    allowUiUpdates: false
    options:
      path: /var/lib/grafana/dashboards
