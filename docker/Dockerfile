# procbaked, built and run on Debian 12 packages only. Build from the repository root:
#   DOCKER_BUILDKIT=1 docker build --network host -f docker/Dockerfile -t procbake .
# (BuildKit: the default from Docker 23; 20.10 needs DOCKER_BUILDKIT=1.)
# Stage 1 builds with the -dev packages (the list CMakeLists.txt asks for); stage 2 carries
# only the runtime libraries. Both stages start from debian:12: where no registry is
# reachable, tests/clients/container_test.py makes that image locally (debootstrap
# --variant=minbase bookworm + docker import). Run it with the seccomp profile and options
# of docker/README.md so the POV-Ray verification can build its bubblewrap sandbox.
ARG BASE_IMAGE=debian:12
FROM ${BASE_IMAGE} AS build
RUN apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
      cmake g++ make pkg-config libopenimageio-dev libcpp-httplib-dev libssl-dev zlib1g-dev \
      libbrotli-dev nlohmann-json3-dev libspdlog-dev libsqlite3-dev libhwy-dev ccache \
    && rm -rf /var/lib/apt/lists/*
# The sources (.dockerignore leaves out docs, tests and build folders, so editing those
# keeps the compile cached). ccache in a BuildKit cache mount makes a rebuild after a
# source edit recompile only what changed.
COPY . /src
RUN --mount=type=cache,target=/root/.ccache \
    cmake -S /src -B /build -DCMAKE_BUILD_TYPE=Release -DBUILD_TESTING=OFF -DCMAKE_INSTALL_PREFIX=/opt/procbake \
          -DCMAKE_CXX_COMPILER_LAUNCHER=ccache \
    && cmake --build /build -j"$(nproc)" --target procbaked procbake \
    && cmake --install /build --strip

FROM ${BASE_IMAGE}
# Runtime libraries of the binaries above, POV-Ray and bubblewrap for the sandboxed
# verification render, curl for the health check.
RUN apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
      libopenimageio2.4 libcpp-httplib0.11 libspdlog1.10 libsqlite3-0 libssl3 libhwy1 povray bubblewrap curl ca-certificates \
    && rm -rf /var/lib/apt/lists/* \
    && groupadd --system --gid 10001 procbake \
    && useradd --system --uid 10001 --gid procbake --home-dir /data --shell /usr/sbin/nologin procbake \
    && mkdir -p /data && chown procbake:procbake /data
COPY --from=build /opt/procbake /opt/procbake
ENV PATH=/opt/procbake/bin:$PATH
USER procbake
VOLUME ["/data"]
EXPOSE 8080
# Tokens: one `token tenant` line each, mounted read-only (compose.yaml: a secret).
CMD ["procbaked", "--listen", "0.0.0.0:8080", "--data", "/data", "--tokens", "/run/secrets/procbake_tokens"]
HEALTHCHECK --interval=15s --timeout=3s --start-period=10s --retries=3 \
  CMD curl -fsS http://127.0.0.1:8080/healthz || exit 1
