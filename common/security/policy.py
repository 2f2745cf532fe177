"""Who may say what on a pair's network: the process's identity and secret from a keys
folder (:mod:`common.security.pki`), Zenoh's TLS with mutual authentication, and access control
by certificate common name — only the coordinator may put commands, only the arm its
state, only the base its own; an observer may subscribe, nothing more.

Where no keys are given the transport is plain TCP, and only on loopback unless the
operator says ``--insecure``. The pair secret authenticates every message whatever the
transport (:mod:`common.security.auth`); a robot process without one refuses to start
unless told ``--unsigned``, which is refused beyond loopback.
"""

from __future__ import annotations

import base64
import ipaddress
from dataclasses import dataclass
from pathlib import Path

from common.core.errors import ConfigError
from common.security.pki import cert_name, read_secret

__all__ = [
    "Security",
    "acl_config",
    "check_endpoints",
    "endpoint_address",
    "is_loopback",
    "is_loopback_host",
]


SIGNING_ROLES = ("coordinator", "arm", "base")
HUBS = ("router", *SIGNING_ROLES)
"""Who may be the hub a process connects to (``--hub``)."""


@dataclass(frozen=True)
class Security:
    """One process's security settings.

    Attributes:
        role: coordinator, arm, base, router or viewer; pair: its pair.
        keys: the keys folder (None: none).
        insecure: plain TCP allowed beyond loopback, and no TLS even with keys (their
            secret still signs every message).
        material: key material held in memory instead of a folder
            (:func:`~common.security.pki.ephemeral_material`'s part of this role, with
            ``"tls"``: whether the transport is TLS).
        unsigned: no secret on purpose — messages carry epoch and sequence number
            unsigned; loopback only.
        hub: the identity whose certificate a TLS endpoint this process connects to must
            present (:mod:`common.security.hub`): ``router``, or the pair's
            ``coordinator``, ``arm`` or ``base`` where that process listens.
    """

    role: str
    pair: str
    keys: Path | None = None
    insecure: bool = False
    material: dict | None = None
    unsigned: bool = False
    hub: str = "router"

    @property
    def tls(self) -> bool:
        if self.material is not None:
            return bool(self.material.get("tls")) and not self.insecure
        return self.keys is not None and not self.insecure

    def identity_files(self) -> tuple[Path, Path]:
        """This process's certificate and private key in the keys folder."""
        return self._files()

    def _files(self) -> tuple[Path, Path]:
        if self.role in ("router", "viewer"):
            return self.keys / f"{self.role}.pem", self.keys / f"{self.role}.key"
        return (
            self.keys / self.pair / f"{self.role}.pem",
            self.keys / self.pair / f"{self.role}.key",
        )

    def check(self) -> Security:
        """Fail with one line when the keys folder lacks what this process needs, or a
        robot process would sign nothing without being told ``--unsigned``."""
        if self.hub not in HUBS:
            raise ConfigError(f"--hub must be one of {', '.join(HUBS)}; got {self.hub!r}")
        if self.hub == self.role and self.role != "router":  # routers may peer
            raise ConfigError(f"--hub {self.hub}: a process is not its own hub")
        if self.unsigned and (self.keys is not None or self.material is not None):
            raise ConfigError("--unsigned with --keys: the keys' secret would sign nothing")
        if self.keys is None and self.material is None:
            if self.role in SIGNING_ROLES and not self.unsigned:
                raise ConfigError(
                    "no key material: every message would be unsigned, and anyone on the "
                    "bus could drive the robots (give --keys DIR from 'rendezvous keys'; "
                    "--unsigned runs without, on loopback only)"
                )
            return self
        if self.keys is None:
            return self
        from common.core.files import refuse_shared_folder, refuse_untrusted_file

        refuse_shared_folder(self.keys, "--keys")
        if self.role not in ("router", "viewer"):
            refuse_shared_folder(self.keys / self.pair, "--keys")
        need = [self.keys / "ca.pem", *self._files()]
        if self.role not in ("router", "viewer"):
            need.append(self.keys / self.pair / "pair.key")
        missing = [str(p) for p in need if not p.is_file()]
        if missing:
            raise ConfigError(
                f"--keys {self.keys}: missing {missing[0]} (make the material with "
                f"'rendezvous keys {self.keys} --pair {self.pair}')"
            )
        for path in need:  # nobody else's, the secrets yours alone (ssh's StrictModes)
            refuse_untrusted_file(path, "--keys", secret=path.suffix == ".key")
        return self

    def secret(self) -> bytes | None:
        """The pair's message secret (None without keys, or for the router and viewer)."""
        if self.role in ("router", "viewer"):
            return None
        if self.material is not None:
            return bytes(self.material["secret"])
        if self.keys is None:
            return None
        return read_secret(self.keys / self.pair / "pair.key")

    def tls_config(self, listening: bool, connecting: bool) -> dict:
        """``transport/link/tls`` of this process: mutual TLS under the keys' CA (the
        peer's name is its certificate's, not its address: no name check on connect;
        the hub's identity is checked apart, :mod:`common.security.hub`)."""
        conf = {"enable_mtls": True, "verify_name_on_connect": False}
        if self.material is not None:  # in memory: handed to zenoh as base64
            m = {
                k: base64.b64encode(bytes(self.material[k])).decode() for k in ("ca", "cert", "key")
            }
            conf["root_ca_certificate_base64"] = m["ca"]
            if listening:
                conf.update(listen_certificate_base64=m["cert"], listen_private_key_base64=m["key"])
            if connecting:
                conf.update(
                    connect_certificate_base64=m["cert"], connect_private_key_base64=m["key"]
                )
            return conf
        cert, key = self._files()
        conf["root_ca_certificate"] = str(self.keys / "ca.pem")
        if listening:
            conf.update(listen_certificate=str(cert), listen_private_key=str(key))
        if connecting:
            conf.update(connect_certificate=str(cert), connect_private_key=str(key))
        return conf


