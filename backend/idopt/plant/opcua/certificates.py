"""Self-signed OPC UA application instance certificates (OPC 10000-6 6.2.2), for a demo's or a
test's server and client. A plant's own PKI issues its certificates in production."""

from __future__ import annotations

import ipaddress
import socket
from pathlib import Path

from asyncua.crypto import cert_gen
from cryptography import x509
from cryptography.hazmat.primitives.serialization import Encoding
from cryptography.x509.oid import ExtendedKeyUsageOID


def make_certificate(
    folder: Path,
    name: str,
    application_uri: str,
    server: bool,
    days: int = 365,
    hosts: tuple[str, ...] = ("127.0.0.1", "localhost"),
) -> tuple[Path, Path]:
    """Write ``<name>.der`` (the certificate) and ``<name>.pem`` (its RSA 2048 key, unencrypted)
    into ``folder``; returns their paths. The certificate names ``application_uri`` and the
    ``hosts`` (and this machine's name) in its subject alternative names."""
    folder.mkdir(parents=True, exist_ok=True)
    key = cert_gen.generate_private_key()
    names: list[x509.GeneralName] = [x509.UniformResourceIdentifier(application_uri)]
    for host in (*hosts, socket.gethostname()):
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(host)))
        except ValueError:
            names.append(x509.DNSName(host))
    use = ExtendedKeyUsageOID.SERVER_AUTH if server else ExtendedKeyUsageOID.CLIENT_AUTH
    cert = cert_gen.generate_self_signed_app_certificate(key, name, {}, names, [use], days=days)
    cert_path, key_path = folder / f"{name}.der", folder / f"{name}.pem"
    cert_path.write_bytes(cert.public_bytes(Encoding.DER))
    key_path.write_bytes(cert_gen.dump_private_key_as_pem(key))
    key_path.chmod(0o600)
    return cert_path, key_path


__all__ = ["make_certificate"]
