# gpmapd in a container on Debian 12. Build from the repository's root:
#   docker build -f deploy/Dockerfile -t gpmapd .
# then run it with its TLS files and tokens (docs/security.md; deploy/gpmapd.yaml names the
# paths), readable by the image's user gpmap:
#   docker run -p 50051:50051 -v gpmap-data:/var/lib/gpmap \
#     -v "$PWD/pki:/etc/gpmap/tls:ro" -v "$PWD/tokens:/etc/gpmap/tokens:ro" gpmapd
# The metrics endpoint stays on the container's loopback unless the config says otherwise.
FROM debian:12 AS build
RUN apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends sudo \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY scripts/install-dependencies.sh scripts/
# gpmapd does not need ROS: the image leaves the bridge (client/ros) out.
RUN GPMAP_WITHOUT_ROS=1 bash scripts/install-dependencies.sh
COPY . .
RUN cmake -S . -B build -DCMAKE_BUILD_TYPE=Release -DGPMAP_NATIVE=OFF -DGPMAP_BUILD_TESTS=OFF -DGPMAP_BUILD_BENCHMARKS=OFF -DGPMAP_WITH_ROS=OFF \
    && cmake --build build -j"$(nproc)" --target gpmapd gpmapctl \
    && cmake --install build --component runtime --prefix /opt/gpmap

FROM debian:12
# The runtime libraries of the build's -dev packages.
RUN apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
      libgrpc++1.51 libprotobuf32 libabsl20220623 libtbb12 libnlopt-cxx0 libpng16-16 zlib1g \
      libyaml-cpp0.7 libsqlite3-0 libspdlog1.10 libprometheus-cpp-core1.0 libprometheus-cpp-pull1.0 \
      libsystemd0 \
    && rm -rf /var/lib/apt/lists/* \
    && useradd --system --home-dir /var/lib/gpmap --create-home --shell /usr/sbin/nologin gpmap
COPY --from=build /opt/gpmap /usr/local
COPY deploy/gpmapd.yaml /etc/gpmap/gpmapd.yaml
USER gpmap
VOLUME /var/lib/gpmap
EXPOSE 50051
STOPSIGNAL SIGTERM
ENTRYPOINT ["/usr/local/bin/gpmapd", "--config", "/etc/gpmap/gpmapd.yaml"]
