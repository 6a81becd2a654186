"""blendsynth batch when the farm misbehaves: missing extras, wrong scheduler addresses, dying workers, SIGTERM."""

from __future__ import annotations

import http.server
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time

import pytest

from test_plugin_and_recipes import write_recipe_stage
from usd_helpers import ROOT

pytestmark = pytest.mark.slow  # every test here takes seconds: left out of the fast suite (`-m "not slow"`)

CHARS = ["/Chars/Ada", "/Chars/Bram"]


def run_without(module, *argv):
    """The command line in a process where ``module`` cannot be imported (as without the extra)."""
    code = f"import sys; sys.modules[{module!r}] = None\nfrom blendsynth.cli import main\nsys.exit(main(sys.argv[1:]))"
    return subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True)


def one_line_error(res):
    assert res.returncode == 1, (res.returncode, res.stderr)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("blendsynth: error: "), res.stderr
    assert "Traceback" not in res.stderr and "internal error" not in res.stderr
    return lines[0]


@pytest.fixture
def solo(tmp_path):
    stage = tmp_path / "r.usda"
    write_recipe_stage(stage, [("Solo", CHARS, "./solo.usdc")])
    return stage


@pytest.mark.parametrize("module", ["distributed", "dask"])
def test_batch_without_the_batch_extra_says_how_to_install_it(solo, module):
    line = one_line_error(run_without(module, "batch", str(solo)))
    assert f"blendsynth batch needs '{module}'" in line and "pip install 'blendsynth[batch]'" in line
    assert not (solo.parent / "solo.usdc").exists()


