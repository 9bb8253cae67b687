#!/usr/bin/env bash
# Build femdem's base images without a container registry, from Debian's packages, and tag them
# with the names deploy/Dockerfile.* and docker-compose.yml use (python:3.11-slim, redis:7.2), so
# that `docker compose build` (or `docker-compose build`) finds them locally instead of pulling.
#
#   deploy/offline-base.sh           # build what is missing (an image that exists is kept)
#   deploy/offline-base.sh --force   # rebuild the base images
#   deploy/offline-base.sh --pin     # only rewrite deploy/constraints.txt from .venv
#
# Steps: debootstrap a minimal bookworm into a folder ($FEMDEM_OFFLINE_DIR, default
# /var/tmp/femdem-offline) from the Debian mirror the host's apt uses (read from
# /etc/apt/sources.list* at run time, or $FEMDEM_DEBIAN_MIRROR), `docker import` it as
# femdem-offline/debian:bookworm, then build deploy/offline/{python,redis}.Dockerfile on top
# (apt-get inside the build container). Finally, if a build container cannot install from PyPI,
# fill deploy/wheelhouse/ on the host with `pip download` of deploy/constraints.txt's versions;
# the Dockerfiles install only from a non-empty wheelhouse (--no-index), else from PyPI.
# Needs root (debootstrap) and a Docker engine; installs debootstrap with apt-get if missing.
set -euo pipefail
cd "$(dirname "$0")/.."

force=0
case "${1:-}" in
  --force) force=1 ;;
  --pin) pin_only=1 ;;
  "") ;;
  *) echo "usage: $0 [--force | --pin]" >&2; exit 2 ;;
esac

work=${FEMDEM_OFFLINE_DIR:-/var/tmp/femdem-offline}
root_image=femdem-offline/debian:bookworm
# The names to stand in for, read from the files that use them.
py_image=$(awk '$1 == "FROM" && $2 !~ /^\$/ {print $2; exit}' deploy/Dockerfile.worker)
api_from=$(awk '$1 == "FROM" && $2 !~ /^\$/ {print $2; exit}' deploy/Dockerfile.api)
redis_image=$(awk '/^  redis:/ {f = 1} f && $1 == "image:" {print $2; exit}' docker-compose.yml)
if [ "$py_image" != "$api_from" ] || [ -z "$py_image" ] || [ -z "$redis_image" ]; then
  echo "offline-base: cannot read the base image names (worker FROM '$py_image', api FROM '$api_from'," \
       "compose redis image '$redis_image')" >&2
  exit 1
fi

log() { echo "offline-base: $*"; }
have_image() { docker image inspect "$1" >/dev/null 2>&1; }

pin_constraints() {
  # The runtime closure of the three packages, at the versions installed in .venv.
  local tmp
  tmp=$(mktemp -d)
  .venv/bin/pip freeze --exclude-editable > "$tmp/freeze.txt"
  .venv/bin/pip download -q -d "$tmp/w" -c "$tmp/freeze.txt" ./protocol ./rve-worker ./macro
  {
    sed -n '1,3p' deploy/constraints.txt
    # bookworm's Python 3.11.2 also needs what a marker asks below 3.11.3 (redis: async-timeout).
    .venv/bin/pip download -q --no-deps -d "$tmp/w" "async-timeout>=4.0.3"
    ls "$tmp/w" | grep -v '^femdem' | sed -E 's/^([^-]+)-([^-]+)-.*/\1==\2/' | tr 'A-Z_' 'a-z-' | sort
  } > "$tmp/c.txt"
  mv "$tmp/c.txt" deploy/constraints.txt
  rm -rf "$tmp"
  log "deploy/constraints.txt: $(grep -vc '^#' deploy/constraints.txt) pins"
}
if [ "${pin_only:-0}" = 1 ]; then pin_constraints; exit 0; fi

