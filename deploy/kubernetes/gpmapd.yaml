# gpmapd on Kubernetes: one replica with its own volume (the map is a single writer over its
# SQLite store), gRPC health probes (Kubernetes >= 1.24), a Service for gRPC and metrics.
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
      metrics_listen: 0.0.0.0:9464
      log_level: info
      shutdown_grace_seconds: 10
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
          args: ["--config", "/etc/gpmap/gpmapd.yaml"]
          ports:
            - name: grpc
              containerPort: 50051
            - name: metrics
              containerPort: 9464
          volumeMounts:
            - name: data
              mountPath: /var/lib/gpmap
            - name: config
              mountPath: /etc/gpmap
          # NOT_SERVING while the map is recovered at start and while draining.
          startupProbe:
            grpc:
              port: 50051
            periodSeconds: 5
            failureThreshold: 120
          readinessProbe:
            grpc:
              port: 50051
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
