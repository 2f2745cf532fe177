"""Key material of a deployment, made with ``cryptography``: a certificate authority,
one certificate per process identity (common name ``ROLE.PAIR``, the router's
``router``, an observer's ``viewer``) and the pair's message secret.

Layout of a keys folder (``rendezvous keys DIR --pair P``)::

    DIR/ca.pem                     the CA certificate (every process trusts it)
    DIR/ca.key                     the CA's private key (keep it offline; it signs more)
    DIR/router.pem, router.key     the router's identity
    DIR/viewer.pem, viewer.key     a read-only observer's identity
    DIR/P/coordinator.pem|.key     the coordinator of pair P
    DIR/P/arm.pem|.key, base.pem|.key
    DIR/P/pair.key                 the pair's HMAC secret (32 random bytes, hex)

Private keys and secrets are written with mode 0600.
"""

from __future__ import annotations

import datetime
import ipaddress
from pathlib import Path

from common.core.errors import ConfigError
from common.core.files import refuse_shared_folder, safe_write
from common.core.keys import validate_pair

__all__ = ["IDENTITIES", "cert_name", "ephemeral_material", "make_keys", "read_secret"]

IDENTITIES = ("coordinator", "arm", "base")
DAYS = 365


def cert_name(role: str, pair: str) -> str:
    """The certificate common name of ``role`` in ``pair``."""
    return f"{role}.{pair}"


def _write(path: Path, data: bytes, private: bool) -> None:
    """One file of a keys folder (0600 for a secret), written safely
    (:func:`~common.core.files.safe_write`) in a folder no other user can write."""
    path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
    refuse_shared_folder(path.parent, "the keys folder")
    safe_write(path, lambda f: f.write(data), 0o600 if private else 0o644)


class _Authority:
    def __init__(self, key, cert):
        self.key, self.cert = key, cert

    @classmethod
    def new(cls):
        from cryptography import x509
        from cryptography.hazmat.primitives import hashes
        from cryptography.hazmat.primitives.asymmetric import ec
        from cryptography.x509.oid import NameOID

        key = ec.generate_private_key(ec.SECP256R1())
        name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "rendezvous-ca")])
        now = datetime.datetime.now(datetime.UTC)
        cert = (
            x509.CertificateBuilder()
            .subject_name(name)
            .issuer_name(name)
            .public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=DAYS))
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(
                x509.KeyUsage(False, False, False, False, False, True, True, False, False),
                critical=True,
            )
            .sign(key, hashes.SHA256())
        )
        return cls(key, cert)

    @classmethod
    def load(cls, folder: Path):
        from cryptography import x509
        from cryptography.hazmat.primitives import serialization

        from common.core.files import refuse_untrusted_file

        refuse_untrusted_file(folder / "ca.pem", "the keys folder")
        refuse_untrusted_file(folder / "ca.key", "the keys folder", secret=True)
        try:
            cert = x509.load_pem_x509_certificate((folder / "ca.pem").read_bytes())
            key = serialization.load_pem_private_key((folder / "ca.key").read_bytes(), None)
        except (OSError, ValueError) as exc:
            raise ConfigError(f"{folder}: no usable CA (ca.pem, ca.key): {exc}") from None
        return cls(key, cert)

    def issue(self, cn: str, hosts=("localhost", "127.0.0.1")) -> tuple[bytes, bytes]:
        """A certificate for ``cn`` (client and server use) and its private key, PEM."""
        from cryptography import x509
        from cryptography.hazmat.primitives import hashes, serialization
        from cryptography.hazmat.primitives.asymmetric import ec
        from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

        key = ec.generate_private_key(ec.SECP256R1())
        now = datetime.datetime.now(datetime.UTC)
        alt = []
        for h in hosts:
            try:
                alt.append(x509.IPAddress(ipaddress.ip_address(h)))
            except ValueError:
                alt.append(x509.DNSName(h))
        cert = (
            x509.CertificateBuilder()
            .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, cn)]))
            .issuer_name(self.cert.subject)
            .public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=DAYS))
            .add_extension(x509.SubjectAlternativeName(alt), critical=False)
            .add_extension(
                x509.ExtendedKeyUsage(
                    [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]
                ),
                critical=False,
            )
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .sign(self.key, hashes.SHA256())
        )
        pem_key = key.private_bytes(
            serialization.Encoding.PEM,
            serialization.PrivateFormat.PKCS8,
            serialization.NoEncryption(),
        )
        return cert.public_bytes(serialization.Encoding.PEM), pem_key


