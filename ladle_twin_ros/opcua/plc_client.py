"""The bridge's OPC UA session with the crane PLC (asyncua; no rclpy here).

:func:`connect_plc` opens a session as the PLC config says. With Basic256Sha256 the PLC's
server certificate must be in ``security.trusted_servers`` (reread at every attempt, so a
certificate copied there is taken without a restart) before any credentials are sent, and the
bridge's application URI is the one in its own certificate. A password is never sent in plain
text (a None channel, or a Sign channel whose user token policy does not encrypt it) unless
``security.allow_plaintext_password`` is true.

:func:`follow_plc` keeps a session up, reconnecting after a :class:`Backoff`. Failures come as
:class:`PlcConnectError`: one line saying what to do, and whether it is
``permanent`` (a certificate, credentials or security setting that will not change by
waiting) or an outage (the PLC away, which retrying cures).
"""

from __future__ import annotations

import asyncio
import contextlib
import hashlib
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from asyncua import ua
from asyncua.client.client import Client
from asyncua.crypto import security_policies
from asyncua.crypto.truststore import TrustStore
from asyncua.crypto.validator import CertificateValidator, CertificateValidatorOptions
from asyncua.ua.uaerrors import UaError, UaStatusCodeError
from cryptography import x509
from cryptography.hazmat.primitives.serialization import Encoding

from ladle_twin_ros.opcua.certs import application_uri
from ladle_twin_ros.opcua.plc_tags import PlcConfig
from ladle_twin_ros.opcua.security import load_trust_store


class PlcConnectError(Exception):
    """One line for the operator; ``permanent``: retrying will not help until someone acts."""

    def __init__(self, message: str, permanent: bool) -> None:
        super().__init__(message)
        self.permanent = permanent


_CREDENTIALS = ("BadUserAccessDenied", "BadIdentityTokenRejected", "BadIdentityTokenInvalid")
_CLIENT_REJECTED = ("BadCertificateUntrusted", "BadSecurityChecksFailed", "BadCertificateInvalid",
                    "BadCertificateUriInvalid", "BadCertificateTimeInvalid", "BadCertificateUseNotAllowed",
                    "BadCertificateRevoked")


def _thumbprint(cert: x509.Certificate) -> str:
    return hashlib.sha1(cert.public_bytes(Encoding.DER), usedforsecurity=False).hexdigest()


class _ServerTrust:
    """Checks the PLC's certificate against ``trusted_servers``; remembers why it refused."""

    def __init__(self, store: TrustStore) -> None:
        options = CertificateValidatorOptions.TRUSTED_VALIDATION | CertificateValidatorOptions.PEER_SERVER
        self.validator = CertificateValidator(options, store)
        self.refused: str | None = None

    async def __call__(self, cert: x509.Certificate, description: ua.ApplicationDescription) -> None:
        try:
            await self.validator.validate(cert, description)
        except Exception as exc:
            status = getattr(exc, "code", None)
            name = ua.StatusCode(ua.UInt32(status)).name if isinstance(status, int) else type(exc).__name__
            self.refused = (f"{name}: certificate '{cert.subject.rfc4514_string()}' (SHA-1 "
                            f"{_thumbprint(cert)}, {description.ApplicationUri})")
            raise


class _PlcClient(Client):
    def __init__(self, endpoint: str, timeout: float, allow_plaintext_password: bool) -> None:
        # asyncua probes the server's state every watchdog interval and drops the session when
        # one answer takes longer than that interval (1 s by default): a PLC busy for a second
        # is not gone, so the probe waits as long as any request
        super().__init__(endpoint, timeout=timeout, watchdog_intervall=timeout)
        self.allow_plaintext_password = allow_plaintext_password

    async def activate_session(self, username: str | None = None, password: str | None = None,
                               certificate: Any = None) -> ua.ActivateSessionResult:
        if password and not self.allow_plaintext_password:
            token = self.server_policy(ua.UserTokenType.UserName).SecurityPolicyUri
            encrypted_channel = self.security_policy.Mode == ua.MessageSecurityMode.SignAndEncrypt
            if token in (None, "", security_policies.SecurityPolicyNone.URI) and not encrypted_channel:
                raise PlcConnectError(
                    f"the PLC would take the password of user '{username}' in plain text (channel "
                    f"{self.security_policy.Mode.name}, user token policy None): not sent; use "
                    "security.mode SignAndEncrypt, or set security.allow_plaintext_password: true", True)
        return await super().activate_session(username, password, certificate)


