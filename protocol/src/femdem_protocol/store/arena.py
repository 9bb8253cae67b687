"""Trial arenas of :class:`~femdem_protocol.store.local_store.LocalStore`: snapshots in reused shared memory.

A ``put`` of a trial snapshot right after a DEM call costs ~200-400 us as a new file (a fresh
inode, fresh page-cache pages, a rename) and ~10-30 us as a copy into memory that is already
faulted in (with the lock, the checks and cold caches ~0.1 ms in all, see ``LocalStore``). Trial
snapshots need no durability (only what a commit points to does, and ``commit`` writes those to
files first), so each writing process puts them into its own *arena*: a regular, sparse file
``<root>/arenas/<random>.arena`` mapped ``MAP_SHARED``, used as a ring. Any process of the store can
read every arena; only the process that created one writes new entries into it.

Layout of an arena file (little endian)::

    [0, 4096)        header: int64 magic, version, owner pid, owner open, n_slots, table offset,
                     ring offset, ring size (bytes)
    table            slot table as 5 columns of n_slots 8-byte words: gen, hash, off, length, klen
    ring             slot i: key bytes (klen) then data (length) at ring[off:]

``gen`` = ``seq << 2 | state`` with state FREE / WRITING / LIVE / DEAD, one aligned 8-byte word, so
a reader sees the state and the generation together. The writer fills a non-live slot as
``gen = (seq+1) WRITING``, copies key + data into a ring region that overlaps no LIVE entry, sets
off/length/klen/hash and publishes ``gen = (seq+1) LIVE``. A reader takes a LIVE entry whose hash
matches, copies key and data, and accepts them only if ``gen`` is unchanged afterwards: a slot or
a region can only be reused after the entry stopped being LIVE, which changes its ``gen``, so a
reader gets the right bytes or nothing (word-sized stores and loads in program order: x86-64 TSO).
A process killed mid-put leaves a WRITING slot, which no reader accepts. Deleting sets DEAD and
zeroes the hash, so a lookup (``mmap.find`` of the 8 hash bytes in the hash column) meets only
live entries, or the one being written.

Every change of arena state (put, delete, creating or removing an arena) runs under one
store-wide ``flock`` on ``<root>/arenas/lock``. That keeps
snapshot keys immutable across processes (a put checks the file and every arena for the key
before it publishes) and makes deleting (LIVE -> DEAD, by any process) safe against the
writer's reuse. ``lock`` also holds a counter bumped whenever an arena file appears or goes, so a
process re-lists the directory only when the set changed. Readers take no lock.
"""

from __future__ import annotations

import fcntl
import hashlib
import mmap
import os
import platform
import threading
import uuid
import weakref
from collections import deque
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from urllib.parse import unquote

__all__ = ["ArenaSet", "DEFAULT_ARENA_BYTES"]

#: ring size of a process's arena (sparse: pages fault once, then are reused); 0 (every put a file)
#: off x86-64, whose store ordering the lock-free read relies on
DEFAULT_ARENA_BYTES = 64 << 20 if platform.machine().lower() in ("x86_64", "amd64") else 0
DEFAULT_SLOTS = 1024

_MAGIC = int.from_bytes(b"FDMARENA", "little")
_VERSION = 1
_HEADER = 4096
_PAGE = 4096
_ALIGN = 64
FREE, WRITING, LIVE, DEAD = 0, 1, 2, 3
PUT, MAYBE_FILE, SAME, DIFFERENT, NO_ROOM = range(5)  # results of ArenaSet.try_put
_COLUMNS = ("gen", "hash", "off", "length", "klen")  # one contiguous 8-byte column each
_NO_HASH = bytes(8)
# the lock file: [0, 16) arena-list version and "file filter filled"; then the file Bloom filter
# (2**23 bits, 2 probes) and the live-entry counts (2**16 uint16 buckets)
_BLOOM_OFF, _BLOOM_BYTES, _BLOOM_MASK = 4096, 1 << 20, (1 << 23) - 1
_COUNT_OFF, _N_BUCKETS = 4096 + (1 << 20), 1 << 16
_LOCK_SIZE = _COUNT_OFF + 2 * _N_BUCKETS
# header words
_H_MAGIC, _H_VERSION, _H_PID, _H_OPEN, _H_NSLOTS, _H_TABLE, _H_RING, _H_RSIZE = range(8)