def test_pyblish_register_without_pyblish_raises_one_clear_error():
    code = (
        "import sys; sys.modules['pyblish'] = None\n"
        "import blendsynth.hosts.pyblish\n"
        "from blendsynth.errors import BlendsynthError\n"
        "try:\n    blendsynth.hosts.pyblish.register()\n"
        "except BlendsynthError as e:\n    print(e); sys.exit(7)\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 7, res.stderr
    assert "blendsynth.hosts.pyblish needs 'pyblish'" in res.stdout and "pip install 'blendsynth[pyblish]'" in res.stdout


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("address", ["foo", "http://127.0.0.1:9", "tcp://127.0.0.1:x"])
def test_a_scheduler_address_that_is_not_one_is_bad_usage_in_one_line(solo, address):
    before = solo.read_bytes()
    res = run_without("nothing", "batch", str(solo), "--scheduler", address)
    lines = res.stderr.strip().splitlines()  # the error, then argparse's pointer to --help
    assert res.returncode == 2 and len(lines) == 2 and "Traceback" not in res.stderr, res.stderr
    assert (
        lines[0]
        == f"blendsynth batch: error: --scheduler {address}: not a scheduler address; give tcp://HOST:PORT (what `dask scheduler` prints)"
    )
    assert os.listdir(solo.parent) == ["r.usda"] and solo.read_bytes() == before


def test_a_scheduler_port_where_nothing_listens_is_refused_in_one_line(solo):
    line = one_line_error(run_without("nothing", "batch", str(solo), "--scheduler", f"tcp://127.0.0.1:{free_port()}"))
    assert "is the Dask scheduler running there?" in line


def test_an_http_server_given_as_the_scheduler_is_refused_quickly(solo):
    server = http.server.HTTPServer(("127.0.0.1", 0), http.server.SimpleHTTPRequestHandler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        t = time.monotonic()
        line = one_line_error(run_without("nothing", "batch", str(solo), "--scheduler", f"tcp://127.0.0.1:{server.server_port}"))
        assert time.monotonic() - t < 30
    finally:
        server.shutdown()
        server.server_close()  # (its socket: left open, a ResourceWarning)
    assert "something answers there, but not a Dask scheduler" in line


def test_a_ucx_scheduler_without_distributed_ucxx_is_refused_in_one_line(solo):
    line = one_line_error(run_without("distributed_ucxx", "batch", str(solo), "--scheduler", f"ucx://127.0.0.1:{free_port()}"))
    assert "ucx:// needs the distributed-ucxx package" in line and "give the scheduler's tcp:// address" in line
    assert not (solo.parent / "solo.usdc").exists()


def _no_tls_config():
    return {k: v for k, v in os.environ.items() if not k.startswith("DASK_")} | {"DASK_CONFIG": "/nonexistent"}


def test_a_tls_scheduler_without_certificates_is_refused_in_one_line(solo):
    res = subprocess.run(
        [sys.executable, "-m", "blendsynth", "batch", str(solo), "--scheduler", f"tls://127.0.0.1:{free_port()}"],
        capture_output=True,
        text=True,
        env=_no_tls_config(),
    )
    line = one_line_error(res)
    assert "--scheduler tls://127.0.0.1:" in line and "tls:// needs the client's certificates in the Dask configuration" in line
    assert not (solo.parent / "solo.usdc").exists()


@pytest.fixture(scope="module")
def certificate(tmp_path_factory):
    """A self-signed certificate (its own CA) and key: what a farm's TLS scheduler and clients share."""
    folder = tmp_path_factory.mktemp("tls")
    cert, key = folder / "dask.crt", folder / "dask.key"
    subprocess.run(
        ["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "1", "-subj", "/CN=blendsynth-test"]
        + ["-keyout", str(key), "-out", str(cert)],
        check=True,
        capture_output=True,
    )
    return str(cert), str(key)


def _tls_env(cert, key):
    return _no_tls_config() | {
        "DASK_DISTRIBUTED__COMM__TLS__CA_FILE": cert,
        "DASK_DISTRIBUTED__COMM__TLS__CLIENT__CERT": cert,
        "DASK_DISTRIBUTED__COMM__TLS__CLIENT__KEY": key,
    }


@pytest.mark.parametrize("scheme", ["tls", "ws"])
def test_a_tls_or_ws_address_where_nothing_listens_is_refused_in_one_line(solo, certificate, scheme):
    address = f"{scheme}://127.0.0.1:{free_port()}"
    res = subprocess.run(
        [sys.executable, "-m", "blendsynth", "batch", str(solo), "--scheduler", address],
        capture_output=True,
        text=True,
        env=_tls_env(*certificate),
    )
    line = one_line_error(res)
    assert f"--scheduler {address}: connection refused; is the Dask scheduler running there?" in line


def test_a_tls_scheduler_with_the_certificates_configured_runs_the_batch(solo, certificate):
    from distributed import LocalCluster
    from distributed.security import Security

    cert, key = certificate
    security = Security(
        tls_ca_file=cert,
        tls_scheduler_cert=cert,
        tls_scheduler_key=key,
        tls_worker_cert=cert,
        tls_worker_key=key,
        tls_client_cert=cert,
        tls_client_key=key,
        require_encryption=True,
    )
    with LocalCluster(
        n_workers=1, threads_per_worker=1, protocol="tls", host="127.0.0.1", security=security, dashboard_address=None
    ) as cluster:
        assert cluster.scheduler_address.startswith("tls://")
        res = subprocess.run(
            [sys.executable, "-m", "blendsynth", "batch", str(solo), "--scheduler", cluster.scheduler_address],
            capture_output=True,
            text=True,
            env=_tls_env(cert, key),
        )
    assert res.returncode == 0, res.stderr
    assert "1 of 1 recipes converted" in res.stderr and "internal error" not in res.stderr
    assert (solo.parent / "solo.usdc").exists()


try:
    from distributed import WorkerPlugin
except ImportError:  # pragma: no cover - the test extra installs it
    WorkerPlugin = object


class CrashOn(WorkerPlugin):
    """A worker plugin: converting recipe ``prim`` kills the worker process (as the OOM killer would);
    with ``after``, only once that file exists and a moment has passed for its task to report."""

    def __init__(self, prim, after=None):
        self.prim, self.after = prim, after

    def setup(self, worker):
        import time

        from blendsynth.hosts import batch

        real = batch.convert_one

        def convert(task):
            if task.prim_path == self.prim:
                end = time.monotonic() + 120
                while self.after and not os.path.exists(self.after) and time.monotonic() < end:
                    time.sleep(0.1)
                if self.after:
                    time.sleep(3.0)  # (the other recipe's task reports its result to the scheduler)
                os._exit(9)
            return real(task)

        batch.convert_one = convert


def test_a_dying_worker_fails_its_recipe_and_the_others_are_written(tmp_path):
    import dask
    from distributed import Client, LocalCluster

    stage = tmp_path / "r.usda"
    write_recipe_stage(stage, [("Fine", CHARS, "./fine.usdc"), ("Doomed", CHARS, "./doomed.usdc")])
    # Doomed dies only once Fine is written and reported: when the one worker died while Fine was
    # still on it (queued or running beside Doomed, in whichever order the scheduler chose), both
    # were failed as killed ('0 of 2 recipes converted', on loaded machines)
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        with LocalCluster(n_workers=1, threads_per_worker=2, host="127.0.0.1", dashboard_address=None) as cluster:
            with Client(cluster) as client:
                client.register_plugin(CrashOn("/Doomed", after=str(tmp_path / "fine.usdc")), name="crash")
            res = subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "blendsynth",
                    "batch",
                    str(stage),
                    "--scheduler",
                    cluster.scheduler_address,
                    "--retries",
                    "0",
                    "--report",
                    str(tmp_path / "r.json"),
                ],
                capture_output=True,
                text=True,
            )
    assert res.returncode == 1
    assert "Traceback" not in res.stderr and "internal error" not in res.stderr, res.stderr
    assert f"{stage}:/Doomed: the worker converting it died (KilledWorker)" in res.stderr
    assert "1 of 2 recipes converted, 1 failed" in res.stderr
    recs = {r["recipe"]: r for r in json.loads((tmp_path / "r.json").read_text())["recipes"]}
    assert recs[f"{stage}:/Fine"]["outcome"] == "ok" and recs[f"{stage}:/Doomed"]["outcome"] == "failed"
    assert (tmp_path / "fine.usdc").exists() and not (tmp_path / "doomed.usdc").exists()


def test_sigterm_during_a_batch_names_the_results_already_written(tmp_path):
    stage = tmp_path / "r.usda"
    write_recipe_stage(stage, [(f"R{i}", CHARS, f"./r{i}.usdc") for i in range(6)])
    proc = subprocess.Popen(
        [sys.executable, "-m", "blendsynth", "batch", str(stage), "--workers", "1"], stderr=subprocess.PIPE, text=True, cwd=ROOT
    )
    lines = []
    for line in proc.stderr:  # wait for the first result on disk
        lines.append(line)
        if "wrote" in line:
            break
    proc.send_signal(signal.SIGTERM)
    _, rest = proc.communicate(timeout=120)
    text = "".join(lines) + rest
    assert proc.returncode == 128 + signal.SIGTERM, text
    assert "nothing written" not in text
    last = text.strip().splitlines()[-1]
    assert last.startswith("blendsynth: interrupted (SIGTERM) after writing ") and "each complete" in last, text
    written = [f"r{i}.usdc" for i in range(6) if (tmp_path / f"r{i}.usdc").exists()]
    assert written and all(str(tmp_path / w) in last for w in written)


def test_no_recipe_of_a_batch_may_write_what_another_recipe_of_it_reads(tmp_path):
    import shutil

    from usd_helpers import SAMPLES

    for n in ("Ada", "Bram", "sculpt"):
        shutil.copy(os.path.join(SAMPLES, f"{n}.usdc"), tmp_path)
    second = tmp_path / "second.usda"
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "blendsynth",
            "synth",
            "--target",
            str(tmp_path / "sculpt.usdc"),
            "--training",
            str(tmp_path / "Ada.usdc"),
            str(tmp_path / "Bram.usdc"),
            "--output",
            str(tmp_path / "second_out.usdc"),
            "--save-recipe",
            str(second),
            "--quiet",
        ],
        capture_output=True,
        text=True,
    )
    assert res.returncode == 0, res.stderr
    os.remove(tmp_path / "second_out.usdc")
    first = tmp_path / "first.usda"
    write_recipe_stage(first, [("Clobber", CHARS, "./Ada.usdc"), ("OverRecipe", CHARS, "./second.usda"), ("Fine", CHARS, "./fine.usdc")])
    before = {n: (tmp_path / n).read_bytes() for n in ("Ada.usdc", "second.usda", "first.usda")}
    res = subprocess.run(
        [sys.executable, "-m", "blendsynth", "batch", str(first), str(second), "--workers", "1"], capture_output=True, text=True
    )
    assert res.returncode == 1
    assert (
        f"{first}:/Clobber: blendsynth:recipe:output {tmp_path / 'Ada.usdc'} is an input of this batch (a layer {second} uses)"
        in res.stderr
    )
    assert f"{first}:/OverRecipe: blendsynth:recipe:output {second} is an input of this batch (a recipe stage)" in res.stderr
    assert {n: (tmp_path / n).read_bytes() for n in before} == before
    assert (tmp_path / "fine.usdc").exists() and (tmp_path / "second_out.usdc").exists()
    assert "2 of 4 recipes converted, 2 failed" in res.stderr
