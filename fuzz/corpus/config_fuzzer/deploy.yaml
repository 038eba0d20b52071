# Example gpmapd config for a deployment (systemd, container, Kubernetes). Every key is
# optional; `gpmapd --help` lists all of them with their defaults. Command-line flags
# (--listen, --data-dir, --metrics-listen, --log-level) override what is set here.
server:
  listen: 0.0.0.0:50051           # gRPC; robots and planners connect here
  data_dir: /var/lib/gpmap        # scans.sqlite + snapshots/; systemd's StateDirectory
  metrics_listen: 0.0.0.0:9464    # Prometheus scrapes http://HOST:9464/metrics
  log_level: info
  shutdown_grace_seconds: 10      # keep below the supervisor's stop timeout
  ingest_queue_capacity: 1024
  snapshot_interval_seconds: 300
  snapshot_every_scans: 5000
  snapshots_kept: 2
training:
  sample_size: 3000
  optimizer: lbfgs
map:
  # The defaults are measured on the shared datasets (tests/bench/README.md); change them only
  # with a measurement of your own.
  max_observations: 300
  kl_threshold: 0.5
