"""The online twin's OPC UA server (asyncua): one object per axis with the twin's latest results.

Two modes. Plain (no certificate): security policy None and anonymous sessions only, for a bench or a
trusted segment; no user name is ever offered over it. Secure (``--opcua-certificate`` and ``--opcua-key``):
only the Basic256Sha256 policies, Sign and SignAndEncrypt, with the server's certificate and private key read
from files, and sessions only for the users of a users file (``--opcua-users``), their passwords sent over the
encrypted channel and checked against PBKDF2-SHA256 hashes; no anonymous session.

The frame loop never waits for the server, and does not share an interpreter with it: the server runs in a
process of its own, :meth:`OpcUaPublisher.publish` writes the row's values into shared memory, and the server
process copies the latest into its address space every ``period_s`` (asyncua's node writes made from the frame
loop doubled its 99th percentile; a thread of the same process still competed for the interpreter's lock).
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
from dataclasses import dataclass
from pathlib import Path

from ..errors import InputError

#: PBKDF2-SHA256 iterations of a new password hash (a users file may name others)
HASH_ITERATIONS = 200_000
FIELDS = (("Energy_J", "energy_j"), ("Power_W", "dc_power_w"), ("Current_A", "current_a"),
          ("Residual_A", "residual_a"), ("Score", "score"), ("Anomaly", "anomaly"),
          ("WindingTemperature_C", "winding_temperature_c"))


def password_hash(password: str, salt: bytes | None = None, iterations: int = HASH_ITERATIONS) -> str:
    """The users file's form of a password: ``pbkdf2_sha256$<iterations>$<salt hex>$<hash hex>``."""
    salt = secrets.token_bytes(16) if salt is None else salt
    digest = hashlib.pbkdf2_hmac("sha256", password.encode(), salt, iterations)
    return f"pbkdf2_sha256${iterations}${salt.hex()}${digest.hex()}"


def _verify(password: str, stored: str) -> bool:
    _, iterations, salt, digest = stored.split("$")
    computed = hashlib.pbkdf2_hmac("sha256", password.encode(), bytes.fromhex(salt), int(iterations))
    return hmac.compare_digest(computed.hex(), digest)


def read_users(path: Path) -> dict[str, str]:
    """A users file: TOML ``[users]`` with ``name = "pbkdf2_sha256$..."`` per user (see :func:`password_hash`)."""
    import re

    from ..model.schema import read_toml
    document = read_toml(Path(path))
    users = document.get("users")
    if not isinstance(users, dict) or not users:
        raise InputError(str(path), "users", "missing; allowed: a [users] table, name = \"pbkdf2_sha256$...\" per user "
                         "(python -m energyopt.online.opcua hash makes one)")
    for name, stored in users.items():
        if not re.fullmatch(r"[A-Za-z0-9_.@-]{1,64}", name):
            raise InputError(str(path), f"users.{name[:40]}", "allowed: a user name of letters, digits, _.@- (1-64)")
        if not isinstance(stored, str) or not re.fullmatch(r"pbkdf2_sha256\$\d{4,7}\$[0-9a-f]{16,128}\$[0-9a-f]{64}",
                                                          stored):
            raise InputError(str(path), f"users.{name}", "allowed: a password hash pbkdf2_sha256$<iterations>$<salt "
                             "hex>$<hash hex> (python -m energyopt.online.opcua hash makes one), never a password")
    return dict(users)


@dataclass(frozen=True)
class OpcUaSecurity:
    """The secure mode's files: the server's certificate (DER or PEM) and private key (PEM), and the users."""

    certificate: Path
    private_key: Path
    users: dict[str, str]


class _Users:
    """asyncua's user manager for the secure mode: a session only for a user of the file with its password."""

    def __init__(self, users: dict[str, str]):
        self.users = users

    def get_user(self, iserver, username=None, password=None, certificate=None):
        from asyncua.crypto.permission_rules import User, UserRole
        stored = self.users.get(username or "")
        if stored is None or password is None or not _verify(password, stored):
            return None
        return User(role=UserRole.User)


