"""The Dockerfile, built and run: the image is built with podman on a base made here from Debian's
packages (tests/deploy/podman.py says how and why), then run as deploy/kubernetes/deployment.yaml
runs it — its user, a read-only root, its emptyDir volumes as tmpfs, its environment and resources —
and asked what a cluster and a client ask: /livez, /readyz, a real trial, the HEALTHCHECK, SIGTERM.

The tests that build or run the image are marked ``image`` (``-m image`` selects them, ``-m "not image"``
leaves them out); a full run takes a few minutes, the first on a machine a minute more (the base is
made once and cached). Skipped only where podman cannot run (not root, podman or its helpers not
installed, ``podman info`` failing), saying which; ``HNS_REQUIRE_IMAGE=1`` (set by .ci/run) makes
that a failure.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Iterator

import httpx
import numpy as np
import pytest
import yaml

from hns_core import AnalysisOptions, analyse
from service import __version__
from tests.conftest import free_port
from tests.deploy import podman as pm

DEPLOYMENT = yaml.safe_load((pm.ROOT / "deploy/kubernetes/deployment.yaml").read_text())
TRIAL = pm.ROOT / "examples" / "angles.json"
TAG = "localhost/hns-image-test"


def report(request: pytest.FixtureRequest, line: str) -> None:
    """A line in pytest's output whatever the capture mode: the build's timings belong in CI's log."""
    reporter = request.config.pluginmanager.get_plugin("terminalreporter")
    capture = request.config.pluginmanager.get_plugin("capturemanager")
    if reporter is not None and capture is not None:
        with capture.global_and_fixture_disabled():
            reporter.write_line(f"[image] {line}")


@pytest.fixture(scope="module")
def podman() -> Iterator[pm.Podman]:
    try:
        with pm.confined_podman(pm.cache_dir()) as p:
            yield p
    except pm.PodmanUnavailable as e:
        if os.environ.get("HNS_REQUIRE_IMAGE") == "1":
            pytest.fail(f"the image tests cannot run: {e}; HNS_REQUIRE_IMAGE=1 forbids skipping them")
        pytest.skip(f"the image tests cannot run: {e}; HNS_REQUIRE_IMAGE=1 makes this a failure")


@pytest.fixture(scope="module")
def image(podman: pm.Podman, request: pytest.FixtureRequest) -> Iterator[str]:
    """The image built from the Dockerfile; afterwards every image this made is removed by id."""
    recipe = pm.BaseRecipe.for_dockerfile()
    started = time.monotonic()
    tar, made = pm.base_rootfs(recipe, pm.cache_dir(), podman.home / "debootstrap.log")
    base_s = time.monotonic() - started
    before = podman.image_ids()  # empty: the storage is this run's own
    started = time.monotonic()
    base_id = pm.import_base(podman, recipe, tar)
    import_s = time.monotonic() - started
    build_home = pm.write_build_home(podman.home / "build-home")
    started = time.monotonic()
    try:
        image_id = pm.build_image(podman, f"{TAG}:{os.getpid()}", podman.home / "build.log", build_home)
    finally:
        build_s = time.monotonic() - started
    report(request, f"base {pm.qualified(recipe.name)} {'made with debootstrap' if made else 'from the cache'} in "
           f"{base_s:.0f} s ({tar.name}), imported in {import_s:.0f} s; image built in {build_s:.0f} s "
           f"(storage: {podman.driver})")
    try:
        yield image_id
    finally:
        started = time.monotonic()
        made_here = podman.image_ids() - before
        assert image_id in made_here and base_id in made_here
        podman("rmi", "--force", *sorted(made_here), check=False, timeout=600)
        left = podman.image_ids()
        report(request, f"{len(made_here)} images removed by id in {time.monotonic() - started:.0f} s")
        assert not left & made_here, f"images left behind: {left & made_here}"
        # Nor a container, the build's working containers (--external) included.
        assert not podman("ps", "--all", "--external", "--quiet").stdout.split()


@pytest.fixture(scope="module")
def container(podman: pm.Podman, image: str, request: pytest.FixtureRequest) -> Iterator[tuple[str, str]]:
    """The image running as the Deployment's container does; yields (container id, base URL).
    Removed by id afterwards."""
    port = free_port()
    run = podman("run", "--detach", *pm.run_arguments(DEPLOYMENT, port), image)
    cid = run.stdout.strip().splitlines()[-1]
    url = f"http://127.0.0.1:{port}"
    try:
        started = time.monotonic()

        def live() -> bool:
            try:
                return httpx.get(url + "/livez", timeout=2).status_code == 200
            except httpx.HTTPError:
                return podman("inspect", "--format", "{{.State.Running}}", cid).stdout.strip() != "true"

        # The Deployment's startupProbe allows 2 minutes.
        assert pm.wait_until(live, timeout=120), "no /livez in 2 minutes:\n" + logs(podman, cid)
        state = podman("inspect", "--format", "{{.State.Status}}", cid).stdout.strip()
        assert state == "running", f"the container {state}:\n" + logs(podman, cid)
        report(request, f"container {cid[:12]} answered /livez {time.monotonic() - started:.1f} s after start")
        yield cid, url
    finally:
        podman("rm", "--force", "--time", "0", cid, check=False)
        assert cid not in podman.container_ids()


