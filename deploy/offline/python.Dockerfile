# Stand-in for the official python:3.11-slim image, built from Debian bookworm's packages by
# deploy/offline-base.sh (bookworm's Python is 3.11.2; the official tag gives the newest 3.11.x).
# Like the official image it has `python` and `pip` on PATH and a pip that may install packages
# (a venv in /usr/local/python, since Debian's own python3 refuses pip installs, PEP 668).
ARG BASE=femdem-offline/debian:bookworm
FROM ${BASE}
ENV LANG=C.UTF-8 DEBIAN_FRONTEND=noninteractive
RUN apt-get update \
 && apt-get install -y --no-install-recommends python3.11 python3.11-venv ca-certificates \
 && rm -rf /var/lib/apt/lists/* /var/cache/apt/archives/*.deb \
 && python3.11 -m venv /usr/local/python \
 && /usr/local/python/bin/python -c "import sys, venv, ensurepip; print(sys.version)"
ENV PATH=/usr/local/python/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin
LABEL org.femdem.stand-in="python:3.11-slim from Debian bookworm python3.11"
CMD ["python3"]
