# Example gpmapd config for a deployment (systemd, container, Kubernetes). Every key is
# optional; `gpmapd --help` lists all of them with their defaults. Command-line flags
# (--listen, --data-dir, --metrics-listen, --log-level) override what is set here.
#
# gpmapd listens beyond loopback only with TLS and tokens (or `server.insecure: true`): the
# files below must exist. docs/security.md says how to make them (scripts/make-test-ca.sh for
# a trial; your own CA for a real deployment) and what each token role may do.
server:
  listen: 0.0.0.0:50051           # gRPC, TLS only; robots and planners connect here
  data_dir: /var/lib/gpmap        # scans.sqlite + snapshots/ + LOCK (+ maps/NAME/ per extra map); systemd's StateDirectory
  metrics_listen: 127.0.0.1:9464  # Prometheus /metrics (no secrets, but keep it local unless scraped remotely)
  log_level: info
  shutdown_grace_seconds: 10      # keep below the supervisor's stop timeout
  ingest_queue_capacity: 1024
  snapshot_interval_seconds: 300
  snapshot_every_scans: 5000
  snapshots_kept: 2
  max_streams: 64                 # robots streaming at once
  stream_idle_seconds: 120
  max_watches: 8                  # WatchMap calls at once (planners and ROS bridges keeping a live grid)
  max_watch_cells: 1000000        # per watch; 24 bytes a cell while it lasts
  max_maps: 16                    # maps served (CreateMap), the default one included
  max_threads: 256
tls:
  cert_file: /etc/gpmap/tls/server.pem
  key_file: /etc/gpmap/tls/server.key
  # client_ca_file: /etc/gpmap/tls/ca.pem   # uncomment for mutual TLS (client certificates)
auth:
  tokens_file: /etc/gpmap/tokens  # "ROLE TOKEN" lines; re-read on SIGHUP (systemctl reload gpmapd)
training:
  self_training: true             # the map learns its hyperparameters as the data arrive
  sample_size: 3000
  optimizer: lbfgs
map:
  # The defaults are measured on the shared datasets (tests/bench/README.md); change them only
  # with a measurement of your own.
  max_observations: 300
  kl_threshold: 0.5
  sensor:
    max_range: 100.0              # metres: the scanners' physical maximum range