def logs(podman: pm.Podman, cid: str) -> str:
    done = podman("logs", cid, check=False)
    return done.stdout + done.stderr


@pytest.mark.image
def test_the_image_is_what_kubernetes_expects(podman: pm.Podman, image: str) -> None:
    (config,) = podman.json("image", "inspect", image)
    c = config["Config"]
    pod = DEPLOYMENT["spec"]["template"]["spec"]
    user = f"{pod['securityContext']['runAsUser']}:{pod['securityContext']['runAsGroup']}"
    assert c["User"] == user  # numeric, so runAsNonRoot can verify it
    assert c["Cmd"] == ["python", "-m", "service"]
    assert "8000/tcp" in c["ExposedPorts"]
    health = config.get("Healthcheck")  # kept by --format docker; OCI images have no such field
    assert health and health["Test"][0] == "CMD" and "/livez" in health["Test"][-1], config
    # Only the venv and the runtime library were added to the base: no compiler, no pip cache,
    # nothing of the build's mounts (root's home stays the base's).
    probe = podman("run", "--rm", "--network", "none", "--user", "0", image, "sh", "-c",
                   "ls -A /root; ls /opt; test -e /usr/lib/x86_64-linux-gnu/libgomp.so.1 && echo gomp;"
                   " command -v gcc || true; ls /var/lib/apt/lists | grep -v -x -e lock -e partial || true")
    lines = probe.stdout.split()
    assert ".config" not in lines and "ca-certificates.crt" not in lines, probe.stdout
    assert "venv" in lines and "gomp" in lines and not any(x.endswith("gcc") for x in lines), probe.stdout


@pytest.mark.image
def test_livez_and_readyz(container: tuple[str, str]) -> None:
    _, url = container
    live = httpx.get(url + "/livez", timeout=5)
    assert (live.status_code, live.json()["status"]) == (200, "ok")
    ready = httpx.get(url + "/readyz", timeout=5)
    assert (ready.status_code, ready.json()["status"]) == (200, "ready")


@pytest.mark.image
def test_a_trial_gets_the_forces_the_core_computes(container: tuple[str, str]) -> None:
    _, url = container
    body = json.loads(TRIAL.read_text())
    answer = httpx.post(url + "/v1/inverse-dynamics", json=body, timeout=60)
    assert answer.status_code == 200, answer.text
    got = answer.json()
    options = AnalysisOptions.create(subject=body["subject"], angle_unit=body["angle_unit"])
    theta = np.column_stack([body["theta1"], body["theta2"], body["theta3"]])
    expected = analyse(np.asarray(body["time"]), theta, options).dynamics
    forces = np.column_stack([got["F1"], got["F2"], got["F3"]])
    assert forces.shape == (len(body["time"]), 3)
    scale = np.abs(expected.F).max()
    assert scale > 1  # N·m: a real trial, not zeros
    np.testing.assert_allclose(forces, expected.F, rtol=1e-9, atol=1e-9 * scale)
    np.testing.assert_allclose(np.asarray(got["M"]), expected.M, rtol=1e-9, atol=1e-12)
    assert got["subject"]["mass"] == body["subject"]["mass"]
    assert got["subject"]["height"] == body["subject"]["height"]
    assert got["hns_version"] == __version__


@pytest.mark.image
def test_the_healthcheck_passes_and_can_fail(podman: pm.Podman, container: tuple[str, str],
                                             image: str) -> None:
    cid, _ = container
    check = podman("healthcheck", "run", cid, check=False)
    assert check.returncode == 0, check.stdout + check.stderr
    health = podman.json("inspect", "--format", "{{json .State.Health}}", cid)
    assert health["Status"] == "healthy" and health["Log"][-1]["ExitCode"] == 0, health
    # The same command against a port nothing listens on must fail, or it checks nothing.
    (config,) = podman.json("image", "inspect", image)
    test = config["Healthcheck"]["Test"]
    dead = podman("exec", "--env", f"HNS_PORT={free_port()}", cid, *test[1:], check=False)
    assert dead.returncode != 0


@pytest.mark.image
def test_it_runs_unprivileged_with_only_its_volumes_writable(podman: pm.Podman,
                                                             container: tuple[str, str]) -> None:
    cid, _ = container
    mounts = [m["mountPath"] for m in DEPLOYMENT["spec"]["template"]["spec"]["containers"][0]["volumeMounts"]]
    code = (
        "import errno, json, os, sys\n"
        "def writable(d):\n"
        "    try:\n"
        "        open(os.path.join(d, '.w'), 'w').close(); os.unlink(os.path.join(d, '.w')); return True\n"
        "    except OSError as e:\n"
        "        return errno.errorcode[e.errno]\n"
        "print(json.dumps({'ids': [os.getuid(), os.getgid()], 'caps': open('/proc/self/status').read(),"
        " 'w': {d: writable(d) for d in sys.argv[1:]}}))\n"
    )
    done = podman("exec", cid, "python", "-c", code, "/", "/opt/venv", "/etc", *mounts)
    seen = json.loads(done.stdout)
    assert seen["ids"] == [10001, 10001]
    assert "CapEff:\t0000000000000000" in seen["caps"] and "NoNewPrivs:\t1" in seen["caps"]
    assert {d: seen["w"][d] for d in ("/", "/opt/venv", "/etc")} == dict.fromkeys(("/", "/opt/venv", "/etc"), "EROFS")
    assert all(seen["w"][d] is True for d in mounts), seen["w"]


