"""``make compose-demo``: compose.yaml for real — the keys, the router, the arm, the base
and the coordinator, each its own container on its own network address, over mutual
TLS with access control — running the online scheme once.

Steps (progress on stderr): the base image (where no registry is reachable: Debian's
packages through mmdebstrap, imported into podman), the wheelhouse from the lock, the
project image, the keys, the router and the agents, the coordinator's run; its run
folder is copied to ``runs/compose-<time>/`` and everything is torn down. Exit 0 when
the run met, 1 when it did not, 2 when no container engine can run it here (one line).

Environment: ``BASE`` — the base image (default: the public ``python:3.11-slim`` with
Docker, the locally made ``localhost/rendezvous-base:bookworm`` with podman);
``COMPOSE_DEMO_KEEP=1`` leaves the deployment up.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BUILD = ROOT / "build"
LOCAL_BASE = "localhost/rendezvous-base:bookworm"
SERVICES = ("router", "arm", "base")
# Debian packages of the local base: Python with venv, and the OpenMP runtime Pinocchio
# links against (the Dockerfile adds it to a public base that lacks it)
BASE_PACKAGES = ("python3", "python3-venv", "ca-certificates", "libgomp1")


def say(msg: str) -> None:
    print(f"compose-demo: {msg}", file=sys.stderr, flush=True)


class UnavailableError(Exception):
    """No container engine that can run the deployment here."""


def engine() -> dict:
    """The container engine and its compose, with the environment they need here."""
    env = dict(os.environ)
    if shutil.which("podman"):
        compose = shutil.which("podman-compose") or str(
            Path(sys.executable).parent / "podman-compose"
        )
        if not Path(compose).exists():
            raise UnavailableError(
                "podman is here but podman-compose is not (pip install podman-compose)"
            )
        conf = BUILD / "compose" / "containers.conf"
        conf.parent.mkdir(parents=True, exist_ok=True)
        # runc (crun fails on hybrid cgroups here); no default ulimits (setrlimit is refused)
        runtime = 'runtime = "runc"\n' if shutil.which("runc") else ""
        conf.write_text(f"[containers]\ndefault_ulimits = []\n[engine]\n{runtime}")
        env.setdefault("CONTAINERS_CONF", str(conf))
        return {"cli": "podman", "compose": [compose], "env": env, "base": LOCAL_BASE}
    if shutil.which("docker"):
        probe = subprocess.run(["docker", "info"], capture_output=True, text=True)
        if probe.returncode != 0:
            raise UnavailableError("docker is here but no Docker engine answers (docker info)")
        return {"cli": "docker", "compose": ["docker", "compose"], "env": env,
                "base": "python:3.11-slim"}  # fmt: skip
    raise UnavailableError("neither podman nor docker is installed")


def run(cmd, eng, **kw) -> subprocess.CompletedProcess:
    kw.setdefault("check", True)
    return subprocess.run([str(c) for c in cmd], cwd=ROOT, env=eng["env"], **kw)


def base_image(eng) -> str:
    """The base image: BASE, or the local Debian one, made when missing."""
    base = os.environ.get("BASE") or eng["base"]
    if base != LOCAL_BASE:
        return base
    have = run([eng["cli"], "image", "exists", base], eng, check=False).returncode == 0
    if have:
        return base
    if not shutil.which("mmdebstrap"):
        raise UnavailableError("no base image and no mmdebstrap to make one (apt install it)")
    say("making the base image from Debian's packages (mmdebstrap, about a minute)")
    tar = BUILD / "compose" / "rootfs.tar"
    run(["mmdebstrap", "--quiet", "--variant=minbase",
         f"--include={','.join(BASE_PACKAGES)}", "bookworm", tar], eng)  # fmt: skip
    run([eng["cli"], "import", tar, base], eng, stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL)  # fmt: skip
    tar.unlink()
    return base


def image_lock(lock: str, leave_out: set[str]) -> str:
    """The lock without what only the packages ``leave_out`` (normalized names) need: the
    image's lock — the same versions and hashes, every other dependency kept.

    A package is left out when it is one of ``leave_out`` or when everything it is there
    for (its ``# via`` lines) is left out."""
    blocks, order = {}, []
    for block in re.split(r"\n(?=[a-z0-9])", lock.strip("\n")):
        name = block.split("==", 1)[0].strip()
        if "==" not in block.splitlines()[0]:  # the header comments
            order.append((None, block))
            continue
        tail = block.split("# via", 1)[-1] if "# via" in block else ""
        via = re.findall(r"^[\s#]*([a-z0-9][a-z0-9._-]*)", tail, re.M)
        blocks[name] = set(via)
        order.append((name, block))
    out = set(leave_out)
    grown = True
    while grown:
        grown = False
        for name, parents in blocks.items():
            if name not in out and parents and parents <= out:
                out.add(name)
                grown = True
    return "\n".join(b for n, b in order if n not in out) + "\n"


def _extra(name: str) -> set[str]:
    """The normalized names of an optional-dependency group of pyproject.toml."""
    import tomllib

    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    return {re.split(r"[\[<>=!~ ;]", d, maxsplit=1)[0].lower().replace("_", "-")
            for d in deps[name]}  # fmt: skip


def wheelhouse(eng) -> None:
    """Every wheel of the image's lock (hashes checked) and the project's own, for an
    offline build. The image leaves out the ros2 extra (the ROS 2 wheels pull sdist-only
    build tools, and no container here drives a ROS 2 robot)."""
    wh = BUILD / "wheelhouse"
    wh.mkdir(parents=True, exist_ok=True)
    say("the wheelhouse from the lock")
    lock = image_lock((ROOT / "requirements.lock").read_text(), _extra("ros2"))
    (wh / "image.lock").write_text(lock)
    pip = [sys.executable, "-m", "pip", "-q"]
    run([*pip, "download", "--require-hashes", "-r", wh / "image.lock", "--only-binary=:all:",
         "-d", wh], eng, stderr=subprocess.DEVNULL)  # fmt: skip
    for old in wh.glob("rendezvous-*.whl"):
        old.unlink()
    run([*pip, "wheel", "--no-deps", "-w", wh, "."], eng, stdout=subprocess.DEVNULL)
    kernels(wh / "aot")


def kernels(dest: Path) -> None:
    """The host's kernels compiled ahead of time (``make`` builds them), for the image to
    take instead of compiling numba's there: copied into ``dest`` when current (the
    image checks their stamp against its own install and compiles numba's if it differs);
    ``dest`` left empty otherwise."""
    sys.path.insert(0, str(ROOT))
    from common.compiled import aot

    shutil.rmtree(dest, ignore_errors=True)
    dest.mkdir(parents=True)
    (dest / ".keep").touch()  # the Dockerfile's COPY needs the folder to hold something
    module, meta = aot.module_path(), aot.meta_path()
    if aot.current():
        shutil.copyfile(module, dest / module.name)
        shutil.copyfile(meta, dest / meta.name)
    else:
        say("no current kernels compiled ahead of time here (make builds them): the image "
            "compiles numba's")  # fmt: skip


IMAGE = "localhost/rendezvous:latest"


def _image_id(eng, name: str) -> str | None:
    """The id of the image tagged ``name``, or None."""
    p = run([eng["cli"], "image", "inspect", "--format", "{{.Id}}", name], eng, check=False,
            capture_output=True, text=True)  # fmt: skip
    return (p.stdout.strip() or None) if p.returncode == 0 else None


def deploy(eng, base: str) -> dict:
    """Build, bring up, run once; the coordinator's summary."""
    env = eng["env"]
    env["BASE"] = base
    keys, runs = BUILD / "compose" / "keys", BUILD / "compose" / "runs"
    env["KEYS"], env["RUNS"] = str(keys), str(runs)
    compose = [*eng["compose"], "-f", "compose.yaml"]
    say(
        f"building the project image on {base} (with the host's kernels compiled ahead of "
        "time, or numba's compiled in it)"
    )
    before = _image_id(eng, IMAGE)
    run([eng["cli"], "build", "-q", "--build-arg", f"BASE={base}", "-t", IMAGE, "."], eng,
        stdout=subprocess.DEVNULL)  # fmt: skip
    if before and before != _image_id(eng, IMAGE):  # the last build's image, now untagged
        run([eng["cli"], "rmi", before], eng, check=False, stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL)  # fmt: skip
    shutil.rmtree(keys, ignore_errors=True)
    shutil.rmtree(runs, ignore_errors=True)
    keys.mkdir(parents=True, mode=0o700)
    runs.mkdir(parents=True)
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    say("the keys (a one-shot container; ca.key stays in build/compose/keys)")
    run([*compose, "run", "--rm", "keys"], eng, **quiet)
    say("the router and the two agents, each its own container")
    run([*compose, "up", "-d", *SERVICES], eng, **quiet)
    say("the coordinator: the online scheme once, through the router (30 s simulated)")
    # --no-deps: the services it depends on are up; compose would otherwise recreate them
    # (the router too, under the agents' feet)
    p = run([*compose, "run", "--rm", "--no-deps", "coordinator"], eng, check=False,
            capture_output=True, text=True)  # fmt: skip
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("{")]
    if not lines:
        raise RuntimeError(f"the coordinator wrote no summary (exit {p.returncode}): "
                           f"{p.stderr.strip().splitlines()[-1:] or ''}")  # fmt: skip
    return json.loads(lines[-1])


def main(argv=None) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="compose_demo", description=__doc__.split("\n\n")[0])
    only = "only build build/wheelhouse (every locked wheel, the project's own)"
    p.add_argument("--wheelhouse", action="store_true", help=only)
    if p.parse_args(argv).wheelhouse:
        wheelhouse({"env": dict(os.environ)})
        return 0
    try:
        eng = engine()
        base = base_image(eng)
    except UnavailableError as exc:
        print(f"compose-demo: cannot run here: {exc}", file=sys.stderr)
        return 2
    compose = [*eng["compose"], "-f", "compose.yaml"]
    try:
        wheelhouse(eng)
        written = deploy(eng, base)
    except (subprocess.CalledProcessError, RuntimeError) as exc:
        print(f"compose-demo: failed: {exc}", file=sys.stderr)
        return 1
    finally:
        if os.environ.get("COMPOSE_DEMO_KEEP") != "1":
            say("tearing down")
            run([*compose, "down", "-t", "2"], eng, check=False, stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL)  # fmt: skip
    runs_root = Path(os.environ.get("RENDEZVOUS_RUNS") or ROOT / "runs")
    out = runs_root / f"compose-{time.strftime('%Y%m%d-%H%M%S')}"
    shutil.copytree(BUILD / "compose" / "runs" / "compose", out)
    summary = json.loads((out / "summary.json").read_text())
    met = bool(summary["rendezvous"]["success"])
    xy = summary["rendezvous"]["xy_distance"] * 1e3
    say(f"run folder: {out} — {'met' if met else 'did not meet'} "
        f"({xy:.2f} mm, {summary['steps']} ticks)")  # fmt: skip
    print(json.dumps({"out": str(out), "met": met, "steps": written.get("steps")}))
    return 0 if met else 1


if __name__ == "__main__":
    sys.exit(main())
