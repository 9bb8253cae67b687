# Stand-in for the official redis:7.2 image, built from Debian bookworm's redis-server package by
# deploy/offline-base.sh. Bookworm ships Redis 7.0 (no WAITAOF: femdem's RedisStore then sets
# `appendfsync always` at connect, docs/service.md#stores). Like the official image: redis-server
# and redis-cli on PATH, /data as working directory and volume, protected mode off by default,
# arguments starting with '-' go to redis-server, runs as the user redis.
ARG BASE=femdem-offline/debian:bookworm
FROM ${BASE}
ENV LANG=C.UTF-8 DEBIAN_FRONTEND=noninteractive
RUN apt-get update \
 && apt-get install -y --no-install-recommends redis-server redis-tools \
 && rm -rf /var/lib/apt/lists/* /var/cache/apt/archives/*.deb \
 && mkdir -p /data && chown redis:redis /data
COPY redis-entrypoint.sh /usr/local/bin/docker-entrypoint.sh
WORKDIR /data
VOLUME /data
USER redis
EXPOSE 6379
LABEL org.femdem.stand-in="redis:7.2 from Debian bookworm redis-server (7.0)"
ENTRYPOINT ["docker-entrypoint.sh"]
CMD ["redis-server"]
