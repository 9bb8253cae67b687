"""Snapshot store on a Redis server (shared by distributed workers).

* One connection pool per store; every command is retried with exponential backoff on
  ``ConnectionError`` / ``TimeoutError`` (``redis.retry.Retry`` + ``ExponentialBackoff``). All
  commands used are idempotent, so a retry after a lost reply is safe.
* ``maxmemory-policy`` must be ``noeviction`` (an evicted snapshot would silently lose Gauss-point
  state): checked at connect and set if needed; if it cannot be set the store refuses to open
  (``strict=True``, default) or warns.
* ``put`` is a Lua script (create-if-absent, same bytes idempotent, different bytes refused);
  trial keys may get a TTL, ``commit`` removes it (``PERSIST``) from the committed keys.
* ``commit`` is one Lua script (atomic: a reader sees the old or the new pointer set) that checks
  that every snapshot exists and the step does not go backwards, then sets all pointers and the step.
  Durability before returning: on Redis >= 7.2 ``WAITAOF 1 0 <timeout>`` must confirm the local
  fsync. On older servers (7.0 here) there is no WAITAOF; the store then requires
  ``appendonly yes`` *and* ``appendfsync always`` (it tries to set the latter at connect), with which
  Redis fsyncs the AOF before it sends the reply. Without AOF the store refuses to open when
  ``strict``; with ``strict=False`` it warns once and commits are only as durable as the server's
  configuration.
* Keys are not hash-tagged: the store targets a single Redis server (or a primary with replicas),
  not Redis Cluster.
"""

from __future__ import annotations

import logging
import warnings
from collections.abc import Mapping
from typing import cast

import redis
from redis.backoff import ExponentialBackoff
from redis.exceptions import ConnectionError as RedisConnectionError
from redis.exceptions import ResponseError
from redis.exceptions import TimeoutError as RedisTimeoutError
from redis.retry import Retry

from .. import keys as K
from .base import (
    CommitError,
    Committed,
    DurabilityError,
    ImmutableKeyError,
    SnapshotNotFound,
    SnapshotStore,
    StoreError,
)

__all__ = ["RedisStore"]

log = logging.getLogger(__name__)

_PUT = """
local cur = redis.call('GET', KEYS[1])
if cur then
  if cur == ARGV[1] then return 0 end
  return redis.error_reply('IMMUTABLE key holds different bytes')
end
local ttl = tonumber(ARGV[2])
if ttl > 0 then redis.call('SET', KEYS[1], ARGV[1], 'PX', ttl) else redis.call('SET', KEYS[1], ARGV[1]) end
return 1
"""

_COMMIT = """
local step = tonumber(ARGV[1])
local cur = redis.call('GET', KEYS[2])
if cur and tonumber(cur) > step then return redis.error_reply('STEPBACK ' .. cur) end
for i = 3, #KEYS do
  if redis.call('EXISTS', KEYS[i]) == 0 then return redis.error_reply('MISSING ' .. KEYS[i]) end
end
for i = 3, #KEYS do
  redis.call('PERSIST', KEYS[i])
  redis.call('HSET', KEYS[1], ARGV[i - 1], KEYS[i])
end
redis.call('SET', KEYS[2], ARGV[1])
return #KEYS - 2
"""


def _version(text: str) -> tuple[int, ...]:
    return tuple(int(p) for p in text.split(".")[:3] if p.isdigit())


