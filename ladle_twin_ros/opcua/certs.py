"""Self-signed OPC UA application certificates for trials (``ladle-twin hmi-certs DIR``,
``ladle-twin plc-certs DIR``).

A plant uses certificates from its own PKI; these let anyone try the secure endpoints
(Basic256Sha256) on one machine. The subjectAltName carries the application URI, as OPC UA
requires (each side checks it against the other's ApplicationDescription).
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

from ladle_twin_ros.core.validation import InputError

SERVER_URI = "urn:ladle-twin:hmi-server"
CLIENT_URI = "urn:ladle-twin:hmi-client"
PLC_SIM_URI = "urn:ladle-twin:plc-sim-server"
PLC_BRIDGE_URI = "urn:ladle-twin:plc-bridge"


@dataclass(frozen=True)
class TrialCertificates:
    server_certificate: Path
    server_private_key: Path
    client_certificate: Path
    client_private_key: Path
    trusted_clients: Path  # folder the server trusts client certificates from
    trusted_servers: Path  # folder the client trusts server certificates from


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


def make_trial_certificates(folder: Path, host: str = "localhost",
                            server: tuple[str, str] = ("hmi_server", SERVER_URI),
                            client: tuple[str, str] = ("hmi_client", CLIENT_URI)) -> TrialCertificates:
    """A server pair and a client pair ((file name, application URI) each), ``trusted_clients/``
    holding the client's certificate and ``trusted_servers/`` the server's."""
    server_cert, server_key = write_certificate_pair(folder, *server, host, server=True)
    client_cert, client_key = write_certificate_pair(folder, *client, host, server=False)
    trusted = {}
    for name, cert in (("trusted_clients", client_cert), ("trusted_servers", server_cert)):
        trusted[name] = folder / name
        trusted[name].mkdir(exist_ok=True)
        (trusted[name] / cert.name).write_bytes(cert.read_bytes())
    return TrialCertificates(server_cert, server_key, client_cert, client_key, **trusted)


def application_uri(certificate: Path) -> str:
    """The application URI in a certificate's subjectAltName (DER or PEM); ValueError if none."""
    data = certificate.read_bytes()
    pem = data.startswith(b"-----")
    cert = x509.load_pem_x509_certificate(data) if pem else x509.load_der_x509_certificate(data)
    try:
        san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    except x509.ExtensionNotFound:
        san = None
    uris = san.get_values_for_type(x509.UniformResourceIdentifier) if san is not None else []
    if not uris:
        raise InputError(f"{certificate}: no application URI in its subjectAltName, as OPC UA requires")
    return str(uris[0])