async def connect_plc(config: PlcConfig, timeout: float = 2.0) -> Client:
    """An open session with the PLC, or :class:`PlcConnectError`."""
    client = _PlcClient(config.endpoint, timeout, config.allow_plaintext_password)
    trust: _ServerTrust | None = None
    try:
        if config.security_policy == "Basic256Sha256":
            assert config.certificate and config.private_key and config.trusted_servers
            client.application_uri = application_uri(config.certificate)
            try:
                store = await load_trust_store(config.trusted_servers, "PLC")
            except ValueError as exc:
                raise PlcConnectError(f"security.trusted_servers: {exc}", True) from None
            trust = _ServerTrust(store)
            client.certificate_validator = trust
            try:
                await client.set_security(security_policies.SecurityPolicyBasic256Sha256,
                                          str(config.certificate), str(config.private_key),
                                          mode=getattr(ua.MessageSecurityMode, config.security_mode))
            except UaError as exc:
                if "No matching endpoints" not in str(exc):
                    raise
                raise PlcConnectError(f"the PLC at {config.endpoint} offers no Basic256Sha256 "
                                      f"{config.security_mode} endpoint; set security.mode to one it offers",
                                      True) from None
        if config.username:
            client.set_user(config.username)
            client.set_password(config.password)
        await client.connect()
    except PlcConnectError:
        raise
    except UaStatusCodeError as exc:
        name = ua.StatusCode(exc.code).name
        if trust is not None and trust.refused:
            raise PlcConnectError(f"the PLC's server certificate is not trusted ({trust.refused}): if it "
                                  f"is the PLC's, copy it into {config.trusted_servers}", True) from None
        if name in _CREDENTIALS:
            raise PlcConnectError(f"the PLC refused user '{config.username or 'anonymous'}' ({name}): "
                                  "check security.username and security.password", True) from None
        if name in _CLIENT_REJECTED:
            raise PlcConnectError(f"the PLC refused the bridge's certificate {config.certificate} ({name}): "
                                  "add it to the PLC's trusted clients", True) from None
        raise PlcConnectError(f"{name}: {exc}", False) from None
    except (OSError, TimeoutError, UaError, ConnectionError) as exc:
        raise PlcConnectError(f"{type(exc).__name__}: {exc or 'no answer'}", False) from None
    return client


class Backoff:
    """How long the bridge waits before its next attempt: ``least`` s after a session that came
    up, doubling with each failure to ``most``; a refusal on certificates or credentials waits
    ``refused`` (retrying fast will not change them, and would fill the PLC's audit log)."""

    def __init__(self, least: float, most: float, refused: float) -> None:
        self.least, self.most, self.refused = least, most, refused
        self.next = least

    def connected(self) -> None:
        self.next = self.least

    def failed(self, permanent: bool) -> float:
        """The wait after a failure (and the next one doubles)."""
        if permanent:
            return self.refused
        wait = self.next
        self.next = min(2 * wait, self.most)
        return wait


@dataclass(frozen=True)
class PlcConnected:
    publishing_interval: float  # s, as the PLC revised it


@dataclass(frozen=True)
class PlcLost:
    reason: str
    permanent: bool  # a certificate or credentials refused: waiting will not help


async def follow_plc(config: PlcConfig, node_ids: list[str], handler: Any,
                     report: Callable[[PlcConnected | PlcLost], None], stop: threading.Event) -> None:
    """Keep a session with the PLC until ``stop``: connect, subscribe ``node_ids`` (their data
    changes go to ``handler``, asyncua's subscription handler), check the connection every
    0.5 s, and after any failure report it and try again after the :class:`Backoff`. Each
    session's start is reported before its first data change (so the caller forgets the old
    values first: a tag that never changes is sent once, right after subscribing)."""
    backoff = Backoff(config.reconnect_min_s, config.reconnect_max_s, config.reconnect_refused_s)
    while not stop.is_set():
        client = None
        permanent = False
        try:
            client = await connect_plc(config)
            sub = await client.create_subscription(config.publishing_interval_ms, handler)
            # A PLC revises the interval to what it supports (node-opcua: 50 ms at least), and
            # asyncua puts the revised one in the parameters
            report(PlcConnected(sub.parameters.RequestedPublishingInterval / 1000.0))
            await sub.subscribe_data_change([client.get_node(n) for n in node_ids],
                                            queuesize=config.queue_size,
                                            sampling_interval=ua.Duration(config.sampling_interval_ms))
            backoff.connected()
            while not stop.is_set():
                await asyncio.sleep(0.5)
                await client.check_connection()
        except PlcConnectError as exc:
            permanent = exc.permanent
            report(PlcLost(str(exc), exc.permanent))
        except Exception as exc:  # any failure of the remote PLC: report it, back off, retry
            report(PlcLost(f"{type(exc).__name__}: {exc}", False))
        finally:
            if client is not None:
                with contextlib.suppress(Exception):  # the connection may already be gone
                    await client.disconnect()
        if stop.is_set():
            break
        await asyncio.sleep(backoff.failed(permanent))
