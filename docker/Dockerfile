# gpsfarm image: Debian bookworm with the packages of scripts/install-deps.sh (the same script a
# developer machine uses), gpsfarm built in Release, `gpsfarm` as the entrypoint.
#
# Build from the repository root (the build context must be the root; docker/Dockerfile.dockerignore
# keeps local build directories out of it):
#   docker build -f docker/Dockerfile --build-arg GPS_VERSION="$(git describe --always --dirty)" -t gpsfarm .
# (.git stays out of the build context, so the version `gpsfarm --version` reports and the store
# records per attempt comes from that argument; without it, "unknown".)
# Run:
#   docker run --rm gpsfarm --help
#   docker run --rm -v "$PWD/sweeps:/sweeps:ro" -v gpsfarm-data:/data gpsfarm run /sweeps/quickstart.yaml
#
# One stage on purpose: the image then holds exactly what install-deps.sh installs (compilers
# included), with no second, hand-kept list of runtime packages that could drift from it.
FROM debian:bookworm

# The dependency script first, alone, so that the package layer is reused while only sources change.
# Without the browser-test packages (Chromium): the image builds no tests.
COPY scripts/install-deps.sh /src/scripts/install-deps.sh
RUN GPS_NO_BROWSER=1 bash /src/scripts/install-deps.sh && rm -rf /var/lib/apt/lists/*

COPY . /src
ARG GPS_VERSION=unknown
RUN cmake -S /src -B /src/build -DCMAKE_BUILD_TYPE=Release -DGPS_BUILD_TESTS=OFF \
          -DGPS_VERSION="${GPS_VERSION}" \
          -DGPS_BUILD_BENCHMARKS=OFF \
 && cmake --build /src/build -j"$(nproc)" --target gpsfarm \
 && install -m 0755 /src/build/gpsfarm /usr/local/bin/gpsfarm \
 && rm -rf /src/build

# Unprivileged user; /data holds stores, reports and keys (mount a volume there). A new named
# volume mounted on /data starts as a copy of this directory, owned by that user.
RUN useradd --system --create-home --home-dir /home/gpsfarm gpsfarm \
 && mkdir -p /data && chown gpsfarm:gpsfarm /data
USER gpsfarm
WORKDIR /data

# The farm's default port (the coordinator binds it only when told to; see docs/farm-guide.md).
EXPOSE 5555
ENTRYPOINT ["gpsfarm"]
CMD ["--help"]
