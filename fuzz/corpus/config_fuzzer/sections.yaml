server:
  listen: 0.0.0.0:1
  insecure: true
tls:
  cert_file: a
  key_file: b
auth:
  tokens_file: t
map:
  kernel: "matern3(ell=0.5,sf2=1)"
  classes:
    num_classes: 3
  non_stationary:
    enabled: true
