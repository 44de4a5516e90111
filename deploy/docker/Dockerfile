# One image for the whole suite: the binary is chosen per service (see
# deploy/docker-compose.yml). Build from the repository root:
#   docker build -f deploy/docker/Dockerfile -t visforce .
#
# Stage 1 builds with the -dev packages scripts/setup installs (Debian 12
# only, nothing downloaded at build time).
FROM debian:12 AS build
COPY scripts/setup /src/scripts/setup
RUN /src/scripts/setup && rm -rf /var/lib/apt/lists/*
COPY . /src
WORKDIR /src
RUN rm -rf build && scripts/build && strip --strip-debug build/bin/visforce*

# Stage 2: the packages of exactly the shared libraries the binaries load
# (tests/deploy_test.py checks this list against ldd of the built
# binaries; libc6, libgcc-s1 and libstdc++6 are in the base image), a
# non-root user, the binaries, the configs and the twin's scenarios.
FROM debian:12-slim AS runtime
RUN apt-get update -qq \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
      libabsl20220623 libamd2 libatlas3-base libc-ares2 libcamd2 libccd2 \
      libccolamd2 libcholmod3 libcivetweb1 libcolamd2 libcxsparse3 libfmt9 \
      libgflags2.2 libgfortran5 libgomp1 libgoogle-glog0v6 libgrpc++1.51 \
      libgrpc29 liblodepng0 libmetis5 libmujoco2.2.2 libprometheus-cpp-core1.0 \
      libprometheus-cpp-pull1.0 libprotobuf32 libqhull-r8.0 libquadmath0 \
      libre2-9 libspdlog1.10 libspqr2 libsqlite3-0 libssl3 \
      libsuitesparseconfig5 libtinyxml2-9 libunwind8 \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --system --uid 10001 --home-dir /var/lib/visforce --create-home visforce \
 && mkdir -p /var/lib/visforce/reports && chown -R visforce /var/lib/visforce
COPY --from=build /src/build/bin/ /usr/local/bin/
COPY deploy/config/ /etc/visforce/
COPY sim/scenarios/ /usr/share/visforce/scenarios/
USER visforce
WORKDIR /var/lib/visforce
# Every service serves gRPC and /metrics; `visforce health` is the
# healthcheck (compose sets the port per service).
ENTRYPOINT []

# Prometheus for the compose stack, from Debian's package.
FROM debian:12-slim AS prometheus
RUN apt-get update -qq \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends prometheus \
 && rm -rf /var/lib/apt/lists/*
USER prometheus
ENTRYPOINT ["/usr/bin/prometheus"]
