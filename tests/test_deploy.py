"""compose.yaml cannot run here (no Docker engine): check what can be checked. The same
topology runs as local processes in test_distributed.py::test_router_topology..."""

from pathlib import Path

import pytest

yaml = pytest.importorskip("yaml", reason="PyYAML (dev extra) parses compose.yaml")

from agents.main import agent_parser  # noqa: E402
from common.transport import zenoh_config  # noqa: E402
from coordinator.cli import build_parser  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def compose():
    return yaml.safe_load((ROOT / "compose.yaml").read_text())


def test_services_and_router(compose):
    s = compose["services"]
    assert set(s) == {"router", "arm", "base", "coordinator"}
    assert s["router"]["image"].startswith("eclipse/zenoh")
    assert "--listen" in s["router"]["command"]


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
    assert args.pair == "pair0"
    mounts = {v.split(":")[1]: v.split(":")[0] for v in svc["volumes"]}
    for path in (str(args.zenoh_config), str(args.config)):
        assert path in mounts, f"{path} is not mounted into {name}"
        assert (ROOT / mounts[path]).is_file()
    assert svc["build"] == "." and "router" in svc["depends_on"]


def test_mounted_files_are_valid(compose):
    from common.scenario import load_scenario

    sc = load_scenario(path=ROOT / "deploy" / "scenario.toml")
    assert sc.sim.duration == 30.0
    conf = zenoh_config(config_file=ROOT / "deploy" / "zenoh-client.json5")
    text = str(conf)
    assert "router:7447" in text and "client" in text


def test_dockerfile_installs_the_project():
    d = (ROOT / "Dockerfile").read_text()
    for pkg in ("common", "agents", "coordinator"):
        assert f"COPY {pkg} ./{pkg}" in d
    assert "pip install" in d
