# The same kernel with per-tile local length scales learned by eq 2.67 (map.non_stationary).
map:
  kernel: "matern3(ell=1.2,sf2=3)"
  non_stationary:
    enabled: true