def _serve(endpoint: str, axes: list[str], security: OpcUaSecurity | None, period_s: float, shared, stop,
           started, failure) -> None:
    """The server process: builds the address space, then every ``period_s`` copies the latest values from
    ``shared`` (a sequence lock: an even counter before and after the values means a whole row) into it."""
    import signal

    from asyncua import ua
    from asyncua.sync import Server
    import logging
    import os
    signal.signal(signal.SIGINT, signal.SIG_IGN)      # the twin decides when its server stops
    logging.getLogger("asyncua").setLevel(logging.CRITICAL)   # its failures reach the twin's message instead
    server = Server()
    server.set_endpoint(endpoint)
    server.set_server_name("energyopt online twin")
    server.set_application_uri(APPLICATION_URI)
    if security is None:
        server.set_security_policy([ua.SecurityPolicyType.NoSecurity])
        server.set_identity_tokens([ua.AnonymousIdentityToken])
    else:
        server.set_security_policy([ua.SecurityPolicyType.Basic256Sha256_SignAndEncrypt,
                                    ua.SecurityPolicyType.Basic256Sha256_Sign])
        server.load_certificate(str(security.certificate))
        server.load_private_key(str(security.private_key))
        server.set_identity_tokens([ua.UserNameIdentityToken])
        server.aio_obj.iserver.set_user_manager(_Users(security.users))
    ns = server.register_namespace("urn:energyopt:online")
    root = server.nodes.objects.add_object(ns, "energyopt")
    nodes = []
    for a in axes:
        obj = root.add_object(ns, a)
        nodes += [(obj.add_variable(ns, name, False if key == "anomaly" else 0.0), key == "anomaly")
                  for name, key in FIELDS]
    frames = root.add_variable(ns, "Frames", 0)
    try:
        server.start()
    except Exception as exc:                          # the address or the port: said by the parent, no traceback
        failure.value = (f"{type(exc).__name__}: {exc}".splitlines() or [""])[0][:250].encode()
        return
    started.set()
    written, parent = 0, os.getppid()
    try:
        while not stop.wait(period_s) and os.getppid() == parent:     # (a twin killed outright: end too)
            counter = shared[0]
            values = list(shared[1:])
            if counter % 2 or shared[0] != counter or counter == written:
                continue                              # being written, or nothing new
            for (node, flag), value in zip(nodes, values):
                node.write_value(bool(value) if flag else float(value))
            frames.write_value(int(values[-1]))
            written = counter
    finally:
        server.stop()


class OpcUaPublisher:
    """An OPC UA server with one object per axis (FIELDS) and ``Frames``, fed by the twin's rows (module
    docstring), in a process of its own: :meth:`publish` writes the row's values into shared memory (a few
    microseconds), the server process takes the latest every ``period_s``. ``security`` None serves the plain
    mode."""

    def __init__(self, endpoint: str, twin, security: OpcUaSecurity | None = None, period_s: float = 0.1):
        import multiprocessing
        context = multiprocessing.get_context("spawn")    # a fresh interpreter: no copy of the twin, no threads
        self.twin, self.period_s = twin, period_s
        self._keys = [f"{a}.{key}" for a in twin.study.axis_names for _, key in FIELDS]
        self._shared = context.Array("d", 2 + len(self._keys), lock=False)
        self._stop, started, failure = context.Event(), context.Event(), context.Array("c", 256)
        self._process = context.Process(target=_serve, name="energyopt-opcua", daemon=True, args=(
            endpoint, list(twin.study.axis_names), security, period_s, self._shared, self._stop, started, failure))
        self._process.start()
        for _ in range(300):                             # up to 30 s for the interpreter, asyncua and the bind
            if started.wait(0.1) or not self._process.is_alive():
                break
        if not started.is_set():
            self.close()
            reason = failure.value.decode(errors="replace") or "no answer in 30 s"
            raise InputError("opcua", endpoint, f"the OPC UA server did not start ({reason}); allowed: an address of "
                             "this machine and a free port")

    def publish(self, row: dict) -> None:
        """Put ``row``'s values in shared memory for the server process (the frame loop does not wait)."""
        shared = self._shared
        counter = int(shared[0]) + 1
        shared[0] = counter                              # odd: being written
        shared[1:] = [float(row[key]) for key in self._keys] + [float(self.twin.counts["frames"])]
        shared[0] = counter + 1

    def flush(self) -> None:
        """Wait until the server process has taken the latest row (for a client that reads right after it)."""
        import time
        time.sleep(3 * self.period_s)

    def close(self) -> None:
        """Stop the OPC UA server process (terminated when it does not end within 10 s)."""
        self._stop.set()
        self._process.join(10.0)
        if self._process.is_alive():
            self._process.terminate()
            self._process.join(5.0)


