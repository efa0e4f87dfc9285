"""Self-signed OPC UA application certificates for trials (``ladle-twin hmi-certs DIR``).

A plant uses certificates from its own PKI; these let anyone try the secure HMI
endpoint (Basic256Sha256) on one machine. The subjectAltName carries the
application URI, as OPC UA requires (the server checks it against the client's
ApplicationDescription).
"""

from __future__ import annotations

import socket
from dataclasses import dataclass
from pathlib import Path

from asyncua.crypto.cert_gen import (
    dump_private_key_as_pem,
    generate_private_key,
    generate_self_signed_app_certificate,
)
from cryptography import x509
from cryptography.hazmat.primitives.serialization import Encoding
from cryptography.x509.oid import ExtendedKeyUsageOID

SERVER_URI = "urn:ladle-twin:hmi-server"
CLIENT_URI = "urn:ladle-twin:hmi-client"


@dataclass(frozen=True)
class TrialCertificates:
    server_certificate: Path
    server_private_key: Path
    client_certificate: Path
    client_private_key: Path
    trusted_clients: Path  # folder the server trusts client certificates from


def write_certificate_pair(folder: Path, name: str, app_uri: str, host: str, server: bool,
                           days: int = 365) -> tuple[Path, Path]:
    """``folder/<name>_cert.der`` and ``folder/<name>_key.pem`` (unencrypted PKCS#8)."""
    folder.mkdir(parents=True, exist_ok=True)
    key = generate_private_key()
    usage = [ExtendedKeyUsageOID.SERVER_AUTH] if server else [ExtendedKeyUsageOID.CLIENT_AUTH]
    cert = generate_self_signed_app_certificate(
        key, f"ladle_twin {name}", {"organizationName": "ladle_twin trial"},
        [x509.UniformResourceIdentifier(app_uri),
         *(x509.DNSName(h) for h in dict.fromkeys((host, socket.gethostname())))],
        extended=usage, days=days)
    cert_path, key_path = folder / f"{name}_cert.der", folder / f"{name}_key.pem"
    cert_path.write_bytes(cert.public_bytes(Encoding.DER))
    key_path.write_bytes(dump_private_key_as_pem(key))
    key_path.chmod(0o600)
    return cert_path, key_path


def make_trial_certificates(folder: Path, host: str = "localhost") -> TrialCertificates:
    """A server pair, a client pair, and ``trusted/`` holding the client's certificate."""
    server_cert, server_key = write_certificate_pair(folder, "hmi_server", SERVER_URI, host, server=True)
    client_cert, client_key = write_certificate_pair(folder, "hmi_client", CLIENT_URI, host, server=False)
    trusted = folder / "trusted"
    trusted.mkdir(exist_ok=True)
    (trusted / client_cert.name).write_bytes(client_cert.read_bytes())
    return TrialCertificates(server_cert, server_key, client_cert, client_key, trusted)