@pytest.mark.image
def test_its_workers_load_the_kernels_the_image_built(podman: pm.Podman, container: tuple[str, str]) -> None:
    """The Dockerfile builds numba's cache once (HNS_NUMBA_CACHE_SEED) and python -m service copies it into
    NUMBA_CACHE_DIR, the emptyDir /tmp, before the workers start: once they are warm the cache holds exactly
    the seed's files with their times, so no worker compiled a kernel (a compilation writes its index anew)."""
    cid, url = container
    assert httpx.get(url + "/readyz", timeout=5).status_code == 200  # every worker has warmed up
    code = (
        "import json, os, sys\n"
        "def tree(root):\n"
        "    out = {}\n"
        "    for d, _, files in os.walk(root):\n"
        "        for f in files:\n"
        "            st = os.stat(os.path.join(d, f))\n"
        "            out[os.path.relpath(os.path.join(d, f), root)] = [st.st_size, st.st_mtime_ns]\n"
        "    return out\n"
        "print(json.dumps({'seed': tree(os.environ['HNS_NUMBA_CACHE_SEED']),"
        " 'cache': tree(os.environ['NUMBA_CACHE_DIR'])}))\n"
    )
    seen = json.loads(podman("exec", cid, "python", "-c", code).stdout)
    assert any(name.endswith(".nbi") for name in seen["seed"]), sorted(seen["seed"])[:5]
    cache, seed = seen["cache"], seen["seed"]
    differ = sorted(k for k in cache.keys() | seed.keys() if cache.get(k) != seed.get(k))
    assert not differ, differ


@pytest.mark.image
def test_every_log_line_is_json(podman: pm.Podman, container: tuple[str, str]) -> None:
    cid, url = container
    httpx.get(url + "/livez", timeout=5)
    lines = [line for line in logs(podman, cid).splitlines() if line.strip()]
    assert lines
    records = [json.loads(line) for line in lines]  # a plain-text line fails here
    assert all({"ts", "level", "logger", "message"} <= set(r) for r in records)
    assert any(r["logger"] == "hns.access" and r["route"] == "/livez" for r in records)


@pytest.mark.image
def test_sigterm_stops_it_cleanly(podman: pm.Podman, container: tuple[str, str]) -> None:
    """Last, since it stops the container: SIGTERM ends it with status 0 within the pod's grace period."""
    cid, _ = container
    grace = DEPLOYMENT["spec"]["template"]["spec"]["terminationGracePeriodSeconds"]
    started = time.monotonic()
    podman("stop", "--time", str(grace), cid, timeout=grace + 30)
    took = time.monotonic() - started
    state = podman.json("inspect", "--format", "{{json .State}}", cid)
    assert state["Status"] == "exited" and state["ExitCode"] == 0, (state, logs(podman, cid))
    assert took < grace, took  # it stopped on SIGTERM, not on the SIGKILL after the grace period
    assert any(json.loads(line)["message"].startswith("Finished server process")
               for line in logs(podman, cid).splitlines() if line.strip())


def test_the_recipe_is_keyed_by_what_it_is_made_from() -> None:
    recipe = pm.BaseRecipe.for_dockerfile()
    assert (recipe.release, recipe.python) == ("bookworm", "3.11")
    assert pm.qualified(recipe.name) == "docker.io/library/python:3.11-slim-bookworm"
    other = pm.BaseRecipe(recipe.name, recipe.release, "3.12")
    assert other.key() != recipe.key() and pm.BaseRecipe.for_dockerfile().key() == recipe.key()


def test_kubernetes_quantities() -> None:
    assert pm._bytes("64Mi") == 64 * 2**20 and pm._bytes("14Gi") == 14 * 2**30 and pm._bytes("500M") == 5 * 10**8
    assert pm._bytes("1000") == 1000


def test_run_arguments_follow_the_manifest() -> None:
    args = pm.run_arguments(DEPLOYMENT, 12345)
    joined = " ".join(args)
    assert "--user 10001:10001" in joined and "--read-only --read-only-tmpfs=false" in joined
    assert "--tmpfs /tmp:rw,size=1073741824,mode=1777" in joined
    assert "--tmpfs /run/hns/metrics:rw,size=67108864,mode=1777" in joined
    assert "--env HNS_METRICS_DIR=/run/hns/metrics" in joined and "--cap-drop=all" in joined
    # a fieldRef is stood in for, and $(VAR) expanded as the kubelet does
    assert "--env POD_NAMESPACE=default" in joined and ",hns.default.svc.cluster.local" in joined
    assert "--publish 127.0.0.1:12345:8000" in joined