#: the application URI the server announces (its certificate names it too)
APPLICATION_URI = "urn:energyopt:online-twin"


def make_certificate(folder: Path, host: str, days: int = 825) -> tuple[Path, Path]:
    """A self-signed server certificate (RSA 2048, SHA-256, for ``host`` and APPLICATION_URI) and its private
    key, written as ``server-certificate.der`` and ``server-key.pem`` in ``folder`` (the key readable by its
    owner only), with the ``cryptography`` package. For a plant, a certificate from its own CA serves the same."""
    import datetime
    import ipaddress
    import os

    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import rsa
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID
    key = rsa.generate_private_key(public_exponent=65537, key_size=2048)
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, f"energyopt online twin {host}")])
    try:
        where = x509.IPAddress(ipaddress.ip_address(host))
    except ValueError:
        where = x509.DNSName(host)
    now = datetime.datetime.now(datetime.timezone.utc)
    certificate = (x509.CertificateBuilder().subject_name(name).issuer_name(name).public_key(key.public_key())
                   .serial_number(x509.random_serial_number()).not_valid_before(now - datetime.timedelta(days=1))
                   .not_valid_after(now + datetime.timedelta(days=days))
                   .add_extension(x509.SubjectAlternativeName([x509.UniformResourceIdentifier(APPLICATION_URI), where]),
                                  critical=False)
                   .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
                   .add_extension(x509.KeyUsage(digital_signature=True, content_commitment=True, key_encipherment=True,
                                                data_encipherment=True, key_agreement=False, key_cert_sign=False,
                                                crl_sign=False, encipher_only=False, decipher_only=False), critical=True)
                   .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                                         ExtendedKeyUsageOID.CLIENT_AUTH]), critical=False)
                   .sign(key, hashes.SHA256()))
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    cert_path, key_path = folder / "server-certificate.der", folder / "server-key.pem"
    cert_path.write_bytes(certificate.public_bytes(serialization.Encoding.DER))
    key_path.write_bytes(key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                           serialization.NoEncryption()))
    os.chmod(key_path, 0o600)
    return cert_path, key_path


def main(argv: list[str] | None = None) -> int:
    """``python -m energyopt.online.opcua hash``: read a password (twice, not echoed) and print its users-file hash;
    ``python -m energyopt.online.opcua certificate DIR HOST``: write a self-signed certificate and key (make_certificate)."""
    import getpass
    import sys
    args = sys.argv[1:] if argv is None else argv
    if len(args) == 3 and args[0] == "certificate":
        print("\n".join(str(p) for p in make_certificate(Path(args[1]), args[2])))
        return 0
    if args != ["hash"]:
        print("usage: python -m energyopt.online.opcua hash | certificate DIR HOST", file=sys.stderr)
        return 2
    first, second = getpass.getpass("password: "), getpass.getpass("again: ")
    if not first or first != second:
        print("energyopt: error: the passwords are empty or differ", file=sys.stderr)
        return 2
    print(password_hash(first))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
