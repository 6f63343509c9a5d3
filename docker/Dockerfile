# safetune image: build stage compiles with the same package list as the README and CI
# (docker/install-deps.sh), runtime stage carries only the binary and its shared libraries.
#   docker build -f docker/Dockerfile -t safetune .
# HTTPS when a certificate and key are mounted (docker/entrypoint.sh; SIGHUP reloads them):
#   docker run -p 8443:8443 -v safetune-data:/var/lib/safetune \
#     -v /etc/safetune/tls/cert.pem:/run/secrets/safetune_tls_cert:ro \
#     -v /etc/safetune/tls/key.pem:/run/secrets/safetune_tls_key:ro safetune
# Without them it serves plain HTTP on the container's loopback only (127.0.0.1:8080): nothing
# is exposed until a TLS-terminating proxy shares the network namespace, or SAFETUNE_LISTEN says
# otherwise on purpose.
FROM debian:bookworm AS build
WORKDIR /src
COPY docker/install-deps.sh docker/install-deps.sh
RUN docker/install-deps.sh --build && rm -rf /var/lib/apt/lists/*
COPY . .
RUN cmake --preset release -DSAFETUNE_BUILD_TESTS=OFF -DSAFETUNE_BUILD_BENCHMARKS=OFF \
      -DSAFETUNE_MODELS_DIR=/usr/local/share/safetune/models \
 && cmake --build --preset release -j"$(nproc)" --target safetune \
 && find models -mindepth 2 -maxdepth 2 -type f \( -name '*.json' -o -name '*.dat' \) \
      -exec cp --parents {} /tmp/ \; && mkdir -p /tmp/models

FROM debian:bookworm AS runtime
COPY docker/install-deps.sh /usr/local/lib/safetune/install-deps.sh
RUN /usr/local/lib/safetune/install-deps.sh --runtime && rm -rf /var/lib/apt/lists/* \
 && useradd --system --home-dir /var/lib/safetune --create-home --shell /usr/sbin/nologin safetune
COPY --from=build /src/build/release/safetune /usr/local/bin/safetune
# The trained artifacts the binary loads by default (SAFETUNE_MODELS_DIR compiled in above).
COPY --from=build /tmp/models /usr/local/share/safetune/models
COPY docker/entrypoint.sh /usr/local/lib/safetune/entrypoint.sh
USER safetune
WORKDIR /var/lib/safetune
VOLUME ["/var/lib/safetune"]
EXPOSE 8443
HEALTHCHECK --interval=30s --timeout=3s --start-period=5s --retries=3 \
  CMD ["/usr/local/lib/safetune/entrypoint.sh", "healthcheck"]
# `serve` gets the container's defaults (TLS on 0.0.0.0:8443 with a certificate, else plain on
# 127.0.0.1:8080); other commands (token, migrate, ...) go to safetune as they are.
ENTRYPOINT ["/usr/local/lib/safetune/entrypoint.sh"]
CMD ["serve"]