def _pairs_in(folder: Path) -> list:
    """The pairs a keys folder holds (sub-folders with a secret)."""
    if not folder.is_dir():
        return []
    return sorted(d.name for d in folder.iterdir() if d.is_dir() and (d / "pair.key").is_file())


def _identity(ca, folder: Path, name: str, cn: str, hosts) -> list:
    cert, key = ca.issue(cn, hosts)
    _write(folder / f"{name}.pem", cert, False)
    _write(folder / f"{name}.key", key, True)
    return [folder / f"{name}.pem", folder / f"{name}.key"]


def make_keys(
    folder: Path,
    pairs,
    hosts=("localhost", "127.0.0.1"),
    viewer: bool = True,
    rotate: bool = False,
) -> list:
    """Create (or extend) a keys folder: the CA when missing, the router's and viewer's
    identities when missing, and every pair's identities and secret. A pair that has its
    secret already is refused unless ``rotate``.

    Rotation revokes: it makes a **new CA** and issues every identity of the folder anew
    under it (the router, the viewer, every pair's three; the rotated pairs get a new
    secret, the others keep theirs), so a certificate of before — a stolen ``arm.key`` —
    no longer chains to ``ca.pem`` and a router or agent given the new ``ca.pem`` refuses
    its connection. Everything is checked before the first file is written. Returns the
    files written."""
    from common.security.auth import new_secret

    folder = Path(folder)
    refuse_shared_folder(folder, "the keys folder")  # nobody else's (it may not exist yet)
    for pair in pairs:
        validate_pair(pair)
        refuse_shared_folder(folder / pair, "the keys folder")
        if not rotate and (folder / pair / "pair.key").exists():
            raise ConfigError(
                f"{folder / pair}: the pair exists already (its processes hold its keys); "
                "--rotate replaces its identities and secret"
            )
    written = []
    reissue = set(pairs)
    if (folder / "ca.pem").exists() and not rotate:
        ca = _Authority.load(folder)
    else:
        from cryptography.hazmat.primitives import serialization

        if rotate:  # a new CA and every identity under it: the old certificates are dead
            reissue |= set(_pairs_in(folder))
        ca = _Authority.new()
        _write(folder / "ca.pem", ca.cert.public_bytes(serialization.Encoding.PEM), False)
        _write(
            folder / "ca.key",
            ca.key.private_bytes(
                serialization.Encoding.PEM,
                serialization.PrivateFormat.PKCS8,
                serialization.NoEncryption(),
            ),
            True,
        )
        written += [folder / "ca.pem", folder / "ca.key"]
    for who in ("router", "viewer") if viewer else ("router",):
        if rotate or not (folder / f"{who}.pem").exists():
            written += _identity(ca, folder, who, who, hosts)
    for pair in sorted(reissue):
        for role in IDENTITIES:
            written += _identity(ca, folder / pair, role, cert_name(role, pair), hosts)
        if pair in pairs or not (folder / pair / "pair.key").exists():
            _write(folder / pair / "pair.key", new_secret().hex().encode() + b"\n", True)
            written.append(folder / pair / "pair.key")
    return written


def ephemeral_material(pair: str, hosts=("localhost", "127.0.0.1")) -> dict:
    """Key material of one run that never touches a disk: a fresh CA, the pair's three
    identities and its secret, in memory (the default spawned run hands each agent its
    part on an inherited pipe, so nothing can outlive a killed run).

    Args:
        pair: the pair's name; hosts: the names and addresses in the certificates.

    Returns:
        ``{role: {"ca": PEM, "cert": PEM, "key": PEM, "secret": bytes}}`` for the
        coordinator, the arm and the base.
    """
    from cryptography.hazmat.primitives import serialization

    from common.security.auth import new_secret

    validate_pair(pair)
    ca = _Authority.new()
    ca_pem = ca.cert.public_bytes(serialization.Encoding.PEM)
    secret = new_secret()
    out = {}
    for role in IDENTITIES:
        cert, key = ca.issue(cert_name(role, pair), hosts)
        out[role] = {"ca": ca_pem, "cert": cert, "key": key, "secret": secret}
    return out


def read_secret(path: Path) -> bytes:
    """A pair secret file (hex)."""
    try:
        secret = bytes.fromhex(Path(path).read_text().strip())
    except (OSError, ValueError) as exc:
        raise ConfigError(f"cannot read the pair secret {path}: {exc}") from None
    if len(secret) < 16:
        raise ConfigError(f"{path}: the pair secret must be at least 16 bytes")
    return secret
