"""Embedded snapshot store in a local directory, shareable by several processes on one host.

Layout under ``root``::

    objects/<percent-encoded key>   one file per snapshot, created atomically
    index.sqlite                    committed pointers, steps and run metadata (SQLite, WAL mode)

A snapshot is written to a temporary file and then moved to its final name by
``renameat2(RENAME_NOREPLACE)`` (Linux; a hard link + unlink where the file system or the C library
lacks it): both fail if the name exists, so two processes racing on one key can never overwrite each
other and a reader never sees a half-written file (a killed process leaves at most a ``.tmp-*`` file,
never a partial snapshot under a key). The rename is one metadata operation where link + unlink
are two (a ``put`` of a 40 kB trial snapshot right after a DEM call: 0.22 ms -> 0.12 ms here).
Durability is needed only for what a commit points to, so ``put`` does not fsync (an fsync costs
~4 ms on this host, a 400-grain RVE job ~10 ms): ``commit`` fsyncs every snapshot it points to
(concurrently, from a thread pool) and the objects directory, then runs one SQLite
``BEGIN IMMEDIATE`` transaction (``synchronous=FULL``). After a power loss (not a process crash), a
snapshot that was never committed may be torn; such trial snapshots of steps after the committed one are deleted
when a run resumes (:func:`femdem_macro.rve_setup.rve_material`). ``fsync_puts=True`` restores an
fsync in every ``put``.
Expiry (``ttl_s``) is not implemented locally: trial snapshots are removed by
:meth:`collect_trials` / :meth:`delete_run`.

Trial arenas (``arena_bytes``, default 64 MiB; 0 turns them off): ``put`` copies a snapshot into
this process's arena ``arenas/<random>.arena``, a ring in a shared, reused memory mapping (see
:mod:`.arena`), instead of creating a file (82 kB after 5 ms of cache-evicting numpy work,
medians of 120 on this 2-core host shared with other jobs: 0.11-0.15 ms instead of 0.41-0.55
ms); a snapshot that does not fit (larger than the ring, ring or slot table full of live
entries) becomes a file as before. ``get``/``exists`` look at the file first, then the arenas of
every process; ``keys``/``delete`` include live arena entries; ``commit`` first writes every
snapshot it points to that lives only in an arena to its file (materializes it: about one file
put per committed key, ~+5 ms for 16 keys of 82 kB), fsyncs as above, then drops the arena
copies. So committed snapshots are always files, and the arenas hold only trial snapshots,
which, like the files of uncommitted trials, need no durability. A put checks the file and every
arena for the key under one store-wide lock (``arenas/lock``), so keys stay immutable across
processes.
"""

from __future__ import annotations

import ctypes
import errno
import fnmatch
import itertools
import os
import sqlite3
import threading
import time
import uuid
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from urllib.parse import quote, unquote

from .. import keys as K
from . import arena as A
from .arena import DEFAULT_ARENA_BYTES, DEFAULT_SLOTS, ArenaSet, key_hash
from .base import CommitError, Committed, ImmutableKeyError, SnapshotNotFound, SnapshotStore

__all__ = ["LocalStore"]

_SCHEMA = """
CREATE TABLE IF NOT EXISTS committed (run TEXT NOT NULL, gp INTEGER NOT NULL, key TEXT NOT NULL,
                                      PRIMARY KEY (run, gp));
CREATE TABLE IF NOT EXISTS runs (run TEXT PRIMARY KEY, step INTEGER NOT NULL DEFAULT -1, meta BLOB);
"""


_AT_FDCWD = -100
_RENAME_NOREPLACE = 1


def _find_renameat2():
    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):  # no such symbol (glibc < 2.28, musl, not Linux)
        return None
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    fn.restype = ctypes.c_int
    return fn


_RENAMEAT2 = _find_renameat2()


def _publish_noreplace(tmp: Path, path: Path) -> bool:
    """Give the complete file ``tmp`` the name ``path`` unless ``path`` exists, atomically.

    Returns True if ``tmp`` now is ``path`` (``tmp`` is gone), False if ``path`` already existed
    (``tmp`` is left for the caller to remove). ``renameat2(RENAME_NOREPLACE)`` where the C
    library and the file system have it, else ``link`` (fails on an existing name) + ``unlink``.
    """
    global _RENAMEAT2
    if _RENAMEAT2 is not None:
        if _RENAMEAT2(_AT_FDCWD, os.fsencode(tmp), _AT_FDCWD, os.fsencode(path), _RENAME_NOREPLACE) == 0:
            return True
        err = ctypes.get_errno()
        if err == errno.EEXIST:
            return False
        if err not in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP):
            raise OSError(err, os.strerror(err), str(path))
        _RENAMEAT2 = None  # the file system cannot: link + unlink from now on
    try:
        os.link(tmp, path)
    except FileExistsError:
        return False
    tmp.unlink()
    return True


# quote(key, safe="") of an ASCII key as one str.translate (quote loops over the bytes in Python:
# ~90 us right after a DEM call, with cold caches)
_QUOTE = {c: f"%{c:02X}" for c in range(128) if not (chr(c).isalnum() or chr(c) in "_.-~")}


def _quote(key: str) -> str:
    return key.translate(_QUOTE) if key.isascii() else quote(key, safe="")


class LocalStore(SnapshotStore):
    """Directory + SQLite snapshot store (the default; no server needed).

    Parameters
    ----------
    root : directory of the store (created if missing).
    fsync : make commits durable (fsync the committed snapshots, the directory and the index);
        disable only for throw-away benchmarks.
    fsync_puts : also fsync every snapshot in ``put`` before it becomes visible (puts then write
        files, not the arena).
    arena_bytes : size (bytes) of this process's trial arena ring; 0: no arena, every put writes
        a file (the store still reads the arenas of other processes).
    arena_slots : entries of the arena's slot table (most snapshots live at once in the arena).
    """

    def __init__(
        self,
        root: str | os.PathLike,
        *,
        fsync: bool = True,
        fsync_puts: bool = False,
        arena_bytes: int = DEFAULT_ARENA_BYTES,
        arena_slots: int = DEFAULT_SLOTS,
    ) -> None:
        self.root = Path(root)
        self.objects = self.root / "objects"
        self.objects.mkdir(parents=True, exist_ok=True)
        self.fsync = fsync
        self.fsync_puts = fsync and fsync_puts
        self.url = f"local:{self.root}"
        # temporary names: a random prefix per store object, the process id (a forked copy of the
        # object) and a counter; a uuid4 per put cost ~30 us of os.urandom right after a DEM call.
        # The file is opened with O_EXCL ("xb"), so a name clash fails instead of sharing a file.
        self._tmp_prefix = f".tmp-{uuid.uuid4().hex}-"
        self._tmp_count = itertools.count()
        self._lock = threading.Lock()
        self._pool: ThreadPoolExecutor | None = None  # fsync threads of commits
        self._pool_pid = 0
        self._db = sqlite3.connect(
            self.root / "index.sqlite", timeout=30.0, isolation_level=None, check_same_thread=False
        )
        self._open_index()
        self._arenas = ArenaSet(self.root, 0 if self.fsync_puts else arena_bytes, arena_slots)

    def _open_index(self, wait_s: float = 30.0) -> None:
        """Switch the index to WAL and create its tables. Several processes opening a new store at
        once race for the journal-mode change, which SQLite reports as 'database is locked' without
        waiting on its busy timeout: retry with backoff until ``wait_s``."""
        deadline = time.monotonic() + wait_s
        delay = 0.01
        while True:
            try:
                self._db.execute("PRAGMA journal_mode=WAL")
                self._db.execute("PRAGMA synchronous=FULL")
                self._db.executescript(_SCHEMA)
                return
            except sqlite3.OperationalError as exc:
                if "locked" not in str(exc) or time.monotonic() > deadline:
                    raise
                time.sleep(delay)
                delay = min(0.5, 2 * delay)

    # --- snapshots -------------------------------------------------------------------------------

    def _path(self, key: str) -> Path:
        if not isinstance(key, str) or not key:
            raise ValueError(f"store key must be a non-empty str, got {key!r}")
        return self.objects / _quote(key)

    def put(self, key: str, data: bytes, *, ttl_s: float | None = None) -> None:
        if not isinstance(key, str) or not key:
            raise ValueError(f"store key must be a non-empty str, got {key!r}")
        kb = key.encode()
        hb = key_hash(kb)
        arenas = self._arenas
        arenas.acquire()  # the key is checked and published under the store-wide lock
        try:
            r = arenas.try_put(kb, hb, data)
            if r == A.PUT or r == A.SAME:
                return
            if r == A.MAYBE_FILE:  # slow path: a file of the key may exist
                path = self._path(key)
                if os.path.exists(path):
                    self._check_same(key, path, data)
                    return
                got = arenas.find(key, kb, hb)
                if got is not None:
                    r = A.SAME if got[3] == bytes(data) else A.DIFFERENT
                elif arenas.put_new(kb, hb, data):
                    return
            if r == A.DIFFERENT:
                raise ImmutableKeyError(
                    f"snapshot key {key!r} already holds different bytes; snapshot keys are immutable"
                )
            if r != A.SAME:  # no room in the arena, or no arena
                arenas.note_file(hb)
                self._put_file(key, self._path(key), data)
        finally:
            arenas.release()

    def _put_file(self, key: str, path: Path, data: bytes) -> None:
        """Write ``data`` to the file of ``key`` (tmp + atomic no-replace publish)."""
        tmp = self.objects / f"{self._tmp_prefix}{os.getpid()}-{next(self._tmp_count)}"
        fh = open(tmp, "xb")  # before the try: a clash must not remove the other writer's file
        published = False
        try:
            with fh:
                fh.write(data)
                if self.fsync_puts:
                    fh.flush()
                    os.fsync(fh.fileno())
            published = _publish_noreplace(tmp, path)
            if not published:  # the key exists (a retried job): same bytes or an error
                self._check_same(key, path, data)
        finally:
            if not published:
                tmp.unlink(missing_ok=True)

    def _check_same(self, key: str, path: Path, data: bytes) -> None:
        if path.read_bytes() != bytes(data):
            raise ImmutableKeyError(f"snapshot key {key!r} already holds different bytes; snapshot keys are immutable")

    def get(self, key: str) -> bytes:
        path = self._path(key)
        try:
            return path.read_bytes()
        except FileNotFoundError:
            pass
        data = self._arenas.get(key)
        if data is not None:
            return data
        try:  # a commit may have materialized it and dropped the arena copy meanwhile
            return path.read_bytes()
        except FileNotFoundError:
            raise SnapshotNotFound(f"no snapshot under key {key!r} in {self.url}") from None

    def exists(self, key: str) -> bool:
        path = self._path(key)
        return os.path.exists(path) or self._arenas.find(key) is not None or os.path.exists(path)

    def delete(self, keys: list[str]) -> int:
        n = 0
        with self._arenas.locked():
            in_arena = self._arenas.kill(keys)
            for key in keys:
                try:
                    self._path(key).unlink()
                    n += 1
                except FileNotFoundError:
                    if key in in_arena:
                        n += 1
                in_arena.discard(key)
        return n

    def keys(self, pattern: str) -> list[str]:
        names = {unquote(e.name) for e in os.scandir(self.objects) if not e.name.startswith(".tmp-")}
        names |= self._arenas.keys()
        return sorted(k for k in names if fnmatch.fnmatchcase(k, pattern))

    # --- pointers --------------------------------------------------------------------------------

    def _fsync_path(self, path: Path) -> None:
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)

    def _materialize(self, key: str) -> bool:
        """Write the file of ``key`` if it lives only in an arena; True if it did."""
        path = self._path(key)
        if os.path.exists(path):
            return False
        data = self._arenas.get(key)
        if data is not None:
            self._put_file(key, path, data)
            return True
        if not os.path.exists(path):
            raise CommitError(f"refusing to commit missing snapshot {key!r} (deleted meanwhile)")
        return False

    def _fsync_committed(self, keys) -> None:
        """Materialize the snapshots a commit points to that live only in an arena as files
        (one after the other: from threads, the GIL makes it slower), then fsync the snapshots
        (not fsync-ed at ``put``) and the directory.

        The files are fsync-ed concurrently, from a small thread pool: the file system then
        flushes them in one or two journal commits instead of one per file (16 snapshots of 82 kB:
        58.6 ms one after the other, 3.5 ms at once, medians of 6 on this host)."""
        keys = sorted(set(keys))
        self._arenas.note_files(keys)  # files about to appear
        made = {key for key in keys if self._materialize(key)}
        if not self.fsync:
            return
        paths = [self._path(key) for key in keys if key in made or not self.fsync_puts]
        if len(paths) > 1:
            for _ in self._fsync_pool().map(self._fsync_path, paths):
                pass  # re-raises the first failed fsync
        elif paths:
            self._fsync_path(paths[0])
        self._fsync_path(self.objects)

    def _fsync_pool(self) -> ThreadPoolExecutor:
        """The store's fsync threads, created on first use (again in a forked child)."""
        if self._pool is None or self._pool_pid != os.getpid():
            self._pool = ThreadPoolExecutor(max_workers=16, thread_name_prefix="femdem-fsync")
            self._pool_pid = os.getpid()
        return self._pool

    def commit(self, run: str, pointers: Mapping[int, str], step: int) -> None:
        K.validate_run(run)
        missing = [k for k in pointers.values() if not self.exists(k)]
        if missing:
            raise CommitError(
                f"run {run!r} step {step}: refusing to commit missing snapshots "
                f"{missing[:5]}{' ...' if len(missing) > 5 else ''}"
            )
        self._fsync_committed(pointers.values())
        with self._lock:
            db = self._db
            db.execute("BEGIN IMMEDIATE")
            try:
                row = db.execute("SELECT step FROM runs WHERE run = ?", (run,)).fetchone()
                if row is not None and step < row[0]:
                    raise CommitError(f"run {run!r}: step {step} is older than the committed step {row[0]}")
                db.executemany(
                    "INSERT OR REPLACE INTO committed (run, gp, key) VALUES (?, ?, ?)",
                    [(run, int(g), k) for g, k in pointers.items()],
                )
                db.execute(
                    "INSERT INTO runs (run, step) VALUES (?, ?) ON CONFLICT(run) DO UPDATE SET step = excluded.step",
                    (run, int(step)),
                )
                db.execute("COMMIT")
            except BaseException:
                db.execute("ROLLBACK")
                raise
        with self._arenas.locked():  # the committed snapshots are files now: drop arena copies
            self._arenas.kill(pointers.values())

    def get_committed(self, run: str) -> Committed:
        with self._lock:
            db = self._db
            db.execute("BEGIN")  # one read snapshot for step and pointers
            try:
                row = db.execute("SELECT step FROM runs WHERE run = ?", (run,)).fetchone()
                rows = db.execute("SELECT gp, key FROM committed WHERE run = ?", (run,)).fetchall()
            finally:
                db.execute("COMMIT")
        return Committed(step=row[0] if row else -1, pointers={int(g): k for g, k in rows})

    def runs(self) -> list[str]:
        with self._lock:
            return [r for (r,) in self._db.execute("SELECT DISTINCT run FROM committed ORDER BY run")]

    def set_meta(self, run: str, meta: bytes) -> None:
        K.validate_run(run)
        with self._lock:
            self._db.execute(
                "INSERT INTO runs (run, meta) VALUES (?, ?) ON CONFLICT(run) DO UPDATE SET meta = excluded.meta",
                (run, bytes(meta)),
            )

    def get_meta(self, run: str) -> bytes | None:
        with self._lock:
            row = self._db.execute("SELECT meta FROM runs WHERE run = ?", (run,)).fetchone()
        return None if row is None or row[0] is None else bytes(row[0])

    def delete_run(self, run: str) -> int:
        n = self.delete(self.keys(K.run_prefix(run) + "*"))
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            self._db.execute("DELETE FROM committed WHERE run = ?", (run,))
            self._db.execute("DELETE FROM runs WHERE run = ?", (run,))
            self._db.execute("COMMIT")
        return n

    def close(self) -> None:
        self._arenas.close()
        if self._pool is not None and self._pool_pid == os.getpid():
            self._pool.shutdown(wait=True)
        self._pool = None
        with self._lock:
            self._db.close()
