"""Who the hub is: before a process connects to a TLS endpoint with a keys folder's
identity, it makes a TLS handshake of its own with it (Python's ``ssl``, the keys' CA,
its own certificate, as Zenoh will) and reads the name in the certificate the endpoint
presents. Only the identity configured as the hub (``--hub``: the router by default,
or the pair's coordinator, or an agent, where that one listens) is accepted; any other
certificate of the CA — the viewer's, another pair's, another member of the pair — is
refused with one line naming what it presented.

Zenoh then checks the chain (the CA) on its own connection; the name is checked here.
The two are separate connections: an attacker holding a certificate of the CA who could
swap the listener in between would still reach a hub that refuses to route it anything
it may not see (access control) and could replay nothing (fresh claims, signatures).
"""

from __future__ import annotations

import socket
import ssl

from common.core.errors import ConfigError, TransportError

__all__ = ["check_hubs", "hub_name", "hub_names"]


def hub_names(sec) -> set:
    """The certificate name ``sec``'s process accepts as its hub: the one identity
    configured for that role (``--hub``: the router by default, or the pair's process
    that listens) — never just any member of the pair."""
    from common.security.pki import cert_name

    if sec.role == "router" or sec.hub == "router":
        return {"router"}
    return {cert_name(sec.hub, sec.pair)}


def hub_name(endpoint: str, sec, timeout: float = 3.0) -> str:
    """The common name in the certificate a TLS endpoint presents.

    Args:
        endpoint: ``tls/HOST:PORT``; sec: this process's
            :class:`~common.security.policy.Security` (a keys folder's identity).
        timeout: seconds for the connection and the handshake.

    Returns:
        The certificate's common name.

    Raises:
        TransportError: nothing answers there (yet), or the handshake fails.
    """
    from common.security.policy import endpoint_address

    host, port = endpoint_address(endpoint)
    cert, key = sec.identity_files()
    ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_CLIENT)
    ctx.check_hostname = False  # the name checked is the certificate's, below
    ctx.verify_mode = ssl.CERT_REQUIRED
    ctx.load_verify_locations(str(sec.keys / "ca.pem"))
    ctx.load_cert_chain(str(cert), str(key))
    try:
        raw = socket.create_connection((host, port), timeout=timeout)
        with raw, ctx.wrap_socket(raw, server_hostname=host) as tls:
            peer = tls.getpeercert()
    except (OSError, ssl.SSLError) as exc:
        raise TransportError(f"{endpoint}: no TLS hub answers ({exc})") from None
    for rdn in peer.get("subject", ()):
        for k, v in rdn:
            if k == "commonName":
                return v
    return ""


def check_hubs(endpoints, sec) -> None:
    """Refuse to connect to a TLS endpoint whose certificate is not a hub's.

    Args:
        endpoints: the endpoints this process connects to; sec: its security.

    Raises:
        ConfigError: an endpoint presents another identity (named).
        TransportError: an endpoint does not answer yet (the caller retries).
    """
    if sec.keys is None or not sec.tls:
        return
    allowed = hub_names(sec)
    for ep in endpoints:
        if not str(ep).startswith("tls/"):
            continue
        name = hub_name(ep, sec)
        if name not in allowed:
            want = " or ".join(repr(n) for n in sorted(allowed))
            raise ConfigError(
                f"the hub at {ep} presents the certificate of {name!r}, not {want} "
                f"(--hub {sec.hub}): refusing to connect (is someone else serving that "
                "address? where the hub is another process of the pair, say --hub ROLE)"
            )
