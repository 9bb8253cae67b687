#!/bin/sh
# Entry point of the stand-in redis image: as the official image's, arguments that start with '-'
# (or a .conf file) are redis-server's, and redis-server runs with protected mode off (the official
# image builds Redis with that default; without it Redis refuses clients from other containers).
set -e
case "${1:-}" in
  -*|*.conf) set -- redis-server "$@" ;;
esac
if [ "${1:-}" = redis-server ]; then
  shift
  case "${1:-}" in
    *.conf) conf=$1; shift; set -- redis-server "$conf" --protected-mode no "$@" ;;
    *) set -- redis-server --protected-mode no "$@" ;;
  esac
fi
exec "$@"
