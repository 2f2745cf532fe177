"""compose.yaml cannot run here (no Docker engine): check what can be checked. The same
topology runs as local processes in test_distributed.py::test_router_topology... and
test_security.py::test_the_compose_topology_runs_secured_as_local_processes."""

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
    assert set(s) == {"keys", "router", "arm", "base", "coordinator"}
    router = build_parser().parse_args(s["router"]["command"][1:])
    assert router.keys == Path("/keys") and router.listen == ["tls/0.0.0.0:7447"]
    assert not router.insecure
    keys = build_parser().parse_args(s["keys"]["command"][1:])
    assert keys.dir == Path("/keys") and keys.pairs == ["pair0"] and "router" in keys.hosts
    assert s["router"]["depends_on"]["keys"]["condition"] == "service_completed_successfully"


@pytest.mark.parametrize("name", ["arm", "base", "coordinator"])
def test_every_service_command_is_a_real_cli_invocation(compose, name):
    svc = compose["services"][name]
    cmd = svc["command"]
    assert cmd[0] == "rendezvous"
    if cmd[1] == "agent":
        args = agent_parser(cmd[2]).parse_args(cmd[3:])
        assert cmd[2] == name
    else:
        args = build_parser().parse_args(cmd[1:])
        assert args.no_spawn, "the coordinator must join the agents' containers, not spawn its own"
    assert args.pair == "pair0" and args.connect == ["tls/router:7447"]
    assert args.keys == Path("/keys") and not args.insecure, "every service is secured"
    mounts = {v.split(":")[1]: v.split(":")[0] for v in svc["volumes"]}
    assert mounts["/keys"] == "keys"
    assert (ROOT / mounts[str(args.config)]).is_file()
    assert svc["build"] == "." and "router" in svc["depends_on"]


def test_mounted_files_are_valid(compose):
    from common.config.scenario import load_scenario

    sc = load_scenario(path=ROOT / "deploy" / "scenario.toml")
    assert sc.sim.duration == 30.0


def test_dockerfile_installs_the_project():
    d = (ROOT / "Dockerfile").read_text()
    for pkg in ("common", "agents", "coordinator"):
        assert f"COPY {pkg} ./{pkg}" in d
    # from the lock: every dependency at its exact version and hash, nothing resolved anew
    assert "--require-hashes -r requirements.lock" in d and "--no-deps ." in d
