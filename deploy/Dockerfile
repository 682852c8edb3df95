# syntax=docker/dockerfile:1
# The foundobj image: foundobj, reward-server, learner and actor on the pinned libtorch.
#
#   docker build -f deploy/Dockerfile -t foundobj:0.1.0 .                            # CPU
#   docker build -f deploy/Dockerfile --build-arg CUDA=1 -t foundobj:0.1.0-cuda .    # GPU
#
# Build arguments:
#   CUDA=1            build with the `cuda` features (libtorch_cuda linked; the centre field
#                     and the learner can run on a GPU) and ship the CUDA libraries.
#   CUDA_FEATURES     the cargo features that CUDA=1 turns on.
#   TORCH_INDEX_URL   a pip index to take torch==2.13.0 from instead of PyPI, for example
#                     https://download.pytorch.org/whl/cpu (a CPU-only wheel: a much smaller
#                     image) or a CUDA-version index matching older drivers. Empty = PyPI,
#                     whose Linux wheel is a CUDA build that also runs on CPUs.
# Needs BuildKit (the default builder of current Docker) for the cache mounts.

ARG RUST_IMAGE=rust:1.95-bookworm
ARG RUNTIME_IMAGE=debian:bookworm-slim

FROM ${RUST_IMAGE} AS builder
SHELL ["/bin/bash", "-o", "pipefail", "-c"]
# python3-venv: scripts/setup.sh installs torch from a wheel; g++ (in the image) builds
# torch-sys's shim. Debian packages follow the base image's release (not pinned one by one).
# hadolint ignore=DL3008
RUN apt-get update \
 && apt-get install -y --no-install-recommends python3 python3-venv \
 && rm -rf /var/lib/apt/lists/*
# libtorch is installed under this cache; the binaries get an rpath to its lib folder, and the
# runtime stage puts the libraries at the same absolute path.
ENV FOUNDOBJ_CACHE=/opt/foundobj/cache
WORKDIR /src
# libtorch first, in its own layer: rebuilt only when the setup script or the index changes
# (the CUDA arguments are declared after it, so switching them reuses this layer).
ARG TORCH_INDEX_URL=""
COPY scripts/setup.sh scripts/env.sh scripts/
RUN set -eu; \
    if [ -n "$TORCH_INDEX_URL" ]; then export PIP_INDEX_URL="$TORCH_INDEX_URL"; fi; \
    scripts/setup.sh
COPY . .
ARG CUDA=0
ARG CUDA_FEATURES="foundobj-torch/cuda reward-server/cuda learner/cuda actor/cuda"
# Build, then stage the binaries and every libtorch library they load, at the same absolute
# paths (one step, so that the cached target folder is read inside its mount).
RUN --mount=type=cache,target=/usr/local/cargo/registry \
    --mount=type=cache,target=/usr/local/cargo/git \
    --mount=type=cache,target=/src/target \
    set -eu; \
    . scripts/env.sh; \
    features=""; \
    if [ "$CUDA" = 1 ]; then features="$CUDA_FEATURES"; fi; \
    cargo build --release --locked --bins --features "$features"; \
    mkdir -p /stage/usr/local/bin; \
    for bin in foundobj foundobj-torch reward-server learner actor; do \
      install -m 0755 "target/release/$bin" /stage/usr/local/bin/; \
    done; \
    site="$(dirname "$LIBTORCH")"; \
    stage() { mkdir -p "/stage$(dirname "$1")" && cp -a "$1" "/stage$1"; }; \
    if [ "$CUDA" = 1 ]; then \
      # libtorch_cuda opens parts of cuDNN, cuBLAS and NVRTC at run time: ship them all.
      stage "$LIBTORCH/lib"; stage "$site/nvidia"; \
      find /stage -name '*.a' -delete; \
      rm -f "/stage$LIBTORCH/lib/libtorch_python.so"; \
    else \
      # The CPU image: exactly the libraries the binaries load from the wheel (a symlink
      # and its target both).
      for lib in $(ldd /stage/usr/local/bin/* | awk -v s="$site/" 'index($3, s) == 1 {print $3}' | sort -u); do \
        stage "$(realpath -s "$lib")"; \
        [ "$(realpath -s "$lib")" = "$(realpath "$lib")" ] || stage "$(realpath "$lib")"; \
      done; \
    fi

FROM ${RUNTIME_IMAGE} AS runtime
SHELL ["/bin/bash", "-o", "pipefail", "-c"]
# fonts-dejavu-core: the learner's plots draw their text with DejaVu Sans.
# hadolint ignore=DL3008
RUN apt-get update \
 && apt-get install -y --no-install-recommends ca-certificates fonts-dejavu-core libstdc++6 \
 && rm -rf /var/lib/apt/lists/* \
 && groupadd --gid 10001 foundobj \
 && useradd --uid 10001 --gid 10001 --home-dir /home/foundobj --create-home --shell /usr/sbin/nologin foundobj
COPY --from=builder /stage/opt/ /opt/
COPY --from=builder /stage/usr/local/bin/ /usr/local/bin/
COPY assets/ /opt/foundobj/assets/
# The binaries find libtorch through their rpath (the builder's path, recreated above): fail
# the build here if any library is missing, and run the CLI once.
RUN set -eu; \
    for bin in /usr/local/bin/foundobj /usr/local/bin/reward-server /usr/local/bin/learner /usr/local/bin/actor; do \
      if ldd "$bin" | grep 'not found'; then echo "$bin: missing libraries" >&2; exit 1; fi; \
    done; \
    foundobj --version
ENV RUST_LOG=info
USER 10001:10001
WORKDIR /home/foundobj
# Each workload names its binary (see deploy/k8s); alone, the image prints the CLI's help.
CMD ["foundobj", "--help"]
