"""CurveZMQ keys and authentication of the broker port.

The broker's sockets are CURVE servers; workers and remote driver clients are CURVE clients that
must know the server's public key and hold a client keypair whose public key the broker allows
(a ZAP handler, :class:`zmq.auth.thread.ThreadAuthenticator`, checks it at every handshake).
Traffic is encrypted and a peer without an allowed key never gets past the handshake, so it can
neither receive jobs nor send a single message to the broker's loop.

Keys on disk (``femdem keys --out DIR``, z85 in the ZeroMQ certificate format that
:func:`zmq.auth.load_certificate` reads)::

    DIR/server.key          server public key            (workers and clients need it)
    DIR/server.key_secret   server keypair, mode 0600    (the broker only)
    DIR/client.key          client public key            (the broker allows every *.key but server.key)
    DIR/client.key_secret   client keypair, mode 0600    (workers, remote clients)

More client keypairs: ``femdem keys --out DIR --client NAME`` (the broker allows them after a
restart); a worker picks its own with ``--key-name NAME`` / ``FEMDEM_KEY_NAME``.

Where keys come from (:func:`resolve`): an explicit directory or ``--insecure``; else the
environment: ``FEMDEM_INSECURE=1`` (off), ``FEMDEM_KEYS_DIR`` (a directory as above), or the z85
values themselves (``FEMDEM_CURVE_SERVER_PUBLIC``, ``FEMDEM_CURVE_SERVER_SECRET``,
``FEMDEM_CURVE_PUBLIC``, ``FEMDEM_CURVE_SECRET``, ``FEMDEM_CURVE_ALLOWED`` comma-separated: how
local worker processes get the ephemeral keys of their driver, :func:`to_env`). Local modes
(``femdem run``, the embedded service, ``femdem serve`` with local workers) make ephemeral keys
(:func:`ephemeral`) when none are configured, so the port is authenticated without user action.
"""

from __future__ import annotations

import os
import threading
from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import zmq
import zmq.auth
import zmq.utils.z85

__all__ = [
    "CurveKeys",
    "PortSettingError",
    "CurveKeyError",
    "ENV_DIR",
    "ENV_INSECURE",
    "generate",
    "load",
    "ephemeral",
    "resolve",
    "resolve_broker",
    "to_env",
    "is_insecure_env",
    "secure_server",
    "secure_client",
    "release_server",
    "denied_handshakes",
]

ENV_DIR = "FEMDEM_KEYS_DIR"
ENV_INSECURE = "FEMDEM_INSECURE"
ENV_KEY_NAME = "FEMDEM_KEY_NAME"
_ENV_Z85 = {
    "server_public": "FEMDEM_CURVE_SERVER_PUBLIC",
    "server_secret": "FEMDEM_CURVE_SERVER_SECRET",
    "public": "FEMDEM_CURVE_PUBLIC",
    "secret": "FEMDEM_CURVE_SECRET",
}
_ENV_ALLOWED = "FEMDEM_CURVE_ALLOWED"


class PortSettingError(ValueError):
    """A setting of the broker port (its keys, its limits) is wrong; the message names it."""


class CurveKeyError(PortSettingError):
    """Keys missing, unreadable or malformed; the message names the file or variable."""


@dataclass(frozen=True)
class CurveKeys:
    """CURVE keys of one side (z85 bytes, 40 characters each).

    ``server_public`` always; ``server_secret`` and ``allowed`` (client public keys) on the broker;
    ``public`` and ``secret`` (this peer's own keypair) on a worker or client.
    """

    server_public: bytes
    server_secret: bytes | None = None
    public: bytes | None = None
    secret: bytes | None = None
    allowed: frozenset[bytes] = field(default_factory=frozenset)

    @property
    def can_serve(self) -> bool:
        return self.server_secret is not None

    @property
    def can_connect(self) -> bool:
        return self.public is not None and self.secret is not None


def _z85(value: str | bytes, where: str) -> bytes:
    raw = value.encode("ascii", "replace") if isinstance(value, str) else bytes(value)
    raw = raw.strip()
    try:
        if len(raw) != 40 or len(zmq.utils.z85.decode(raw)) != 32:
            raise ValueError
    except Exception:
        raise CurveKeyError(f"{where}: not a z85 CURVE key (40 characters)") from None
    return raw


