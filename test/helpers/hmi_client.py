"""A trusted HMI client (Basic256Sha256, SignAndEncrypt, the trial client certificate as its
identity) connected once the twin's HMI server is up."""

from __future__ import annotations

import asyncio
import time

from asyncua.client.client import Client

from ladle_twin_ros.opcua.certs import CLIENT_URI, TrialCertificates


def patient_client(endpoint: str) -> Client:
    """A client whose requests and liveness probe wait 5 s (asyncua's probe reads the server's
    state every second and drops the session when one answer takes over a second: on a loaded
    machine the server's answer does)."""
    return Client(endpoint, timeout=5.0, watchdog_intervall=5.0)


async def connect_trusted(endpoint: str, certs: TrialCertificates, deadline: float) -> Client:
    """Connected by ``deadline`` (Unix time), or an AssertionError."""
    while True:
        client = patient_client(endpoint)
        client.application_uri = CLIENT_URI
        try:  # the secure setup itself asks the server for its endpoints
            await client.set_security_string(f"Basic256Sha256,SignAndEncrypt,{certs.client_certificate},"
                                             f"{certs.client_private_key}")
            await client.load_client_certificate(str(certs.client_certificate))
            await client.load_private_key(certs.client_private_key)
            await client.connect()
            return client
        except (OSError, TimeoutError):
            assert time.time() < deadline, "the HMI server did not come up"
            await asyncio.sleep(0.5)
