# SPDX-License-Identifier: Apache-2.0
# The renderer: one pod per GPU. A Deployment, not a StatefulSet: a pod keeps no state a client
# cannot restore (clients restore their scenes on another pod), so pods are interchangeable.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: cutaway
spec:
  replicas: 2
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxUnavailable: 0   # a new pod is ready before an old one drains
      maxSurge: 1
  template:
    metadata:
      annotations:
        kubectl.kubernetes.io/default-container: cutaway
    spec:
      # Longer than the preStop hook and the server's drain (drain_timeout_s in cutaway.json) together:
      # 20 s drain + 10 s for the hook to notice the exit + margin.
      terminationGracePeriodSeconds: 45
      automountServiceAccountToken: false
      enableServiceLinks: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: cutaway
          image: cutaway
          args: ["--config", "/etc/cutaway/cutaway.json", "--log-format", "json"]
          ports:
            - name: http
              containerPort: 8080
              protocol: TCP
          # The hello ack's `instance` is the host name, which is the pod's name.
          env:
            - name: CUTAWAY_TOKEN
              valueFrom:
                secretKeyRef:
                  name: cutaway-secrets
                  key: token
                  optional: true
            - name: CUTAWAY_PACS_USER
              valueFrom:
                secretKeyRef:
                  name: cutaway-secrets
                  key: pacs-user
                  optional: true
            - name: CUTAWAY_PACS_PASSWORD
              valueFrom:
                secretKeyRef:
                  name: cutaway-secrets
                  key: pacs-password
                  optional: true
          resources:
            requests:
              cpu: "8"
              memory: 48Gi
              nvidia.com/gpu: 1
            limits:
              cpu: "16"
              memory: 64Gi
              nvidia.com/gpu: 1
          # /healthz: 200 while the process runs and no frame has rendered for more than
          # --render-timeout-s (120 s); /readyz: 503 while full or draining.
          startupProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 2
            failureThreshold: 60
          livenessProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 10
            timeoutSeconds: 2
            failureThreshold: 3
          readinessProbe:
            httpGet:
              path: /readyz
              port: http
            periodSeconds: 2
            timeoutSeconds: 2
            failureThreshold: 1
            successThreshold: 1
          lifecycle:
            # The drain: SIGTERM to the server (PID 1), which turns unready at once, tells every
            # session to move and exits when none is left or its drain time is up; the hook waits
            # for that, so the kubelet's own SIGTERM afterwards finds nothing left to stop.
            preStop:
              exec:
                command: ["/bin/sh", "-c", "kill -TERM 1; while kill -0 1 2>/dev/null; do sleep 1; done"]
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            runAsNonRoot: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: config
              mountPath: /etc/cutaway
              readOnly: true
            - name: volumes
              mountPath: /data
              readOnly: true
            - name: pacs-cache
              mountPath: /var/cache/cutaway
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: config
          configMap:
            name: cutaway-config
        # The studies offered (the server's data directory), read-only.
        - name: volumes
          persistentVolumeClaim:
            claimName: cutaway-volumes
            readOnly: true
        - name: pacs-cache
          emptyDir:
            sizeLimit: 10Gi
        - name: tmp
          emptyDir:
            medium: Memory
            sizeLimit: 256Mi
      tolerations:
        - key: nvidia.com/gpu
          operator: Exists
          effect: NoSchedule
