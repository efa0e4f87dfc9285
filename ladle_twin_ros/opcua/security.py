"""OPC UA security of the twin's servers (the HMI server, ``ladle-twin plc-sim``), asyncua.

A server is configured by a ``security:`` mapping: the policies it offers, its certificate and
key, the folder of client certificates it trusts, and who may open a session:

- ``users`` (user name -> password): sessions need one of them (UserName token);
- otherwise, with a Basic256Sha256 policy, the trusted client certificates are the users
  (X509 identity token);
- ``allow_anonymous: true`` also admits anonymous sessions.
"""

from __future__ import annotations

import hmac
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from asyncua import ua
from asyncua.crypto import uacrypto
from asyncua.crypto.permission_rules import User, UserRole
from asyncua.crypto.truststore import TrustStore
from asyncua.crypto.validator import CertificateValidator, CertificateValidatorOptions
from asyncua.server.server import Server
from asyncua.server.user_managers import UserManager

from ladle_twin_ros.core.validation import InputError, yaml_mapping

POLICIES = {
    "None": ua.SecurityPolicyType.NoSecurity,
    "Basic256Sha256_Sign": ua.SecurityPolicyType.Basic256Sha256_Sign,
    "Basic256Sha256_SignAndEncrypt": ua.SecurityPolicyType.Basic256Sha256_SignAndEncrypt,
}


def config_file_path(base: Path, value: Any) -> Path | None:
    """A path from a config file: relative to the file's folder ``base``; None when empty."""
    if value in (None, ""):
        return None
    p = Path(str(value)).expanduser()
    return p if p.is_absolute() else base / p


def check_security_paths(where: str, files: dict[str, Path | None], trusted: tuple[str, Path | None, str],
                         hint: str = "") -> None:
    """Basic256Sha256's paths, checked before anything starts: each of ``files`` an existing file,
    the ``trusted`` (key, folder, what an empty one means) folder holding a certificate."""
    hint = f"; {hint}" if hint else ""
    for name, path in files.items():
        if path is None or not path.is_file():
            raise InputError(f"{where}: Basic256Sha256 needs security.{name} (an existing file), "
                             f"got {path}{hint}")
    name, folder, empty = trusted
    if folder is None or not folder.is_dir():
        raise InputError(f"{where}: Basic256Sha256 needs security.{name} (an existing folder of trusted "
                         f"certificates), got {folder}{hint}")
    if not any(p.is_file() for p in folder.iterdir()):
        raise InputError(f"{where}: security.{name} {folder} holds no certificate: {empty}")


@dataclass(frozen=True)
class ServerSecurity:
    policies: tuple[str, ...] = ("Basic256Sha256_SignAndEncrypt",)
    allow_anonymous: bool = False
    certificate: Path | None = None
    private_key: Path | None = None
    trusted_clients: Path | None = None
    users: tuple[tuple[str, str], ...] = ()  # (user name, password)

    @property
    def encrypted(self) -> bool:
        return any(p != "None" for p in self.policies)


def server_security_from_dict(sec: dict[str, Any], base: Path, where: str,
                              hint: str = "") -> ServerSecurity:
    """Check and build a server's security; paths are relative to ``base``; errors start with
    ``where`` and end with ``hint`` (how to get certificates for trials)."""
    policies = tuple(str(p) for p in sec.get("policies", ["Basic256Sha256_SignAndEncrypt"]))
    unknown = [p for p in policies if p not in POLICIES]
    if not policies or unknown:
        raise InputError(f"{where}: security.policies must be a non-empty list of {sorted(POLICIES)}, "
                         f"got {list(policies)}")
    users = sec.get("users") or {}
    if not isinstance(users, dict) or not all(isinstance(v, str) and v for v in users.values()):
        raise InputError(f"{where}: security.users must map user names to non-empty passwords")
    security = ServerSecurity(policies, sec.get("allow_anonymous", False) is True,
                              config_file_path(base, sec.get("certificate")),
                              config_file_path(base, sec.get("private_key")),
                              config_file_path(base, sec.get("trusted_clients")),
                              tuple((str(k), v) for k, v in users.items()))
    if security.encrypted:
        files = {"certificate": security.certificate, "private_key": security.private_key}
        check_security_paths(where, files, ("trusted_clients", security.trusted_clients,
                                            "no client could connect"), hint)
    elif not (security.allow_anonymous or security.users):
        raise InputError(f"{where}: with only the None policy no client could authenticate; "
                         "set security.allow_anonymous: true, security.users, or add Basic256Sha256 policies")
    return security


