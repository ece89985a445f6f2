# SPDX-License-Identifier: Apache-2.0
# Envoy Gateway: a consistent hash on the session key the clients put in the WebSocket URL
# (/ws?session=KEY; browsers cannot set headers on a WebSocket), so a client's reconnects reach
# the same pod while it is ready; when it is gone or draining the key maps to another pod and
# the client restores its scene there. Needs an Envoy Gateway whose consistentHash knows the
# QueryParams type (docs/DEPLOY.md). Timeouts fit sockets open for hours.
apiVersion: gateway.envoyproxy.io/v1alpha1
kind: BackendTrafficPolicy
metadata:
  name: cutaway
spec:
  targetRefs:
    - group: gateway.networking.k8s.io
      kind: HTTPRoute
      name: cutaway
  loadBalancer:
    type: ConsistentHash
    consistentHash:
      type: QueryParams
      queryParams:
        - name: session
  timeout:
    tcp:
      connectTimeout: 5s
    http:
      # No frames flow to an idle session: keep its connection for as long as the server would
      # (idle_timeout_s in cutaway.json, 900 s), and never cut a connection for its age.
      connectionIdleTimeout: 3600s
  healthCheck:
    # Besides the pods' readiness: Envoy's own view, so a full or draining pod stops getting new
    # sessions within a couple of seconds even before the endpoints update.
    active:
      type: HTTP
      http:
        path: /readyz
        expectedStatuses: [200]
      interval: 2s
      timeout: 1s
      unhealthyThreshold: 1
      healthyThreshold: 2
