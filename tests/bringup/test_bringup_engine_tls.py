"""The experiment's engine on a Dask cluster over mutual TLS, as the docs set it up: a CA and
role certificates from ``python -m acld_bringup.certificates``, ``dask scheduler`` and
``dask worker`` started with them, the client configured through distributed's settings.

Scheduler, worker and client are three processes on this host's loopback (the test sends
nothing anywhere else); what makes the run "multi-host" is only the address they are given.
A client with a certificate of another CA is refused; a plain tcp:// scheduler is warned about.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys

import pytest

from acld_bringup.certificates import ROLES, write_cluster_files
from acld_bringup.engine import Engine, EngineError, unencrypted_warning

DASK = shutil.which("dask") or "dask"


def tls_args(folder, role: str) -> list[str]:
    return [
        "--tls-ca-file", str(folder / "ca.pem"),
        "--tls-cert", str(folder / f"{role}.pem"),
        "--tls-key", str(folder / f"{role}-key.pem"),
    ]  # fmt: skip


@pytest.fixture
def tls_cluster(tmp_path, launch):
    folder = tmp_path / "tls"
    made = subprocess.run(
        [sys.executable, "-m", "acld_bringup.certificates", str(folder), "--host", "127.0.0.1"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert made.returncode == 0, made.stderr
    assert oct((folder / "client-key.pem").stat().st_mode & 0o777) == "0o600"
    scheduler_file = tmp_path / "scheduler.json"
    launch(
        [DASK, "scheduler", "--protocol", "tls", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
         "--scheduler-file", str(scheduler_file), *tls_args(folder, "scheduler")],
        name="scheduler",
    )  # fmt: skip
    from support import wait_for

    assert wait_for(lambda: scheduler_file.exists() and scheduler_file.stat().st_size > 0, 60.0)
    address = json.loads(scheduler_file.read_text())["address"]
    assert address.startswith("tls://127.0.0.1:")
    launch(
        [DASK, "worker", address, "--nthreads", "1", "--no-dashboard", *tls_args(folder, "worker")],
        name="worker",
    )
    return folder, address


def test_the_engine_runs_tasks_on_a_tls_cluster_and_a_client_of_another_ca_is_refused(tls_cluster, tmp_path):
    import dask
    import distributed  # noqa: F401 - its settings (distributed.comm.*) are known from here on

    folder, address = tls_cluster
    lines: list[str] = []
    settings = {
        "distributed.comm.require-encryption": True,
        "distributed.comm.tls.ca-file": str(folder / "ca.pem"),
        "distributed.comm.tls.client.cert": str(folder / "client.pem"),
        "distributed.comm.tls.client.key": str(folder / "client-key.pem"),
    }
    with dask.config.set(settings):
        with Engine(scheduler=address, log=lines.append, worker_wait_s=60.0) as engine:
            assert engine.workers == 1
            assert engine.map(math.factorial, [(5,), (6,)], lambda _: None) == [120, 720]
    assert not any("warning" in line for line in lines)  # tls://: no warning
    # A client whose certificate another CA signed (it trusts the cluster's CA, so it could
    # talk, but the scheduler does not know it): the handshake is refused, nothing is sent.
    stranger = write_cluster_files(tmp_path / "stranger", ["127.0.0.1"])
    foreign = {
        **settings,
        "distributed.comm.tls.client.cert": str(stranger["client"]),
        "distributed.comm.tls.client.key": str(stranger["client-key"]),
    }
    with dask.config.set(foreign):
        with pytest.raises(EngineError, match="cannot reach the Dask scheduler") as refused:
            with Engine(scheduler=address, log=lines.append, connect_timeout_s=5.0):
                pass
    assert "TypeError" not in str(refused.value)  # refused by the scheduler, not misconfigured


def test_the_certificate_command_refuses_to_overwrite_and_names_what_exists(tmp_path):
    paths = write_cluster_files(tmp_path / "tls", ["127.0.0.1", "lab-node"])
    assert sorted(paths) == sorted(["ca", "ca-key", *(f"{r}{s}" for r in ROLES for s in ("", "-key"))])
    again = subprocess.run(
        [sys.executable, "-m", "acld_bringup.certificates", str(tmp_path / "tls"), "--host", "127.0.0.1"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert again.returncode == 2 and again.stderr.startswith("error: refusing to overwrite ")
    from cryptography import x509

    cert = x509.load_pem_x509_certificate((tmp_path / "tls" / "worker.pem").read_bytes())
    names = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert [str(n.value) for n in names] == ["127.0.0.1", "lab-node"]


def test_a_plain_tcp_scheduler_is_warned_about_before_anything_is_sent():
    from distributed import LocalCluster

    lines: list[str] = []
    with LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=None, host="127.0.0.1") as cluster:
        with Engine(scheduler=cluster.scheduler_address, log=lines.append):
            pass
    assert lines[0] == unencrypted_warning(cluster.scheduler_address)
    assert "whoever can reach that port can run code on every worker" in lines[0]
    assert os.environ.get("DASK_DISTRIBUTED__COMM__REQUIRE_ENCRYPTION") is None
