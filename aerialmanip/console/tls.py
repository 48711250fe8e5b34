"""The console's TLS certificate for ``--https``: self-signed, made on first use, cached.

WebXR needs a secure context: ``http://127.0.0.1`` is one, ``http://<LAN address>`` is
not, so a standalone headset on the LAN reaches the console by HTTPS.  No authority
signs this certificate: the user checks its SHA-256 fingerprint (printed at start) in the
headset's browser before accepting it.  It is made with the ``cryptography`` package
(ECDSA P-256, valid CERT_DAYS days) for the names the console answers to, kept in
``$XDG_CACHE_HOME/aerialmanip/console-tls/`` (default ``~/.cache/...``; the key readable by
its owner only) and made again only when it expires or lacks a name.
"""

from __future__ import annotations

import datetime
import hashlib
import ipaddress
import os
import ssl
from dataclasses import dataclass
from pathlib import Path

from ..errors import ConfigError

CERT_DAYS = 365  # validity of a new certificate
RENEW_DAYS = 7  # a cached certificate this close to its end is made again
COMMON_NAME = "aerialmanip teleop console"


def default_dir() -> Path:
    cache = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(cache) / "aerialmanip" / "console-tls"


@dataclass(frozen=True)
class Certificate:
    """A cached certificate: cert_file and key_file (PEM) and the certificate's SHA-256
    fingerprint (hex pairs joined by ':', as browsers show it)."""

    cert_file: Path
    key_file: Path
    fingerprint: str

    def server_context(self) -> ssl.SSLContext:
        context = ssl.SSLContext(ssl.PROTOCOL_TLS_SERVER)
        context.minimum_version = ssl.TLSVersion.TLSv1_2
        context.load_cert_chain(self.cert_file, self.key_file)
        return context

    def spki_sha256_base64(self) -> str:
        """The base64 SHA-256 of the public key (what Chromium's --ignore-certificate-errors-spki-list takes)."""
        import base64

        from cryptography import x509
        from cryptography.hazmat.primitives import serialization

        cert = x509.load_pem_x509_certificate(self.cert_file.read_bytes())
        spki = cert.public_key().public_bytes(serialization.Encoding.DER, serialization.PublicFormat.SubjectPublicKeyInfo)
        return base64.b64encode(hashlib.sha256(spki).digest()).decode()


def fingerprint_of(der: bytes) -> str:
    """SHA-256 of a DER certificate as AB:CD:... (upper-case hex pairs)."""
    return ":".join(f"{byte:02X}" for byte in hashlib.sha256(der).digest())


def certificate_for(names, directory: Path | None = None) -> Certificate:
    """The cached certificate covering ``names`` (host names and IP addresses), made if needed."""
    try:
        from cryptography import x509
    except ImportError:
        raise ConfigError("--https needs the 'cryptography' package (pip install cryptography)") from None
    directory = Path(directory) if directory is not None else default_dir()
    cert_file, key_file = directory / "cert.pem", directory / "key.pem"
    wanted = {str(name).lower() for name in names if name}
    if not _usable(cert_file, key_file, wanted):
        _make(cert_file, key_file, wanted)
    cert = x509.load_pem_x509_certificate(cert_file.read_bytes())
    from cryptography.hazmat.primitives import serialization

    return Certificate(cert_file, key_file, fingerprint_of(cert.public_bytes(serialization.Encoding.DER)))


def _usable(cert_file: Path, key_file: Path, wanted: set) -> bool:
    from cryptography import x509

    if not (cert_file.is_file() and key_file.is_file()):
        return False
    try:
        cert = x509.load_pem_x509_certificate(cert_file.read_bytes())
        sans = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    except (ValueError, x509.ExtensionNotFound):
        return False  # unreadable: made again
    covered = {name.lower() for name in sans.get_values_for_type(x509.DNSName)}
    covered |= {str(address) for address in sans.get_values_for_type(x509.IPAddress)}
    ends = cert.not_valid_after_utc
    fresh = ends - datetime.datetime.now(datetime.timezone.utc) > datetime.timedelta(days=RENEW_DAYS)
    return fresh and {_canonical(name) for name in wanted} <= covered


def _canonical(name: str) -> str:
    try:
        return str(ipaddress.ip_address(name))
    except ValueError:
        return name


def _make(cert_file: Path, key_file: Path, names: set) -> None:
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    try:
        cert_file.parent.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise ConfigError(f"--https: cannot create {cert_file.parent}: {error.strerror}") from None
    key = ec.generate_private_key(ec.SECP256R1())
    entries = []
    for name in sorted(names):
        try:
            entries.append(x509.IPAddress(ipaddress.ip_address(name)))
        except ValueError:
            entries.append(x509.DNSName(name))
    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, COMMON_NAME)])
    now = datetime.datetime.now(datetime.timezone.utc)
    cert = (x509.CertificateBuilder().subject_name(subject).issuer_name(subject).public_key(key.public_key())
            .serial_number(x509.random_serial_number()).not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=CERT_DAYS))
            .add_extension(x509.SubjectAlternativeName(entries), critical=False)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(x509.ExtendedKeyUsage([x509.oid.ExtendedKeyUsageOID.SERVER_AUTH]), critical=False)
            .sign(key, hashes.SHA256()))
    key_pem = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption())
    try:
        descriptor = os.open(key_file, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)  # the key: its owner only
        with os.fdopen(descriptor, "wb") as out:
            out.write(key_pem)
        os.chmod(key_file, 0o600)
        cert_file.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    except OSError as error:
        raise ConfigError(f"--https: cannot write {cert_file.parent}: {error.strerror}") from None