def load_server_security(path: Path, where: str, hint: str = "") -> ServerSecurity:
    """The ``security:`` mapping of a YAML file (paths relative to the file's folder)."""
    tree = yaml_mapping(path, where)
    if not isinstance(tree.get("security"), dict):
        raise InputError(f"{path}: {where} needs a security: mapping")
    return server_security_from_dict(tree["security"], Path(path).resolve().parent, f"{path}: {where}", hint)


async def load_trust_store(folder: Path, what: str) -> TrustStore:
    """The certificates in ``folder`` (``what`` they are, for the message); ValueError in one
    line when it holds none or one does not load."""
    if not folder.is_dir() or not any(p.is_file() for p in folder.iterdir()):
        raise InputError(f"{folder} holds no certificate: no {what} would be trusted")
    store = TrustStore([folder], [])
    try:
        await store.load()
    except Exception as exc:  # cryptography's and asyncua's errors on a bad file
        raise InputError(f"{folder}: a certificate there does not load ({exc})") from None
    return store


class _Users(UserManager):
    """asyncua user manager: who may open a session (see the module docstring)."""

    def __init__(self, security: ServerSecurity, trusted_certificates: list[bytes]) -> None:
        self.passwords = dict(security.users)
        self.allow_anonymous = security.allow_anonymous
        self.certificates = trusted_certificates

    def get_user(self, iserver: Any, username: str | None = None, password: str | None = None,
                 certificate: Any = None) -> User | None:
        if username is not None:
            expected = self.passwords.get(username)
            if expected is None or not hmac.compare_digest(expected.encode(), (password or "").encode()):
                return None
            return User(role=UserRole.User, name=username)
        if self.allow_anonymous:
            return User(role=UserRole.User)
        # an X509 identity token (asyncua has checked its signature): one of the trusted clients
        return User(role=UserRole.User, name="certificate") if certificate in self.certificates else None


async def secure_server(server: Server, security: ServerSecurity) -> None:
    """Apply ``security`` to an initialised, not yet started server."""
    server.set_security_policy([POLICIES[p] for p in security.policies])
    tokens: list[type] = []
    if security.allow_anonymous:
        tokens.append(ua.AnonymousIdentityToken)
    if security.users:
        tokens.append(ua.UserNameIdentityToken)
    elif security.encrypted:
        tokens.append(ua.X509IdentityToken)
    server.set_identity_tokens(tokens)
    trusted: list[bytes] = []
    if security.encrypted:
        assert security.certificate and security.private_key and security.trusted_clients
        await server.load_certificate(str(security.certificate))
        await server.load_private_key(str(security.private_key))
        store = await load_trust_store(security.trusted_clients, "client")
        options = CertificateValidatorOptions.TRUSTED_VALIDATION | CertificateValidatorOptions.PEER_CLIENT
        server.set_certificate_validator(CertificateValidator(options, store))
        for path in sorted(p for p in security.trusted_clients.iterdir() if p.is_file()):
            trusted.append(uacrypto.der_from_x509(await uacrypto.load_certificate(path)))  # type: ignore[no-untyped-call]
    server.iserver.set_user_manager(_Users(security, trusted))


async def start_server(server: Server) -> None:
    """``server.start()``; a port in use raises OSError (EADDRINUSE) for the caller to say in
    one line, without asyncua's logged traceback of it."""
    log = logging.getLogger("asyncua.server.server")
    level = log.level
    log.setLevel(logging.CRITICAL)
    try:
        await server.start()
    finally:
        log.setLevel(level)