def is_loopback(endpoint: str) -> bool:
    """Whether a Zenoh endpoint (``proto/host:port``) stays on this machine."""
    try:
        host = endpoint.split("/", 1)[1].rsplit(":", 1)[0]
    except IndexError:
        return False
    return is_loopback_host(host)


def endpoint_address(endpoint: str) -> tuple[str, int]:
    """``(host, port)`` of ``PROTO/HOST:PORT`` (``[v6]`` unbracketed; metadata after ``?``
    or ``#`` ignored).

    Raises:
        ValueError: no ``HOST:PORT`` there.
    """
    try:
        addr = str(endpoint).split("/", 1)[1].split("?", 1)[0].split("#", 1)[0]
    except IndexError:
        raise ValueError(f"not an endpoint: {endpoint!r}") from None
    host, _, port = addr.rpartition(":")
    return host.strip("[]"), int(port)


def is_loopback_host(host: str) -> bool:
    """Whether ``host`` (a name or an address, no port) stays on this machine."""
    host = host.strip("[]").lower()
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


PROTOCOLS = ("tcp", "tls", "udp", "quic", "ws", "unixsock-stream")


def validate_endpoint(ep: str) -> None:
    """A Zenoh endpoint ``PROTO/HOST:PORT`` (``unixsock-stream/PATH``), or ConfigError."""
    proto, sep, addr = str(ep).partition("/")
    addr = addr.split("?", 1)[0].split("#", 1)[0]
    if not sep or proto not in PROTOCOLS or not addr:
        raise ConfigError(
            f"endpoint {ep!r}: expected PROTO/HOST:PORT with PROTO one of "
            f"{', '.join(PROTOCOLS)} (e.g. tls/127.0.0.1:7447)"
        )
    if proto == "unixsock-stream":
        return
    host, colon, port = addr.rpartition(":")
    if not colon or not host.strip("[]") or not port.isdigit() or not 0 <= int(port) < 65536:
        raise ConfigError(f"endpoint {ep!r}: expected {proto}/HOST:PORT with a port 0-65535")


def check_endpoints(endpoints, sec: Security) -> None:
    """Every endpoint well formed; with keys, every endpoint is TLS; without, none is TLS
    and every one is on loopback unless ``--insecure``."""
    for ep in endpoints:
        validate_endpoint(ep)
        proto = ep.split("/", 1)[0]
        if not sec.tls and proto in ("tls", "quic"):
            raise ConfigError(
                f"endpoint {ep}: {proto} needs the certificates of a keys folder "
                "(--keys DIR from 'rendezvous keys')"
            )
        if sec.tls and proto != "tls":
            raise ConfigError(
                f"endpoint {ep}: with --keys the transport is TLS (tls/HOST:PORT); "
                "plain tcp needs --insecure"
            )
        if sec.unsigned and not is_loopback(ep):
            raise ConfigError(
                f"refusing {ep} with --unsigned: unsigned messages stay on loopback "
                "(give --keys DIR from 'rendezvous keys')"
            )
        if not sec.tls and not sec.insecure and not is_loopback(ep):
            raise ConfigError(
                f"refusing {ep} without keys: anyone who reaches it could drive the robots "
                "(give --keys DIR from 'rendezvous keys', or --insecure)"
            )