debian_mirror() {
  # The first Debian archive URI of the host's apt sources that serves bookworm (not -security).
  if [ -n "${FEMDEM_DEBIAN_MIRROR:-}" ]; then echo "$FEMDEM_DEBIAN_MIRROR"; return; fi
  local f uri
  for f in /etc/apt/sources.list.d/*.sources; do
    [ -r "$f" ] || continue
    uri=$(awk '/^URIs:/ {u = $2} /^Suites:/ && / bookworm( |$)/ && u != "" {print u; exit}' "$f")
    [ -n "$uri" ] && { echo "$uri"; return; }
  done
  for f in /etc/apt/sources.list /etc/apt/sources.list.d/*.list; do
    [ -r "$f" ] || continue
    uri=$(awk '$1 == "deb" && $0 !~ /security/ {for (i = 2; i <= NF; i++) if ($i ~ /^https?:/) {print $i; exit}}' "$f")
    [ -n "$uri" ] && { echo "$uri"; return; }
  done
  echo "offline-base: no Debian mirror in /etc/apt/sources.list*; set FEMDEM_DEBIAN_MIRROR" >&2
  return 1
}

# 1. A minimal bookworm root file system, imported as an image.
if [ "$force" = 1 ] || ! have_image "$root_image"; then
  command -v debootstrap >/dev/null 2>&1 || {
    log "installing debootstrap"
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq debootstrap >/dev/null
  }
  mirror=$(debian_mirror)
  mkdir -p "$work"
  rm -rf "$work/rootfs"
  log "debootstrap --variant=minbase bookworm (log: $work/debootstrap.log)"
  debootstrap --variant=minbase bookworm "$work/rootfs" "$mirror" > "$work/debootstrap.log" 2>&1 \
    || { tail -20 "$work/debootstrap.log" >&2; exit 1; }
  rm -rf "$work/rootfs/var/cache/apt/archives/"*.deb "$work/rootfs/var/lib/apt/lists/"*
  tar -C "$work/rootfs" --numeric-owner -c . \
    | docker import -c 'ENV LANG=C.UTF-8' -c 'CMD ["bash"]' \
        -m "debootstrap --variant=minbase bookworm (deploy/offline-base.sh)" - "$root_image" >/dev/null
  rm -rf "$work/rootfs"
  log "imported $root_image"
else
  log "$root_image exists, kept"
fi

# 2. The stand-ins, on top of it.
build_stand_in() {  # name, Dockerfile
  if [ "$force" = 1 ] || ! have_image "$1"; then
    log "building $1 from $2"
    docker build -q --build-arg BASE="$root_image" -t "$1" -f "$2" deploy/offline >/dev/null
  else
    log "$1 exists, kept"
  fi
}
build_stand_in "$py_image" deploy/offline/python.Dockerfile
build_stand_in "$redis_image" deploy/offline/redis.Dockerfile

# 3. Python packages: from PyPI if a build container reaches it, else a wheelhouse built here.
if docker run --rm "$py_image" timeout 60 pip download -q --retries 0 --timeout 10 --no-deps -d /tmp/probe six==1.16.0 >/dev/null 2>&1; then
  log "build containers reach PyPI: deploy/wheelhouse/ left empty"
  find deploy/wheelhouse -name '*.whl' -delete
else
  log "build containers cannot install from PyPI: filling deploy/wheelhouse/ on the host"
  # The host's CPython 3.11 on x86-64 glibc picks the wheels the bookworm image takes.
  python3 -m pip download -q -d deploy/wheelhouse --only-binary=:all: \
    -r <(grep -v '^#' deploy/constraints.txt) "setuptools>=68" wheel
  log "deploy/wheelhouse/: $(ls deploy/wheelhouse/*.whl | wc -l) wheels, $(du -sh deploy/wheelhouse | cut -f1)"
fi
docker image ls --format '{{.Repository}}:{{.Tag}} {{.Size}}' \
  | grep -E "^($root_image|$py_image|$redis_image) " | sed 's/^/offline-base: size /'