def _write_secret(path: Path, banner: str, public: bytes, secret: bytes | None) -> None:
    """A ZeroMQ certificate file; written to a temporary name (mode 0600 if it holds a secret)
    and renamed, so a reader never sees half a key."""
    lines = [
        f"#   ****  {banner}  ****",
        "#   ZeroMQ CURVE certificate, written by femdem keys",
        "",
        "metadata",
        "curve",
        f'    public-key = "{public.decode()}"',
    ]
    if secret is not None:
        lines.append(f'    secret-key = "{secret.decode()}"')
    tmp = path.with_name(path.name + ".tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600 if secret is not None else 0o644)
    with os.fdopen(fd, "w", encoding="ascii") as f:
        f.write("\n".join(lines) + "\n")
    os.replace(tmp, path)


def generate(directory: str | os.PathLike, clients: Iterable[str] = ("client",), *, force: bool = False) -> list[Path]:
    """Write a server keypair (unless one exists and not ``force``) and one keypair per client
    name (same rule) into ``directory``; return the files written."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    written = []
    for name in ("server", *clients):
        if not name or "/" in name or name.startswith("."):
            raise CurveKeyError(f"key name {name!r}: letters, digits, '-' and '_' only")
        public_file, secret_file = d / f"{name}.key", d / f"{name}.key_secret"
        if secret_file.exists() and not force:
            continue
        public, secret = zmq.curve_keypair()
        _write_secret(secret_file, f"{name} keypair: keep it secret", public, secret)
        _write_secret(public_file, f"{name} public key", public, None)
        written += [public_file, secret_file]
    return written


def _load_file(path: Path, secret: bool) -> tuple[bytes, bytes | None]:
    try:
        public, sec = zmq.auth.load_certificate(path)
    except (OSError, ValueError) as exc:
        raise CurveKeyError(f"{path}: cannot read a CURVE key: {exc}") from None
    if secret and sec is None:
        raise CurveKeyError(f"{path}: holds no secret key")
    return _z85(public, str(path)), (_z85(sec, str(path)) if sec is not None else None)


def load(directory: str | os.PathLike, *, role: str, name: str = "client") -> CurveKeys:
    """Keys of ``role`` (``"server"``: the broker; ``"client"``: a worker or client named ``name``)
    from a directory written by :func:`generate`."""
    d = Path(directory)
    if not d.is_dir():
        raise CurveKeyError(f"{d}: no such key directory (create it with: femdem keys --out {d})")
    if role == "server":
        public, secret = _load_file(d / "server.key_secret", secret=True)
        allowed = frozenset(_load_file(p, secret=False)[0] for p in sorted(d.glob("*.key")) if p.name != "server.key")
        if not allowed:
            raise CurveKeyError(f"{d}: no client public key (*.key besides server.key) to allow")
        return CurveKeys(public, secret, allowed=allowed)
    server_public, _ = _load_file(d / "server.key", secret=False)
    public, secret = _load_file(d / f"{name}.key_secret", secret=True)
    return CurveKeys(server_public, public=public, secret=secret)


def ephemeral() -> CurveKeys:
    """Fresh in-memory keys for a local mode: a server keypair, one client keypair it allows.
    The same object serves both sides (the broker uses the server half, workers the client half)."""
    sp, ss = zmq.curve_keypair()
    cp, cs = zmq.curve_keypair()
    return CurveKeys(sp, ss, cp, cs, frozenset({cp}))


def to_env(keys: CurveKeys) -> dict[str, str]:
    """Environment variables handing the client half of ``keys`` to a child process."""
    public, secret = keys.public, keys.secret
    if public is None or secret is None:  # not keys.can_connect
        raise CurveKeyError("these keys hold no client keypair to hand to a worker")
    return {
        _ENV_Z85["server_public"]: keys.server_public.decode(),
        _ENV_Z85["public"]: public.decode(),
        _ENV_Z85["secret"]: secret.decode(),
    }


def is_insecure_env(environ: Mapping[str, str] | None = None) -> bool:
    """True if ``FEMDEM_INSECURE`` asks for no CURVE (1, true, yes)."""
    env = os.environ if environ is None else environ
    return env.get(ENV_INSECURE, "").strip().lower() in ("1", "true", "yes")


def resolve(
    role: str,
    *,
    directory: str | os.PathLike | None = None,
    insecure: bool = False,
    name: str | None = None,
    environ: Mapping[str, str] | None = None,
) -> CurveKeys | None:
    """The keys of ``role`` from an explicit ``directory``, else the environment (see the module
    docstring); ``None`` if security is off (``insecure`` / ``FEMDEM_INSECURE``) or no key is
    configured (the caller decides: make ephemeral keys, refuse to start, or warn)."""
    env = os.environ if environ is None else environ
    if insecure:
        return None
    name = name or env.get(ENV_KEY_NAME, "") or "client"
    if directory:
        return load(directory, role=role, name=name)
    if is_insecure_env(env):
        return None
    if env.get(ENV_DIR):
        return load(env[ENV_DIR], role=role, name=name)
    values = {k: env.get(v, "") for k, v in _ENV_Z85.items()}
    if not values["server_public"]:
        return None
    server_public = _z85(values["server_public"], _ENV_Z85["server_public"])
    z = {k: (_z85(v, _ENV_Z85[k]) if v else None) for k, v in values.items() if k != "server_public"}
    if role == "server":
        if z["server_secret"] is None or not env.get(_ENV_ALLOWED):
            raise CurveKeyError(f"a broker needs {_ENV_Z85['server_secret']} and {_ENV_ALLOWED} (or {ENV_DIR})")
        allowed = frozenset(_z85(k, _ENV_ALLOWED) for k in env[_ENV_ALLOWED].split(",") if k.strip())
        return CurveKeys(server_public, z["server_secret"], allowed=allowed)
    if z["public"] is None or z["secret"] is None:
        raise CurveKeyError(
            f"a worker needs {_ENV_Z85['public']} and {_ENV_Z85['secret']} besides "
            f"{_ENV_Z85['server_public']} (or {ENV_DIR})"
        )
    return CurveKeys(server_public, public=z["public"], secret=z["secret"])


def resolve_broker(
    directory: str | os.PathLike | None = None, *, insecure: bool = False, environ: Mapping[str, str] | None = None
) -> tuple[CurveKeys | None, bool]:
    """Keys of a broker that may start local workers: ``(keys, ephemeral)``. The configured keys
    (as :func:`resolve`, plus the client keypair of the same source for the local workers when it
    has one), else fresh :func:`ephemeral` keys (``ephemeral`` True: no remote peer can know them);
    ``(None, False)`` if security is off."""
    import dataclasses

    server = resolve("server", directory=directory, insecure=insecure, environ=environ)
    if server is None:
        if insecure or is_insecure_env(environ):
            return None, False
        return ephemeral(), True
    try:
        client = resolve("client", directory=directory, environ=environ)
    except CurveKeyError:
        client = None
    if client is not None:
        server = dataclasses.replace(server, public=client.public, secret=client.secret)
    return server, False


# --- ZAP: one authenticator per context, one domain per broker ---------------------------------------


class _Allowed:
    """ZAP credentials provider: the allowed client keys of each domain; counts denials."""

    def __init__(self) -> None:
        self.domains: dict[str, frozenset[bytes]] = {}
        self.denied: Counter = Counter()

    def callback(self, domain: str, key: bytes) -> bool:
        ok = key in self.domains.get(domain, ())
        if not ok:
            self.denied[domain] += 1
        return ok


_lock = threading.Lock()
_auth: dict[int, tuple[zmq.Context, zmq.auth.thread.ThreadAuthenticator, _Allowed]] = {}


def secure_server(sock: zmq.Socket, keys: CurveKeys, domain: str) -> None:
    """Make ``sock`` (before bind) a CURVE server whose clients must hold a key in
    ``keys.allowed``, checked by the context's ZAP authenticator under ``domain``."""
    from zmq.auth.thread import ThreadAuthenticator

    if not keys.can_serve:
        raise CurveKeyError("these keys hold no server secret key: they cannot serve")
    ctx = sock.context
    with _lock:
        entry = _auth.get(id(ctx))
        if entry is None:
            auth = ThreadAuthenticator(ctx)
            auth.start()
            entry = _auth[id(ctx)] = (ctx, auth, _Allowed())
        _, auth, allowed = entry
        allowed.domains[domain] = frozenset(keys.allowed)
        auth.configure_curve_callback(domain, allowed)
    sock.setsockopt(zmq.ZAP_DOMAIN, domain.encode())
    sock.curve_secretkey = keys.server_secret
    sock.curve_publickey = keys.server_public
    sock.curve_server = True


def release_server(ctx: zmq.Context, domain: str) -> None:
    """Forget ``domain`` (a handshake under it is refused from now on). The context's
    authenticator keeps running (a daemon thread): libzmq unbinds its ``inproc://zeromq.zap.01``
    asynchronously, so a stopped one could not be replaced at once by the next broker's."""
    with _lock:
        entry = _auth.get(id(ctx))
        if entry is None:
            return
        _, auth, allowed = entry
        allowed.domains.pop(domain, None)
        auth.credentials_providers.pop(domain, None)


def denied_handshakes(ctx: zmq.Context, domain: str) -> int:
    """Handshakes refused so far under ``domain`` (unknown client key)."""
    with _lock:
        entry = _auth.get(id(ctx))
        return entry[2].denied[domain] if entry is not None else 0


def secure_client(sock: zmq.Socket, keys: CurveKeys) -> None:
    """Make ``sock`` (before connect) a CURVE client of the server ``keys.server_public``."""
    if not keys.can_connect:
        raise CurveKeyError("these keys hold no client keypair: they cannot connect")
    sock.curve_serverkey = keys.server_public
    sock.curve_publickey = keys.public
    sock.curve_secretkey = keys.secret