_SUBSCRIBE = ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"]
_ALL = ["put", "delete", "declare_subscriber", "query", "declare_queryable", "reply",
        "liveliness_token", "declare_liveliness_subscriber", "liveliness_query"]  # fmt: skip


def _agent_rules(p: str, role: str) -> list:
    """What agent ``role`` of pair prefix ``p`` may send into the network."""
    peer_out, peer_in = ("ee_state", "base_phase") if role == "arm" else ("base_phase", "ee_state")
    served = [f"{p}/{role}/stats", f"{p}/{role}/join"]
    if role == "arm":  # decentralized offline: the arm serves the meeting point
        served.append(f"{p}/coordinator/meeting_point")
    # peer/arm_world: the arm's joints for the base's simulated cameras (sensing = camera:
    # the simulator's ground truth to render, never the base controller's input)
    out, inp = ([f"{p}/peer/arm_world"], []) if role == "arm" else ([], [f"{p}/peer/arm_world"])
    other = "base" if role == "arm" else "arm"
    rules = [
        (["put"], [f"{p}/{role}/state", f"{p}/peer/{peer_out}", *out]),
        (["liveliness_token"], [f"{p}/{role}/alive"]),
        (
            _SUBSCRIBE,
            [
                f"{p}/{role}/cmd",
                f"{p}/peer/{peer_in}",
                f"{p}/coordinator/alive/*",
                f"{p}/coordinator/heartbeat",
                # the autonomous pair: each hears the other's state and liveliness
                f"{p}/{other}/state",
                f"{p}/{other}/alive",
                *inp,
            ],
        ),
        (["declare_queryable", "reply"], served),
    ]
    if role == "base":
        rules.append((["query"], [f"{p}/coordinator/meeting_point"]))
    else:  # the autonomous pair's handshake: the arm asks, the base answers
        rules.append((["query"], [f"{p}/base/join"]))
    return rules


def _coordinator_rules(p: str) -> list:
    return [
        (["put"], [f"{p}/arm/cmd", f"{p}/base/cmd", f"{p}/coordinator/heartbeat"]),
        (["liveliness_token"], [f"{p}/coordinator/alive/*"]),
        (_SUBSCRIBE, [f"{p}/arm/state", f"{p}/base/state", f"{p}/*/alive", f"{p}/peer/*"]),
        (["query"], [f"{p}/arm/stats", f"{p}/base/stats", f"{p}/arm/join", f"{p}/base/join"]),
        (["declare_queryable", "reply"], [f"{p}/coordinator/meeting_point"]),
    ]


def acl_config(pairs, hub: str) -> dict:
    """Zenoh ``access_control`` for the node every process connects to: ``hub`` is
    ``coordinator`` (the embedded topology: the coordinator listens, the agents are its
    clients) or ``router`` (every process a client of a router). Everything not
    allowed is denied; an authenticated peer receives what is routed to it on its
    pair's keys; ``viewer`` may only subscribe."""
    rules, subjects, policies = [], [], []

    def add(subject_id: str, cn: str, grants: list) -> None:
        subjects.append({"id": subject_id, "cert_common_names": [cn]})
        ids = []
        for k, (messages, keys) in enumerate(grants):
            rid = f"{subject_id}-in-{k}"
            rules.append({"id": rid, "permission": "allow", "flows": ["ingress"],
                          "messages": messages, "key_exprs": keys})  # fmt: skip
            ids.append(rid)
        policies.append({"subjects": [subject_id], "rules": [*ids, "egress"]})

    for pair in pairs:
        p = f"rendezvous/{pair}"
        for role in ("arm", "base"):
            add(f"{role}-{pair}", cert_name(role, pair), _agent_rules(p, role))
        if hub == "router":
            add(f"coordinator-{pair}", cert_name("coordinator", pair), _coordinator_rules(p))
    add("viewer", "viewer", [(_SUBSCRIBE, [f"rendezvous/{pair}/**" for pair in pairs])])
    rules.append({"id": "egress", "permission": "allow", "flows": ["egress"], "messages": _ALL,
                  "key_exprs": [f"rendezvous/{pair}/**" for pair in pairs]})  # fmt: skip
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }
