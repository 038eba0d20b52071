# The stationary baseline of the non-stationary comparison: one isotropic Matern 3 kernel
# (the non-stationary option needs a single isotropic stationary kernel to build on).
map:
  kernel: "matern3(ell=1.2,sf2=3)"
