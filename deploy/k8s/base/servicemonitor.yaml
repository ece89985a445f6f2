# SPDX-License-Identifier: Apache-2.0
# Prometheus Operator: scrape /metrics (cutaway_sessions, cutaway_sessions_max, latencies, GPU memory).
apiVersion: monitoring.coreos.com/v1
kind: ServiceMonitor
metadata:
  name: cutaway
spec:
  selector:
    matchLabels:
      app.kubernetes.io/name: cutaway
  endpoints:
    - port: http
      path: /metrics
      # With a token set (the cutaway-secrets Secret), /metrics wants it as the API does.
      authorization:
        type: Bearer
        credentials:
          name: cutaway-secrets
          key: token
      interval: 15s
