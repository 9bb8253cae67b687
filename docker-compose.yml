# femdem on one host: Redis (append-only, noeviction), the API with the macro driver and the broker,
# and a scalable pool of stateless DEM workers:
#   docker compose up --build --scale rve-worker=4      (Compose v2; `docker-compose` v1 takes the same)
# The API listens on http://127.0.0.1:${FEMDEM_API_PORT:-8000} (dashboard at /ui); workers connect to the
# broker at api:5555 on the project's own network (the port is not published).
# Without a registry, run deploy/offline-base.sh first: it builds the python and redis base images
# from Debian's packages (docs/service.md#docker).

services:
  keys:       # one-shot: CurveZMQ keys of the broker port into the femdem-keys volume (existing keys are kept)
    build:
      context: .
      dockerfile: deploy/Dockerfile.api
    image: femdem/api:0.1.0
    user: "0:0"     # the fresh volume is root's; the keys are handed to the images' user (uid 10001)
    command: ["sh", "-c", "femdem keys --out /keys && chown -R 10001 /keys"]
    volumes:
      - femdem-keys:/keys

  redis:
    image: redis:7.2
    command: ["redis-server", "--appendonly", "yes", "--appendfsync", "everysec",
              "--maxmemory-policy", "noeviction", "--save", ""]
    volumes:
      - redis-data:/data
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 3s
      retries: 10
    restart: unless-stopped

  api:
    build:
      context: .
      dockerfile: deploy/Dockerfile.api
    image: femdem/api:0.1.0
    command: ["femdem", "serve", "--host", "0.0.0.0", "--port", "8000", "--workers", "0",
              "--store", "redis://redis:6379/0", "--broker", "tcp://0.0.0.0:5555", "--data", "/data"]
    environment:
      FEMDEM_API_TOKEN: ${FEMDEM_API_TOKEN:-}
      FEMDEM_KEYS_DIR: /keys    # CURVE on the broker port: only workers holding client.key_secret
    ports:
      - "127.0.0.1:${FEMDEM_API_PORT:-8000}:8000"
    volumes:
      - api-data:/data
      - femdem-keys:/keys:ro
    depends_on:
      keys:
        condition: service_completed_successfully
      redis:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/readyz', timeout=2)"]
      interval: 5s
      timeout: 3s
      retries: 20
    restart: unless-stopped

  rve-worker:
    build:
      context: .
      dockerfile: deploy/Dockerfile.worker
    image: femdem/rve-worker:0.1.0
    command: ["femdem", "worker", "--broker", "tcp://api:5555", "--store", "redis://redis:6379/0"]
    environment:
      FEMDEM_KEYS_DIR: /keys
    volumes:
      - femdem-keys:/keys:ro
    depends_on:
      api:
        condition: service_healthy
    stop_grace_period: 30s      # SIGTERM: the worker finishes or hands back its current job
    healthcheck:
      test: ["CMD", "python", "-c", "import os, time, sys; sys.exit(time.time() - os.path.getmtime('/tmp/femdem-worker.alive') > 15)"]
      interval: 10s
      timeout: 3s
      retries: 3
    restart: unless-stopped

volumes:
  redis-data:
  api-data:
  femdem-keys:
