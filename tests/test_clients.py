"""The Godot and JavaScript clients learn Mountain-Car through navbot serve.

Each test starts a server, runs the real client (a headless Godot 3 scene in GDScript, or
Node's built-in test runner on clients/js/test/), and checks the figures it reports:
the greedy policy from fixed starts must beat the untrained brain by a measured margin,
and the brain's counters must match what the client sent.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

from navbot.serve import ServeConfig, ServerThread

ROOT = Path(__file__).resolve().parents[1]

# Measured (3 seeds, 1500 frames of 16 cars, greedy mean steps from 50 uniform starts,
# default "planning" preset): untrained 188.8 / 192.4 / 180.5, trained 64.5 / 54.5 / 50.7,
# gains 124.4 / 137.9 / 129.8. Asserted: a gain of at least 60 steps, about half the
# smallest gain seen.
GODOT_MARGIN = 60.0


def _godot() -> str:
    """The godot3-server binary, installed with apt when missing (CI runs as root)."""
    found = shutil.which("godot3-server")
    if found:
        return found
    if shutil.which("apt-get") is None or os.geteuid() != 0:
        pytest.skip("godot3-server is missing and apt-get (as root) is unavailable to install it")
    cmd = ["apt-get", "install", "-y", "-q", "godot3-server"]
    env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
    if subprocess.run(cmd, capture_output=True, env=env, timeout=600).returncode != 0:
        subprocess.run(["apt-get", "update", "-q"], capture_output=True, env=env, timeout=600)
        p = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
        assert p.returncode == 0, f"apt-get install godot3-server failed:\n{p.stderr[-2000:]}"
    found = shutil.which("godot3-server")
    assert found, "apt-get installed godot3-server but it is not on PATH"
    return found


@pytest.mark.slow  # about 10-15 s: 24,000 transitions through a real Godot
def test_godot_scene_learns_mountain_car(tmp_path):
    godot = _godot()
    project = tmp_path / "godot"
    shutil.copytree(ROOT / "clients" / "godot", project)  # Godot writes into its project
    with ServerThread(ServeConfig(port=0)) as st:
        env = dict(os.environ, NAVBOT_PORT=str(st.port), NAVBOT_SEED="0", HOME=str(tmp_path))
        env["NAVBOT_TIMEOUT_MSEC"] = "300000"  # the first act may wait for numba to compile
        p = subprocess.run(
            [godot, "--fixed-fps", "60", "--path", str(project)],
            capture_output=True,
            text=True,
            env=env,
            timeout=300,
        )
    lines = [x for x in p.stdout.splitlines() if x.startswith("NAVBOT_RESULT ")]
    assert p.returncode == 0 and lines, f"godot exited {p.returncode}:\n{p.stdout}\n{p.stderr}"
    res = json.loads(lines[-1].split(" ", 1)[1])
    assert res["sent"] == res["ticks"] == res["frames"] * res["cars"]
    assert res["transitions"] + res["dropped"] + res["pending"] == res["sent"]
    assert res["trained"] <= res["untrained"] - GODOT_MARGIN, res
    # reward_act: 1 act + 20 reward_acts, then a terminal reward; each reward a transition
    assert res["probe_ticks"] == 21 and res["probe_transitions"] == 21, res


def test_js_client_learns_mountain_car():
    node = shutil.which("node")
    if node is None:
        pytest.skip("node is not installed: the JS client test needs Node >= 18")
    with ServerThread(ServeConfig(port=0)) as st:
        env = dict(os.environ, NAVBOT_PORT=str(st.port), NAVBOT_SEED="0")
        out = _node_test(node, ["test/"], env, passed=2, timeout=300)
    assert "navbot-js: seed 0" in out


def test_js_client_over_websocket():
    """The JS client's browser transport (WebSocket) against --websocket-port."""
    node = shutil.which("node")
    if node is None:
        pytest.skip("node is not installed: the JS client test needs Node >= 18")
    pytest.importorskip("websockets", reason="the WebSocket transport needs navbot[websocket]")
    version = subprocess.run([node, "--version"], capture_output=True, text=True).stdout
    major = int(version.strip().lstrip("v").split(".")[0])
    flags = ["--experimental-websocket"] if major < 22 else []
    with ServerThread(ServeConfig(port=0, websocket_port=0)) as st:
        env = dict(os.environ, NAVBOT_WS_URL=f"ws://127.0.0.1:{st.server.websocket_port}")
        _node_test(node, [*flags, "test/websocket.test.js"], env, passed=1, timeout=120)


def _node_test(node: str, args: list, env: dict, passed: int, timeout: float) -> str:
    """Run ``node --test`` in clients/js; all of its ``passed`` tests must pass."""
    flags = [a for a in args if a.startswith("--")]
    files = [a for a in args if not a.startswith("--")]
    p = subprocess.run(
        [node, *flags, "--test", *files],
        cwd=ROOT / "clients" / "js",
        capture_output=True,
        text=True,
        env=env,
        timeout=timeout,
    )
    assert p.returncode == 0, p.stdout + p.stderr
    assert f"# pass {passed}" in p.stdout and "# fail 0" in p.stdout, p.stdout
    return p.stdout
