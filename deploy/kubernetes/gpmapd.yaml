# gpmapd on Kubernetes: one replica with its own volume (the map is a single writer over its
# SQLite store and locks it), TLS and tokens from a Secret, health probes through gpmapctl
# (Kubernetes' own gRPC probes speak neither TLS nor tokens), a Service for gRPC and metrics.
# Make the Secret first (docs/security.md: the server certificate must name the Service,
# gpmapd.NAMESPACE.svc, and 127.0.0.1 for the probes; probe.token holds a read token):
#   kubectl create secret generic gpmapd-secrets --from-file=server.pem --from-file=server.key \
#     --from-file=ca.pem --from-file=tokens --from-file=probe.token
#   kubectl apply -f deploy/kubernetes/gpmapd.yaml
# The image is deploy/Dockerfile's, pushed where your cluster can pull it.
apiVersion: v1
kind: ConfigMap
metadata:
  name: gpmapd-config
data:
  gpmapd.yaml: |
    server:
      listen: 0.0.0.0:50051
      data_dir: /var/lib/gpmap
      metrics_listen: 0.0.0.0:9464   # the pod network, for Prometheus
      log_level: info
      shutdown_grace_seconds: 10
    tls:
      cert_file: /etc/gpmap/secrets/server.pem
      key_file: /etc/gpmap/secrets/server.key
    auth:
      tokens_file: /etc/gpmap/secrets/tokens
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: gpmapd
spec:
  serviceName: gpmapd
  replicas: 1
  selector:
    matchLabels:
      app: gpmapd
  template:
    metadata:
      labels:
        app: gpmapd
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9464"
    spec:
      terminationGracePeriodSeconds: 60
      securityContext:
        runAsNonRoot: true
        fsGroup: 999
      containers:
        - name: gpmapd
          image: gpmapd:latest
          args: ["--config", "/etc/gpmap/config/gpmapd.yaml"]
          ports:
            - name: grpc
              containerPort: 50051
            - name: metrics
              containerPort: 9464
          volumeMounts:
            - name: data
              mountPath: /var/lib/gpmap
            - name: config
              mountPath: /etc/gpmap/config
            - name: secrets
              mountPath: /etc/gpmap/secrets
              readOnly: true
          # NOT_SERVING while the map is recovered at start and while draining: gpmapctl exits 1.
          startupProbe:
            exec:
              command: ["/usr/local/bin/gpmapctl", "--server", "127.0.0.1:50051", "--timeout", "3",
                        "--tls-ca", "/etc/gpmap/secrets/ca.pem",
                        "--token-file", "/etc/gpmap/secrets/probe.token", "health"]
            periodSeconds: 5
            failureThreshold: 120
          readinessProbe:
            exec:
              command: ["/usr/local/bin/gpmapctl", "--server", "127.0.0.1:50051", "--timeout", "3",
                        "--tls-ca", "/etc/gpmap/secrets/ca.pem",
                        "--token-file", "/etc/gpmap/secrets/probe.token", "health"]
            periodSeconds: 5
          livenessProbe:
            tcpSocket:
              port: grpc
            periodSeconds: 10
            failureThreshold: 6
          resources:
            requests:
              cpu: "2"
              memory: 2Gi
            limits:
              memory: 4Gi
      volumes:
        - name: config
          configMap:
            name: gpmapd-config
        - name: secrets
          secret:
            secretName: gpmapd-secrets
            defaultMode: 0440
  volumeClaimTemplates:
    - metadata:
        name: data
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 10Gi
---
apiVersion: v1
kind: Service
metadata:
  name: gpmapd
spec:
  selector:
    app: gpmapd
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
    - name: metrics
      port: 9464
      targetPort: metrics
