"""CurveZMQ keys: files written by ``generate``, where ``resolve`` finds them, errors that name the cause."""
from __future__ import annotations

import pytest
import zmq

from femdem_protocol import curve


def test_generate_and_load_both_halves(tmp_path):
    written = curve.generate(tmp_path, clients=["client", "w2"])
    assert sorted(p.name for p in written) == ["client.key", "client.key_secret", "server.key",
                                               "server.key_secret", "w2.key", "w2.key_secret"]
    assert curve.generate(tmp_path) == []  # kept unless force
    server = curve.load(tmp_path, role="server")
    c1, c2 = curve.load(tmp_path, role="client"), curve.load(tmp_path, role="client", name="w2")
    assert server.can_serve and not server.can_connect and server.allowed == {c1.public, c2.public}
    assert c1.server_public == c2.server_public == server.server_public and c1.can_connect
    assert zmq.curve_public(c1.secret) == c1.public  # a real keypair
    assert zmq.curve_public(server.server_secret) == server.server_public
    for p in tmp_path.glob("*.key_secret"):
        assert p.stat().st_mode & 0o077 == 0


def test_resolve_precedence_and_env(tmp_path):
    curve.generate(tmp_path)
    env_dir = {curve.ENV_DIR: str(tmp_path)}
    assert curve.resolve("client", environ={}) is None                         # nothing configured
    assert curve.resolve("client", environ=env_dir).can_connect                # FEMDEM_KEYS_DIR
    assert curve.resolve("client", environ={**env_dir, curve.ENV_INSECURE: "1"}) is None
    assert curve.resolve("client", directory=tmp_path, environ={curve.ENV_INSECURE: "1"}).can_connect  # explicit wins
    assert curve.resolve("client", directory=tmp_path, insecure=True, environ={}) is None
    keys = curve.ephemeral()
    child = curve.to_env(keys)  # what LocalPool hands a worker process
    got = curve.resolve("client", environ=child)
    assert (got.server_public, got.public, got.secret) == (keys.server_public, keys.public, keys.secret)
    server_env = {"FEMDEM_CURVE_SERVER_PUBLIC": keys.server_public.decode(),
                  "FEMDEM_CURVE_SERVER_SECRET": keys.server_secret.decode(),
                  "FEMDEM_CURVE_ALLOWED": keys.public.decode()}
    assert curve.resolve("server", environ=server_env).allowed == {keys.public}
    keys2, eph = curve.resolve_broker(environ={})
    assert eph and keys2.can_serve and keys2.can_connect and keys2.allowed == {keys2.public}
    assert curve.resolve_broker(environ={curve.ENV_INSECURE: "yes"}) == (None, False)
    both, eph = curve.resolve_broker(tmp_path, environ={})
    assert not eph and both.can_serve and both.can_connect


def test_errors_name_the_variable_or_file(tmp_path):
    with pytest.raises(curve.CurveKeyError, match="FEMDEM_CURVE_SERVER_PUBLIC"):
        curve.resolve("client", environ={"FEMDEM_CURVE_SERVER_PUBLIC": "short"})
    with pytest.raises(curve.CurveKeyError, match="FEMDEM_CURVE_PUBLIC"):
        curve.resolve("client", environ={"FEMDEM_CURVE_SERVER_PUBLIC": curve.ephemeral().server_public.decode()})
    with pytest.raises(curve.CurveKeyError, match="no such key directory"):
        curve.load(tmp_path / "missing", role="client")
    curve.generate(tmp_path)
    (tmp_path / "client.key_secret").write_text("garbage\n")
    with pytest.raises(curve.CurveKeyError, match="client.key_secret"):
        curve.load(tmp_path, role="client")
    (tmp_path / "client.key").unlink()
    with pytest.raises(curve.CurveKeyError, match="no client public key"):
        curve.load(tmp_path, role="server")
