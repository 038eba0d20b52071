server:
  listen: 127.0.0.1:50051           # gRPC host:port; port 0 picks a free one
  data_dir: gpmap-data              # scans.sqlite + snapshots/ (created if missing)
  metrics_listen: 127.0.0.1:9464    # Prometheus /metrics host:port; "" for none
  log_level: info                   # trace debug info warn error critical off
  shutdown_grace_seconds: 10        # SIGTERM: in-flight calls get this long
  max_query_points: 100000          # per QueryPoints call
  max_grid_cells: 50000000          # per QueryGrid call
  max_path_samples: 1000000         # per QueryPaths call: samples (cells crossed: 1/100 of it)
  grid_chunk_cells: 65536           # cells per streamed grid chunk
  queue_wait_seconds: 5             # wait for queue room, then RESOURCE_EXHAUSTED
  ingest_queue_capacity: 1024       # scans queued before commit, at most
  ingest_max_batch: 64              # scans per store transaction
  snapshot_interval_seconds: 300    # 0: not by time
  snapshot_every_scans: 5000        # 0: not by count
  snapshots_kept: 2
  insecure: false                   # true: may listen beyond loopback without TLS + tokens
  max_streams: 64                   # PushScans streams at once; more: RESOURCE_EXHAUSTED
  stream_idle_seconds: 120          # a stream silent this long is cancelled; 0: never
  max_training_sample: 100000       # StartTraining.sample_size, at most
  max_training_evaluations: 10000   # StartTraining.max_evaluations, at most
  max_threads: 256                  # gRPC server threads (resource quota)
  max_message_bytes: 4194304        # largest request
  keepalive_seconds: 60             # pings to idle clients
  keepalive_timeout_seconds: 20     # unanswered ping: connection closed
  connection_idle_seconds: 3600     # a connection without calls is closed
  metrics_threads: 4                # HTTP workers of /metrics
  metrics_read_timeout_seconds: 5   # a silent scraper is dropped
tls:                                # PEM files; with cert_file and key_file the gRPC port speaks TLS only
  cert_file: ""
  key_file: ""
  client_ca_file: ""                # set: clients need a certificate it signed (mutual TLS)
auth:
  tokens_file: ""                   # lines "ROLE TOKEN", ROLE read/write/admin; re-read on SIGHUP
training:                           # defaults for StartTraining / gpmapctl train
  sample_size: 3000
  max_per_submap: 250
  optimizer: lbfgs                  # lbfgs slsqp neldermead direct crs mlsl sa
  max_evaluations: 500
  learn_kernel: true                # summed marginal likelihood (eq 2.52)
  learn_calibration: true           # alpha, beta by LOO-CV (eq 2.39)
  learn_noise: true
  learn_classes: true               # with map.classes: the class kernel by eq 2.80
  class_sample: 600
  learn_length_scales: true         # with map.non_stationary: each tile's field by eq 2.67
  max_alpha: 20
  min_noise_variance: 0.01
  log_range: 4                      # kernel parameters stay within +-log_range of their start
map:                                # used for a new map; a recovered map keeps its snapshot's options
  kernel: "matern3(ell=1.1524,sf2=2.3134)+matern3(ell=1.7172,sf2=1.4413)"
  noise_variance: 0.01
  alpha: 566.604
  beta: -111.811
  tile_size: 2
  max_split_depth: 3
  committee_margin: 0.125
  free_space: points                # or segments
  free_point_spacing: 0.5
  max_segment_length: 1
  kl_threshold: 0.5
  max_observations: 300
  fusion: slim                      # slim robust full
  occupied_threshold: 0.7
  free_threshold: 0.3
  training_reservoir_scans: 200
  max_extent: 1000000               # metres: a pose beyond +-max_extent is refused
  max_beams_per_scan: 16384         # readings per scan, at most
  max_candidates_per_scan: 100000   # observations one scan may make, at most
  classes:                          # what occupies a point, from labelled beams
    num_classes: 0                  # 0: off; 2..255 (scans' beam_classes 1..N)
    kernel: "matern3(ell=0.5,sf2=1)"
    min_spacing: 0.1
    margin: 0.5
    max_points_per_tile: 200
  non_stationary:                   # local length scales per tile, learned by training
    enabled: false                  # needs a single isotropic kernel and free_space points
    support_per_side: 3             # support points per tile: its square
    prior_variance: 0.5             # of the log-length offsets
    correlation_length: 0.75        # metres, of the length process
    process_noise: 0.01
    max_log_offset: 0.7
    min_observations: 30
    max_observations: 200           # sampled per tile for learning
    max_evaluations: 60             # per tile
  sensor:
    free_end_margin: 0.1
    usable_range: 0                 # 0 drops no-return readings
    max_range: 100                  # metres: longer readings are no-return
    beam_stride: 1
    min_travel: 0