class RedisStore(SnapshotStore):
    """Snapshot store on Redis.

    Parameters
    ----------
    url : ``redis://HOST:PORT/DB`` (any redis-py URL).
    strict : refuse to open if ``noeviction`` or durable commits cannot be ensured (else warn).
    retries : retries per command on connection errors / timeouts (exponential backoff).
    waitaof_timeout_s : how long ``WAITAOF`` may wait for the fsync [s] (Redis >= 7.2).
    socket_timeout_s : socket timeout of one command [s].
    """

    def __init__(
        self,
        url: str,
        *,
        strict: bool = True,
        retries: int = 8,
        waitaof_timeout_s: float = 5.0,
        socket_timeout_s: float = 10.0,
    ) -> None:
        self.url = url
        self.strict = strict
        self.waitaof_timeout_s = waitaof_timeout_s
        retry = Retry(
            ExponentialBackoff(cap=1.0, base=0.05),
            retries,
            supported_errors=(RedisConnectionError, RedisTimeoutError, TimeoutError, ConnectionRefusedError),
        )
        self.r = redis.Redis.from_url(
            url,
            retry=retry,
            retry_on_error=[RedisConnectionError, RedisTimeoutError],
            socket_timeout=socket_timeout_s,
            socket_connect_timeout=min(5.0, socket_timeout_s),
            health_check_interval=30,
        )
        self._put = self.r.register_script(_PUT)
        self._commit = self.r.register_script(_COMMIT)
        self.server_version: tuple[int, ...] = ()
        self.has_waitaof = False
        self.durability = "unknown"
        self.configure()

    # --- connect-time checks ---------------------------------------------------------------------

    def _refuse_or_warn(self, message: str, exc_type: type[StoreError] = StoreError) -> None:
        if self.strict:
            raise exc_type(message + " (open with strict=False / '?strict=0' to only warn)")
        warnings.warn(message, RuntimeWarning, stacklevel=3)

    def configure(self) -> None:
        """Check and set ``noeviction`` and the durability mode; called at connect and may be called
        again after a server restart."""
        info = self.r.info("server")
        self.server_version = _version(str(info.get("redis_version", "0")))
        self.has_waitaof = self.server_version >= (7, 2)
        try:
            policy = self.r.config_get("maxmemory-policy").get("maxmemory-policy")
            if policy != "noeviction":
                self.r.config_set("maxmemory-policy", "noeviction")
                log.info("set maxmemory-policy noeviction on %s (was %s)", self.url, policy)
        except ResponseError as exc:
            self._refuse_or_warn(f"cannot ensure maxmemory-policy noeviction on {self.url}: {exc}")
        persistence = self.r.info("persistence")
        if not int(persistence.get("aof_enabled", 0)):
            self.durability = "none"
            self._refuse_or_warn(
                f"Redis at {self.url} has appendonly off: commits would not be durable; start it with --appendonly yes",
                DurabilityError,
            )
            return
        if self.has_waitaof:
            self.durability = "waitaof"
            return
        try:
            if self.r.config_get("appendfsync").get("appendfsync") != "always":
                self.r.config_set("appendfsync", "always")
            self.durability = "appendfsync-always"
        except ResponseError as exc:
            self.durability = "aof-everysec"
            self._refuse_or_warn(
                f"Redis {info.get('redis_version')} at {self.url} has no WAITAOF and "
                f"appendfsync cannot be set to always ({exc}): a commit may be lost "
                "in the last second before a crash",
                DurabilityError,
            )

    # --- snapshots -------------------------------------------------------------------------------

    def put(self, key: str, data: bytes, *, ttl_s: float | None = None) -> None:
        ttl_ms = int(ttl_s * 1000) if ttl_s else 0
        try:
            self._put(keys=[key], args=[bytes(data), ttl_ms])
        except ResponseError as exc:
            if "IMMUTABLE" in str(exc):
                raise ImmutableKeyError(
                    f"snapshot key {key!r} already holds different bytes; snapshot keys are immutable"
                ) from None
            raise

    def get(self, key: str) -> bytes:
        data = self.r.get(key)
        if data is None:
            raise SnapshotNotFound(f"no snapshot under key {key!r} in {self.url}")
        return cast(bytes, data)  # a client without decode_responses returns bytes

    def exists(self, key: str) -> bool:
        return bool(self.r.exists(key))

    def delete(self, keys: list[str]) -> int:
        n = 0
        for i in range(0, len(keys), 500):
            n += int(self.r.delete(*keys[i : i + 500]))
        return n

    def keys(self, pattern: str) -> list[str]:
        return sorted(k.decode() for k in self.r.scan_iter(match=pattern, count=1000))

    # --- pointers --------------------------------------------------------------------------------

    def commit(self, run: str, pointers: Mapping[int, str], step: int) -> None:
        items = sorted((int(g), k) for g, k in pointers.items())
        try:
            self._commit(
                keys=[K.committed_key(run), K.step_key(run), *(k for _, k in items)],
                args=[int(step), *(g for g, _ in items)],
            )
        except ResponseError as exc:
            text = str(exc)
            if "MISSING" in text:
                raise CommitError(
                    f"run {run!r} step {step}: refusing to commit missing snapshot "
                    f"{text.split('MISSING', 1)[1].strip()}"
                ) from None
            if "STEPBACK" in text:
                raise CommitError(
                    f"run {run!r}: step {step} is older than the committed step {text.split('STEPBACK', 1)[1].strip()}"
                ) from None
            raise
        self._confirm_durable(run, step)

    def _confirm_durable(self, run: str, step: int) -> None:
        if self.durability == "waitaof":
            local, _replicas = self.r.execute_command("WAITAOF", 1, 0, int(self.waitaof_timeout_s * 1000))
            if int(local) < 1:
                raise DurabilityError(
                    f"run {run!r} step {step}: WAITAOF did not confirm the local "
                    f"AOF fsync within {self.waitaof_timeout_s} s"
                )
        elif self.durability == "appendfsync-always":
            pass  # the server fsyncs the AOF before replying to the commit script
        else:
            log.warning("run %s step %s committed without a durability confirmation (%s)", run, step, self.durability)

    def get_committed(self, run: str) -> Committed:
        pipe = self.r.pipeline(transaction=True)  # MULTI/EXEC: one consistent read
        pipe.get(K.step_key(run))
        pipe.hgetall(K.committed_key(run))
        step, pointers = pipe.execute()
        return Committed(
            step=int(step) if step is not None else -1, pointers={int(g): k.decode() for g, k in pointers.items()}
        )

    def runs(self) -> list[str]:
        out = []
        for k in self.r.scan_iter(match=K.committed_pattern(), count=1000):
            out.append(K.run_of_committed_key(k.decode()))
        return sorted(out)

    def set_meta(self, run: str, meta: bytes) -> None:
        self.r.set(K.meta_key(run), bytes(meta))

    def get_meta(self, run: str) -> bytes | None:
        return cast("bytes | None", self.r.get(K.meta_key(run)))  # bytes: no decode_responses

    def delete_run(self, run: str) -> int:
        all_keys = [k.decode() for k in self.r.scan_iter(match=K.run_prefix(run) + "*", count=1000)]
        snapshots = [k for k in all_keys if K.is_snapshot_key(k)]
        self.delete(all_keys)
        return len(snapshots)

    def close(self) -> None:
        self.r.close()
