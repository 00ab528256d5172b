# safetymapd container image (docs/deploy.md). Build from the repository root:
#   docker build -f deploy/Dockerfile -t safetymap:0.1.0 .

# ---- build: the README's install script, then a release build without tests or benchmarks ----
FROM debian:bookworm AS build
WORKDIR /src
COPY scripts/install-deps.sh scripts/install-deps.sh
RUN bash scripts/install-deps.sh && rm -rf /var/lib/apt/lists/*
COPY . .
RUN cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release \
      -DSAFETYMAP_BUILD_TESTS=OFF -DSAFETYMAP_BUILD_BENCH=OFF \
 && cmake --build build -j2 --target safetymapd safetymap \
 && strip build/server/safetymapd build/cli/safetymap

# ---- runtime: only the shared libraries the two binaries load (ldd), a non-root user ----
FROM debian:bookworm-slim AS runtime
RUN apt-get update -q \
 && apt-get install -y -q --no-install-recommends \
      libgrpc++1.51 libgrpc29 libabsl20220623 libc-ares2 libre2-9 libssl3 libprotobuf32 \
      libsqlite3-0 libspdlog1.10 libfmt9 \
      liburdfdom-model3.0 libconsole-bridge1.0 libtinyxml2.6.2v5 libnlopt0 \
      libcpp-httplib0.11 libbrotli1 zlib1g \
      libassimp5 libdraco7 libminizip1 libqhull-r8.0 \
      libpq5 libgssapi-krb5-2 libkrb5-3 libk5crypto3 libkrb5support0 libcom-err2 libkeyutils1 \
      libldap-2.5-0 libsasl2-2 libgnutls30 libnettle8 libhogweed6 libgmp10 libidn2-0 \
      libunistring2 libp11-kit0 libtasn1-6 libffi8 \
 && rm -rf /var/lib/apt/lists/* \
 && groupadd --system --gid 10001 safetymap \
 && useradd --system --uid 10001 --gid safetymap --home-dir /data --no-create-home \
      --shell /usr/sbin/nologin safetymap \
 && mkdir /data && chown safetymap:safetymap /data
COPY --from=build /src/build/server/safetymapd /usr/local/bin/safetymapd
COPY --from=build /src/build/cli/safetymap /usr/local/bin/safetymap
COPY robots/ /opt/safetymap/robots/
COPY web/ /opt/safetymap/web/
COPY deploy/safetymapd.json /etc/safetymap/safetymapd.json
ENV SAFETYMAP_ROBOTS_DIR=/opt/safetymap/robots
ENV SAFETYMAP_WEB_DIR=/opt/safetymap/web
USER 10001:10001
VOLUME ["/data"]
WORKDIR /data
EXPOSE 50051
HEALTHCHECK --interval=10s --timeout=5s --start-period=20s --retries=3 \
  CMD ["safetymap", "health", "--server", "127.0.0.1:50051", "--deadline", "3"]
ENTRYPOINT ["safetymapd"]
CMD ["--config", "/etc/safetymap/safetymapd.json"]
