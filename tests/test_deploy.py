"""compose.yaml as text: every service's command is a real invocation, every service
mounts only its own key material. tests/test_compose.py runs it in containers (podman),
and test_distributed.py::test_router_topology... runs the same topology as local
processes."""

from pathlib import Path

import pytest

yaml = pytest.importorskip("yaml", reason="PyYAML (dev extra) parses compose.yaml")

from agents.main import agent_parser  # noqa: E402
from coordinator.cli import build_parser  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def compose():
    return yaml.safe_load((ROOT / "compose.yaml").read_text())


def test_services_and_router(compose):
    s = compose["services"]
    assert set(s) == {"keys", "router", "arm", "base", "coordinator", "arm-autonomous",
                      "base-autonomous"}  # fmt: skip
    # the autonomous pair's profile: only the two agents, apart from the default services
    assert {n for n, svc in s.items() if svc.get("profiles")} == {"arm-autonomous",
                                                                 "base-autonomous"}  # fmt: skip
    router = build_parser().parse_args(s["router"]["command"][1:])
    assert router.keys == Path("/keys") and router.listen == ["tls/0.0.0.0:7447"]
    assert not router.insecure and router.pair == "pair0"
    keys = build_parser().parse_args(s["keys"]["command"][1:])
    assert keys.dir == Path("/keys") and keys.pairs == ["pair0"] and "router" in keys.hosts


def _mount(v: str) -> tuple[str, str]:
    """``(source, target)`` of a compose volume (a source may hold ``${VAR:-default}``)."""
    parts = v.rsplit(":", 2) if v.endswith((":ro", ":rw")) else v.rsplit(":", 1)
    return parts[0], parts[1]


def _mounted_keys(svc) -> set:
    return {_mount(v)[1] for v in svc["volumes"] if _mount(v)[1].startswith("/keys")}


def test_each_running_service_mounts_only_its_own_key_material(compose):
    s = compose["services"]
    assert _mounted_keys(s["router"]) == {"/keys/ca.pem", "/keys/router.pem", "/keys/router.key"}
    for name in ("arm", "base", "coordinator", "arm-autonomous", "base-autonomous"):
        role = name.removesuffix("-autonomous")
        assert _mounted_keys(s[name]) == {
            "/keys/ca.pem", f"/keys/pair0/{role}.pem", f"/keys/pair0/{role}.key",
            "/keys/pair0/pair.key",
        }, name  # fmt: skip
    running = [svc for name, svc in s.items() if name != "keys"]
    assert not any("ca.key" in v for svc in running for v in svc["volumes"])


@pytest.mark.parametrize(
    "name", ["arm", "base", "coordinator", "arm-autonomous", "base-autonomous"]
)
def test_every_service_command_is_a_real_cli_invocation(compose, name):
    svc = compose["services"][name]
    cmd = svc["command"]
    assert cmd[0] == "rendezvous"
    if cmd[1] == "agent":
        args = agent_parser(cmd[2]).parse_args(cmd[3:])
        assert cmd[2] == name.removesuffix("-autonomous")
        assert args.autonomous == name.endswith("-autonomous")
    else:
        args = build_parser().parse_args(cmd[1:])
        assert args.no_spawn, "the coordinator must join the agents' containers, not spawn its own"
    assert args.pair == "pair0" and args.connect == ["tls/router:7447"]
    assert args.keys == Path("/keys") and not args.insecure, "every service is secured"
    mounts = {_mount(v)[1]: _mount(v)[0] for v in svc["volumes"]}
    assert (ROOT / mounts[str(args.config)]).is_file()
    assert svc["build"]["context"] == "." and "router" in svc["depends_on"]


def test_mounted_files_are_valid(compose):
    from common.config.scenario import load_scenario

    sc = load_scenario(path=ROOT / "deploy" / "scenario.toml")
    assert sc.sim.duration == 30.0


def test_dockerfile_installs_the_project():
    d = (ROOT / "Dockerfile").read_text()
    assert "ARG BASE=" in d and "FROM ${BASE}" in d
    # from the lock: every dependency at its exact version and hash, from the wheelhouse
    # (no network in the build), then the project's own wheel without resolving anew
    assert "--require-hashes -r requirements.lock" in d and "PIP_NO_INDEX=1" in d
    assert "COPY build/wheelhouse/rendezvous-*.whl" in d and "--no-deps /tmp/wheel/" in d