def key_hash(kb: bytes) -> bytes:
    """64-bit hash of the encoded key (blake2b, 8-byte digest; never all zero, which marks an
    empty slot)."""
    h = hashlib.blake2b(kb, digest_size=8).digest()
    return h if h != _NO_HASH else b"\x01" + h[1:]


def _round_up(n: int, to: int) -> int:
    return (n + to - 1) // to * to


def _pid_alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class Arena:
    """One arena file mapped into this process (as its writer, or to read and delete entries).

    The hot paths use plain ``memoryview`` item access and ``mmap.find`` (no numpy): right after a
    DEM call every distinct code path runs from cold caches, and a few numpy calls cost more than
    the copy of the snapshot."""

    def __init__(self, path: Path, mm: mmap.mmap) -> None:
        self.path = path
        self.mm = mm
        mv = memoryview(mm)
        self.hdr = mv[:64].cast("q")
        if self.hdr[_H_MAGIC] != _MAGIC or self.hdr[_H_VERSION] != _VERSION:
            raise ValueError(f"{path}: not a femdem trial arena (magic/version)")
        n, toff = self.hdr[_H_NSLOTS], self.hdr[_H_TABLE]
        self.n_slots = n
        self.ring_off, self.ring_size = self.hdr[_H_RING], self.hdr[_H_RSIZE]
        cols = [mv[toff + 8 * n * c : toff + 8 * n * (c + 1)] for c in range(len(_COLUMNS))]
        self.gen = cols[0].cast("Q")
        self.hash_lo, self.hash_hi = toff + 8 * n, toff + 16 * n  # byte range of the hash column
        self.off, self.length, self.klen = (c.cast("q") for c in cols[2:])
        # writer state (used by the owner only): free slots, own entries (slot, gen, start, end)
        # in ring order from ``head`` on
        self.head = 0
        self.free = list(range(n - 1, -1, -1))
        self.entries: deque[tuple[int, int, int, int]] = deque()

    # --- creation / opening ---------------------------------------------------------------------

    @classmethod
    def create(cls, directory: Path, ring_bytes: int, n_slots: int) -> Arena:
        """Create a new arena owned by this process (call under the store lock)."""
        name = uuid.uuid4().hex
        tmp, path = directory / f".{name}.tmp", directory / f"{name}.arena"
        toff = _HEADER
        roff = _round_up(toff + n_slots * 8 * len(_COLUMNS), _PAGE)
        rsize = _round_up(ring_bytes, _PAGE)
        fd = os.open(tmp, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
        try:
            os.ftruncate(fd, roff + rsize)  # sparse: pages are allocated when first written
            mm = mmap.mmap(fd, roff + rsize, mmap.MAP_SHARED, mmap.PROT_READ | mmap.PROT_WRITE)
            hdr = memoryview(mm)[:64].cast("q")
            hdr[_H_VERSION], hdr[_H_PID], hdr[_H_OPEN] = _VERSION, os.getpid(), 1
            hdr[_H_NSLOTS], hdr[_H_TABLE], hdr[_H_RING], hdr[_H_RSIZE] = n_slots, toff, roff, rsize
            hdr[_H_MAGIC] = _MAGIC
            hdr.release()
            os.rename(tmp, path)
        except BaseException:
            os.unlink(tmp)
            raise
        finally:
            os.close(fd)  # the mapping keeps its own descriptor
        return cls(path, mm)

    @classmethod
    def open(cls, path: Path) -> Arena | None:
        """Map an existing arena; None if it vanished or is not an arena."""
        try:
            fd = os.open(path, os.O_RDWR)
        except FileNotFoundError:
            return None
        try:
            size = os.fstat(fd).st_size
            mm = mmap.mmap(fd, size, mmap.MAP_SHARED, mmap.PROT_READ | mmap.PROT_WRITE)
            return cls(path, mm)
        except (ValueError, OSError):
            return None
        finally:
            os.close(fd)

    # --- reading --------------------------------------------------------------------------------

    def _copy(self, start: int, n: int) -> bytes:
        return self.mm[start : start + n]

    def _read(self, i: int, kb: bytes | None) -> tuple[int, bytes, bytes] | None:
        """(gen, key bytes, data) of slot ``i`` if it is LIVE and stays so while copied (and its
        key is ``kb``, when given); else None."""
        g = self.gen[i]
        if g & 3 != LIVE:
            return None
        off, klen, n = self.off[i], self.klen[i], self.length[i]
        if off < 0 or klen < 0 or n < 0 or off + klen + n > self.ring_size:
            return None  # torn fields of a slot being reused: its gen has changed
        start = self.ring_off + off
        key = self._copy(start, klen)
        if kb is not None and key != kb:
            return None
        data = self._copy(start + klen, n)
        if self.gen[i] != g:  # reused or deleted meanwhile: the copy may be wrong
            return None
        return g, key, data

    def find(self, kb: bytes, hb: bytes) -> tuple[int, int, bytes] | None:
        """(slot, gen, data) of the live entry of ``kb`` (hash ``hb``), or None."""
        lo, hi, mm = self.hash_lo, self.hash_hi, self.mm
        pos = lo
        while True:
            p = mm.find(hb, pos, hi)
            if p < 0:
                return None
            if (p - lo) & 7:  # a match straddling two hashes
                pos = p + 1
                continue
            got = self._read((p - lo) >> 3, kb)
            if got is not None:
                return (p - lo) >> 3, got[0], got[2]
            pos = p + 8

    def live_slots(self) -> list[int]:
        return [i for i, g in enumerate(self.gen.tolist()) if g & 3 == LIVE]

    def live_keys(self) -> Iterator[bytes]:
        for i in self.live_slots():
            got = self._read(i, None)
            if got is not None:
                yield got[1]

    # --- writing (owner only, under the store lock) ---------------------------------------------

    def _publish(self, i: int, g: int) -> None:
        self.gen[i] = g

    def _alive(self, e: tuple[int, int, int, int]) -> bool:
        return self.gen[e[0]] == e[1]

    def _reclaim(self) -> None:
        """Free the slots of own entries that were deleted (by any process)."""
        keep: deque[tuple[int, int, int, int]] = deque()
        for e in self.entries:
            if self._alive(e):
                keep.append(e)
            else:
                self.free.append(e[0])
        self.entries = keep

    def _alloc(self, need: int) -> int | None:
        """Ring offset of ``need`` bytes that overlap no live entry, or None. Own entries are kept
        in ring order starting at ``head``; a live one in the way is stepped over (it moves to
        the back), a deleted one is dropped."""
        ents, size, head = self.entries, self.ring_size, self.head
        try:
            for _ in range(8):
                if head + need > size:  # wrap: the entries between head and the end go to the back
                    for _ in range(len(ents)):
                        if ents[0][2] < head:
                            break
                        e = ents.popleft()
                        if self._alive(e):
                            ents.append(e)
                        else:
                            self.free.append(e[0])
                    head = 0
                while ents and head <= ents[0][2] < head + need:
                    e = ents.popleft()
                    if self._alive(e):  # live data in the way: never overwrite it
                        ents.append(e)
                        head = e[3]
                        break
                    self.free.append(e[0])
                else:
                    return head
            return None
        finally:
            self.head = head

    def put(self, kb: bytes, hb: bytes, data) -> bool:
        """Write a new entry; False (nothing written) if the ring or the table has no room."""
        klen, n = len(kb), len(data)
        need = _round_up(klen + n, _ALIGN)
        if need > self.ring_size:
            return False
        if not self.free:
            self._reclaim()
            if not self.free:
                return False
        pos = self._alloc(need)
        if pos is None or not self.free:
            return False
        i = self.free.pop()
        g = ((self.gen[i] >> 2) + 1) << 2
        self.gen[i] = g | WRITING
        start = self.ring_off + pos
        mm = self.mm
        mm[start : start + klen] = kb
        mm[start + klen : start + klen + n] = data
        self.off[i], self.klen[i], self.length[i] = pos, klen, n
        h = self.hash_lo + 8 * i
        mm[h : h + 8] = hb
        self._publish(i, g | LIVE)
        self.entries.append((i, g | LIVE, pos, pos + need))
        self.head = pos + need
        return True

    # --- deleting / owner state (under the store lock) ------------------------------------------

    def kill(self, i: int, g: int) -> bool:
        """Mark slot ``i`` DEAD if it still holds generation ``g`` (LIVE)."""
        if self.gen[i] != g or g & 3 != LIVE:
            return False
        self.gen[i] = (g & ~3) | DEAD
        h = self.hash_lo + 8 * i
        self.mm[h : h + 8] = _NO_HASH
        return True

    def has_live(self) -> bool:
        return any(g & 3 == LIVE for g in self.gen.tolist())

    def abandoned(self) -> bool:
        """The owner closed the arena or died."""
        return not self.hdr[_H_OPEN] or not _pid_alive(self.hdr[_H_PID])

    def set_closed(self) -> None:
        self.hdr[_H_OPEN] = 0


_ALL_SETS: weakref.WeakSet[ArenaSet] = weakref.WeakSet()


def _after_fork_in_child() -> None:
    for s in list(_ALL_SETS):
        s._forked = True


os.register_at_fork(after_in_child=_after_fork_in_child)


class ArenaSet:
    """The arenas of one store directory as seen by one process: its own (written lazily, on the
    first put) and everybody's (read, searched, deleted from).

    ``<root>/arenas/lock`` is the store-wide lock and holds, besides the arena-list counter, two
    hash filters that spare a put the look-ups that run slowly from cold caches: a Bloom filter
    of every key ever written as a file (no bit set: no file, no ``stat``) and a count of LIVE
    arena entries per hash bucket (zero: no arena holds the key, no search). Both are changed
    only under the lock, before the file or entry appears; a deleted file leaves its bits and a
    writer killed mid-put its count (false positives only cost the exact look-up).

    ``ring_bytes=0``: this process writes no arena (but still reads the others and takes the
    store lock, so keys stay immutable across processes).
    """

    def __init__(self, root: Path, ring_bytes: int = DEFAULT_ARENA_BYTES, n_slots: int = DEFAULT_SLOTS) -> None:
        if ring_bytes < 0:
            raise ValueError(f"arena_bytes must be >= 0, got {ring_bytes}")
        if n_slots < 1:
            raise ValueError(f"arena_slots must be >= 1, got {n_slots}")
        self.objects = Path(root) / "objects"
        self.dir = Path(root) / "arenas"
        self.dir.mkdir(parents=True, exist_ok=True)
        self.ring_bytes, self.n_slots = int(ring_bytes), int(n_slots)
        self.known: dict[str, Arena] = {}
        self.known_version = -1
        self.closed = False
        self._open_lock()
        _ALL_SETS.add(self)

    def _open_lock(self) -> None:
        """(Re)open the lock file: also after a fork, since flock belongs to an open file
        description, which a forked child shares with its parent."""
        self._forked = False
        self._tlock = threading.RLock()
        self.own: Arena | None = None
        self._lfd = os.open(self.dir / "lock", os.O_RDWR | os.O_CREAT, 0o644)
        if os.fstat(self._lfd).st_size < _LOCK_SIZE:
            os.ftruncate(self._lfd, _LOCK_SIZE)  # only extends with zeros: a concurrent opener loses nothing
        self._lmm = mmap.mmap(self._lfd, _LOCK_SIZE, mmap.MAP_SHARED, mmap.PROT_READ | mmap.PROT_WRITE)
        mv = memoryview(self._lmm)
        self._hdr = mv[:16].cast("Q")  # arena-list version, "file filter filled"
        self._bloom = mv[_BLOOM_OFF : _BLOOM_OFF + _BLOOM_BYTES]
        self._counts = mv[_COUNT_OFF : _COUNT_OFF + 2 * _N_BUCKETS].cast("H")
        if not self._hdr[1]:
            with self.locked():  # a store from before the filter: enter its existing files once
                if not self._hdr[1]:
                    for e in os.scandir(self.objects):
                        if not e.name.startswith(".tmp-"):
                            self.note_file(key_hash(unquote(e.name).encode()))
                    self._hdr[1] = 1

    def acquire(self) -> None:
        """Take the store-wide arena lock (threads of this process and other processes)."""
        if self._forked:  # a forked child writes its own arena and needs its own lock
            self._open_lock()
        self._tlock.acquire()
        try:
            fcntl.flock(self._lfd, fcntl.LOCK_EX)
        except BaseException:
            self._tlock.release()
            raise

    def release(self) -> None:
        fcntl.flock(self._lfd, fcntl.LOCK_UN)
        self._tlock.release()

    @contextmanager
    def locked(self):
        self.acquire()
        try:
            yield
        finally:
            self.release()

    # --- filters --------------------------------------------------------------------------------

    def note_file(self, hb: bytes) -> None:
        """Enter a key of hash ``hb`` that is about to become a file (under the lock)."""
        h = int.from_bytes(hb, "little")
        bloom = self._bloom
        for b in (h & _BLOOM_MASK, (h >> 23) & _BLOOM_MASK):
            bloom[b >> 3] |= 1 << (b & 7)

    def note_files(self, keys: Iterable[str]) -> None:
        with self.locked():
            for key in keys:
                self.note_file(key_hash(key.encode()))

    def arena_maybe(self, hb: bytes) -> bool:
        """False if no arena holds a live entry of a key of hash ``hb``."""
        return self._counts[int.from_bytes(hb, "little") >> 48] != 0

    def _count(self, hb: bytes, d: int) -> None:
        b = int.from_bytes(hb, "little") >> 48
        c = self._counts[b]
        if c != 0xFFFF:  # saturated counts stay (only makes look-ups exact)
            self._counts[b] = max(0, c + d)

    # --- discovery ------------------------------------------------------------------------------

    def refresh(self) -> bool:
        """Re-list ``arenas/`` if an arena appeared or went since the last listing; True if so."""
        v = self._hdr[0]
        if v == self.known_version:
            return False
        known = dict(self.known)
        names = {e.name for e in os.scandir(self.dir) if e.name.endswith(".arena")}
        for name in list(known):
            if name not in names:
                del known[name]
        for name in names - known.keys():
            a = Arena.open(self.dir / name)
            if a is not None:
                known[name] = a
        self.known, self.known_version = known, v  # one assignment: readers iterate either dict
        return True

    def _bump(self) -> None:
        self._hdr[0] += 1

    # --- operations -----------------------------------------------------------------------------

    def find(self, key: str, kb: bytes | None = None, hb: bytes | None = None) -> tuple[Arena, int, int, bytes] | None:
        """(arena, slot, gen, data) of a live entry of ``key`` in any arena, or None."""
        if kb is None or hb is None:  # callers give both or neither
            kb = key.encode()
            hb = key_hash(kb)
        if not self.arena_maybe(hb):
            return None
        for again in (False, True):
            for a in list(self.known.values()):
                got = a.find(kb, hb)
                if got is not None:
                    return (a, *got)
            if again or not self.refresh():
                return None
        return None

    def find_all(self, key: str) -> list[tuple[Arena, int, int]]:
        """Every live (arena, slot, gen) of ``key`` (call after :meth:`refresh`)."""
        kb = key.encode()
        hb = key_hash(kb)
        out = []
        if self.arena_maybe(hb):
            for a in self.known.values():
                got = a.find(kb, hb)
                if got is not None:
                    out.append((a, got[0], got[1]))
        return out

    def get(self, key: str) -> bytes | None:
        got = self.find(key)
        return None if got is None else got[3]

    def _create_own(self) -> Arena | None:
        """Create this process's arena on its first put (under :meth:`locked`); None if it writes
        none (``ring_bytes`` 0, or closed)."""
        if self.ring_bytes == 0 or self.closed:
            return None
        own = self.own = Arena.create(self.dir, self.ring_bytes, self.n_slots)
        self.known[own.path.name] = own
        self._bump()
        return own

    def put_new(self, kb: bytes, hb: bytes, data) -> bool:
        """Put the key ``kb`` (checked absent by the caller, under :meth:`locked`) into this
        process's arena; False if it does not fit (the caller writes a file instead)."""
        own = self.own or self._create_own()
        if own is None:
            return False
        self._count(hb, +1)  # before the entry is visible
        if own.put(kb, hb, data):
            return True
        self._count(hb, -1)
        return False

    def try_put(self, kb: bytes, hb: bytes, data) -> int:
        """The hot path of ``LocalStore.put`` (under :meth:`locked`), in one function (from cold
        caches every further call costs): ``PUT`` (now in the own arena), ``MAYBE_FILE`` (a file
        of the key may exist: check it), ``SAME`` (an arena holds the key with these bytes),
        ``NO_ROOM`` (write a file); raises nothing itself, the caller raises on ``DIFFERENT``."""
        h = int.from_bytes(hb, "little")
        bloom = self._bloom
        b1, b2 = h & _BLOOM_MASK, (h >> 23) & _BLOOM_MASK
        if bloom[b1 >> 3] & (1 << (b1 & 7)) and bloom[b2 >> 3] & (1 << (b2 & 7)):
            return MAYBE_FILE
        counts, b = self._counts, h >> 48
        if counts[b]:
            got = self.find("", kb, hb)
            if got is not None:
                return SAME if got[3] == data else DIFFERENT
        own = self.own or self._create_own()
        if own is None:
            return NO_ROOM
        c = counts[b]
        if c != 0xFFFF:
            counts[b] = c + 1  # before the entry is visible
        if own.put(kb, hb, data):
            return PUT
        self._count(hb, -1)
        return NO_ROOM

    def keys(self) -> set[str]:
        self.refresh()
        out: set[str] = set()
        for a in list(self.known.values()):
            out.update(kb.decode() for kb in a.live_keys())
        return out

    def kill(self, keys: Iterable[str]) -> set[str]:
        """Mark every live entry of ``keys`` DEAD (any process; under :meth:`locked`); return the
        keys that had one. Then remove abandoned arenas without live entries."""
        self.refresh()
        hit = set()
        for key in keys:
            for a, i, g in self.find_all(key):
                if a.kill(i, g):
                    self._count(key_hash(key.encode()), -1)
                    hit.add(key)
        self.sweep()
        return hit

    def sweep(self) -> int:
        """Unlink the arena files of other owners that closed or died and hold no live entry
        (under :meth:`locked`); return how many."""
        n = 0
        for name, a in list(self.known.items()):
            if a is self.own or a.has_live() or not a.abandoned():
                continue
            try:
                os.unlink(a.path)
                n += 1
            except FileNotFoundError:
                pass
            self.known.pop(name, None)
        if n:
            self._bump()
        return n

    def close(self) -> None:
        """Stop writing: unlink the own arena if nothing in it is live, else mark it closed (a
        later delete/collect by any process removes it once its entries are dead)."""
        if self.closed:
            return
        with self.locked():
            own = self.own
            if own is not None and own.path.exists():
                own.set_closed()
                if not own.has_live():
                    os.unlink(own.path)
                    self.known.pop(own.path.name, None)
                    self._bump()
            self.own = None
            self.closed = True
            self.known, self.known_version = {}, -1  # unmapped once unreferenced
