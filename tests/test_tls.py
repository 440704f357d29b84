"""Studies on a TLS Dask cluster (issue 16): a scheduler and a worker as separate processes on 127.0.0.1
with certificates of a CA made here, a study through them equal to the serial run, and every way a
client can get TLS wrong refused in one line (no traceback)."""

import datetime
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import NameOID

from nfsim.cli import main
from nfsim.study import StudyError, load_scenario, run_study
from nfsim.study.cluster import ClientTLS, InsecureSchedulerWarning, Scheduler, is_loopback

ROOT = Path(__file__).resolve().parents[1]

TINY = """
[study]
name = "tls"
seed = 16
trajectories = 2
batch = 1
schemes = ["adaptive", "genie"]
figure = "r0"

[link]
kappa = 0.5
duration = 0.05

[sweep]
r0 = [15.0, 35.0]
"""


def _env():
    """This worktree's nfsim on the path, and no TLS settings of Dask's own inherited from the caller."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("DASK_DISTRIBUTED__COMM__")}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])
    env["DASK_DISTRIBUTED__WORKER__DAEMON"] = "False"
    return env


def _name(cn):
    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, cn)])


def _issue(folder, stem, subject, issuer=None):
    """A P-256 key and a certificate for ``subject`` signed by ``issuer`` (self-signed CA when None)."""
    key = ec.generate_private_key(ec.SECP256R1())
    is_ca = issuer is None
    issuer_name, issuer_key = (_name(subject), key) if is_ca else (issuer[0].subject, issuer[1])
    now = datetime.datetime.now(datetime.timezone.utc)
    builder = (x509.CertificateBuilder().subject_name(_name(subject)).issuer_name(issuer_name)
               .public_key(key.public_key()).serial_number(x509.random_serial_number())
               .not_valid_before(now - datetime.timedelta(minutes=5)).not_valid_after(now + datetime.timedelta(days=1))
               .add_extension(x509.BasicConstraints(ca=is_ca, path_length=None), critical=True)
               .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), critical=False)
               .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(issuer_key.public_key()),
                              critical=False))
    if is_ca:
        builder = builder.add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True,
                                                      content_commitment=False, key_encipherment=False,
                                                      data_encipherment=False, key_agreement=False,
                                                      encipher_only=False, decipher_only=False), critical=True)
    cert = builder.sign(issuer_key, hashes.SHA256())
    (folder / f"{stem}.pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    key_path = folder / f"{stem}.key"
    key_path.write_bytes(key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                           serialization.NoEncryption()))
    key_path.chmod(0o600)
    return cert, key


@pytest.fixture(scope="module")
def certs(tmp_path_factory):
    """The cluster's CA and its scheduler, worker and client certificates; another CA and its 'intruder'."""
    folder = tmp_path_factory.mktemp("certs")
    ca = _issue(folder, "ca", "nfsim test CA")
    for node in ("scheduler", "worker", "client"):
        _issue(folder, node, node, ca)
    other = _issue(folder, "other-ca", "another CA")
    _issue(folder, "intruder", "intruder", other)
    return folder


def _tls_args(certs, node):
    return ["--tls-ca-file", str(certs / "ca.pem"), "--tls-cert", str(certs / f"{node}.pem"),
            "--tls-key", str(certs / f"{node}.key")]


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def cluster(certs, tmp_path_factory):
    """A TLS scheduler and one TLS worker (separate processes, everything on 127.0.0.1); yields the port."""
    logs = tmp_path_factory.mktemp("cluster-logs")
    port = _free_port()
    procs = []
    try:
        with open(logs / "scheduler.log", "wb") as log:
            procs.append(subprocess.Popen(
                [sys.executable, "-m", "distributed.cli.dask_scheduler", "--protocol", "tls", "--host", "127.0.0.1",
                 "--port", str(port), "--dashboard-address", "127.0.0.1:0", *_tls_args(certs, "scheduler")],
                env=_env(), stdout=log, stderr=subprocess.STDOUT))
        deadline = time.monotonic() + 60
        while True:  # the scheduler listens before the worker and the clients come (their timeouts are short)
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                if procs[0].poll() is not None or time.monotonic() > deadline:
                    pytest.fail("the TLS scheduler did not start: " + (logs / "scheduler.log").read_text()[-2000:])
                time.sleep(0.1)
        with open(logs / "worker.log", "wb") as log:
            procs.append(subprocess.Popen(
                [sys.executable, "-m", "distributed.cli.dask_worker", f"tls://127.0.0.1:{port}", "--nthreads", "1",
                 "--nworkers", "1", "--host", "127.0.0.1", "--dashboard-address", "127.0.0.1:0", "--preload", "nfsim",
                 *_tls_args(certs, "worker")], env=_env(), stdout=log, stderr=subprocess.STDOUT))
        yield port
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("tls-study") / "tiny.toml"
    path.write_text(TINY)
    return path


@pytest.fixture(scope="module")
def serial(scenario_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("tls-serial") / "out"
    run_study(load_scenario(scenario_file), out, workers=0, progress=False)
    return out


def _run_cli(capsys, *args):
    """``nfsim run`` in-process: (exit status, stderr lines without the progress lines)."""
    try:
        status = main(["run", *map(str, args)])
    except SystemExit as exc:  # argparse
        status = exc.code
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    return status, [line for line in err.splitlines() if not line.startswith("[")]


@pytest.fixture
def no_dask_tls():
    """Dask's own TLS settings unset (they would stand in for the missing options)."""
    import dask
    import distributed  # noqa: F401  (its defaults are in dask.config before the override, so they outlive it)

    keys = ("distributed.comm.tls.ca-file", "distributed.comm.tls.client.cert", "distributed.comm.tls.client.key")
    with dask.config.set({k: None for k in keys}):
        yield


def test_a_client_without_the_ca_is_refused_in_one_line(cluster, scenario_file, tmp_path, capsys, no_dask_tls):
    status, lines = _run_cli(capsys, scenario_file, "--out", tmp_path / "out", "--scheduler",
                             f"tls://127.0.0.1:{cluster}")
    assert status == 2 and len(lines) == 1, lines
    assert "is TLS but no TLS files are given" in lines[0] and "--tls-ca-file" in lines[0]
    assert not (tmp_path / "out").exists()  # refused before anything is written
    with pytest.raises(StudyError, match="no TLS files"):
        run_study(load_scenario(scenario_file), tmp_path / "api", scheduler=f"tls://127.0.0.1:{cluster}")


def test_a_ca_that_did_not_sign_the_scheduler_is_refused(cluster, certs, scenario_file, tmp_path, capsys):
    status, lines = _run_cli(capsys, scenario_file, "--out", tmp_path / "out", "--scheduler",
                             f"tls://127.0.0.1:{cluster}", "--tls-ca-file", certs / "other-ca.pem",
                             "--tls-cert", certs / "client.pem", "--tls-key", certs / "client.key")
    assert status == 2 and len(lines) == 1, lines
    assert "certificate verify failed" in lines[0] and str(certs / "other-ca.pem") in lines[0]


def test_a_certificate_of_another_ca_is_refused(cluster, certs, scenario_file, tmp_path, capsys):
    # the client trusts the cluster's CA, but its own certificate comes from another one
    status, lines = _run_cli(capsys, scenario_file, "--out", tmp_path / "out", "--scheduler",
                             f"tls://127.0.0.1:{cluster}", "--tls-ca-file", certs / "ca.pem",
                             "--tls-cert", certs / "intruder.pem", "--tls-key", certs / "intruder.key")
    assert status == 2 and len(lines) == 1, lines
    assert "refused the TLS handshake" in lines[0] and str(certs / "intruder.pem") in lines[0]


def test_plain_tcp_to_the_tls_scheduler_says_tls(cluster, scenario_file, tmp_path, capsys):
    status, lines = _run_cli(capsys, scenario_file, "--out", tmp_path / "a", "--scheduler",
                             f"tcp://127.0.0.1:{cluster}")
    assert status == 2 and len(lines) == 1, lines  # loopback: no warning
    assert "probably runs TLS" in lines[0] and f"tls://127.0.0.1:{cluster}" in lines[0]
    # Linux connects 0.0.0.0 to this machine: a host that is not loopback by the rule, which reaches the scheduler
    status, lines = _run_cli(capsys, scenario_file, "--out", tmp_path / "b", "--scheduler", f"tcp://0.0.0.0:{cluster}")
    assert status == 2 and len(lines) == 2, lines
    assert lines[0].startswith("nfsim: warning: tcp://0.0.0.0:") and "plain TCP" in lines[0]
    assert lines[1].startswith("nfsim: error: ") and "probably runs TLS" in lines[1]


def test_tls_files_are_checked_before_connecting(certs, scenario_file, tmp_path, capsys):
    address = "tls://127.0.0.1:9"  # nothing listens: every refusal below comes before any connection
    cases = [
        (["--tls-ca-file", certs / "ca.pem", "--tls-cert", certs / "client.pem", "--tls-key", tmp_path / "no.key"],
         f"--tls-key {tmp_path / 'no.key'}: cannot read it (No such file or directory)"),
        (["--tls-ca-file", tmp_path / "no-ca.pem", "--tls-cert", certs / "client.pem"],
         f"--tls-ca-file {tmp_path / 'no-ca.pem'}: cannot read it"),
        (["--tls-ca-file", certs / "ca.pem", "--tls-cert", certs / "client.pem", "--tls-key", certs / "intruder.key"],
         "KEY_VALUES_MISMATCH"),
        (["--tls-ca-file", certs / "ca.pem", "--tls-cert", certs / "client.pem"], "holds no private key"),
        (["--tls-ca-file", certs / "client.key", "--tls-cert", certs / "client.pem", "--tls-key", certs / "client.key"],
         "not a PEM CA certificate"),
        (["--tls-cert", certs / "client.pem"], "--tls-cert given without --tls-ca-file"),
    ]
    for args, expected in cases:
        status, lines = _run_cli(capsys, scenario_file, "--out", tmp_path / "out", "--scheduler", address, *args)
        assert status == 2 and len(lines) == 1 and expected in lines[0], (args, lines)
        assert not (tmp_path / "out").exists()
    # TLS files with a plain address, or without any scheduler
    files = _tls_args(certs, "client")
    status, lines = _run_cli(capsys, scenario_file, "--out", tmp_path / "out", "--scheduler", "tcp://127.0.0.1:9",
                             *files)
    assert status == 2 and "is plain TCP: use tls://127.0.0.1:9" in lines[0], lines
    status, lines = _run_cli(capsys, scenario_file, "--out", tmp_path / "out", *files)
    assert status == 2 and "TLS files are for a running scheduler" in lines[0], lines
    status, lines = _run_cli(capsys, scenario_file, "--out", tmp_path / "out", "--scheduler", "tls://127.0.0.1", *files)
    assert status == 2 and "'--scheduler' must be an address like tls://HOST:8786" in lines[0], lines


def test_an_encrypted_key_is_refused_without_a_prompt(certs, tmp_path):
    key = serialization.load_pem_private_key((certs / "client.key").read_bytes(), password=None)
    (tmp_path / "enc.key").write_bytes(key.private_bytes(serialization.Encoding.PEM,
                                                         serialization.PrivateFormat.PKCS8,
                                                         serialization.BestAvailableEncryption(b"secret")))
    tls = ClientTLS(certs / "ca.pem", certs / "client.pem", tmp_path / "enc.key")
    with pytest.raises(StudyError, match="encrypted with a passphrase"):
        Scheduler.parse("tls://127.0.0.1:9", tls)


def test_nothing_listening_is_one_line(certs):
    files = ClientTLS(certs / "ca.pem", certs / "client.pem", certs / "client.key")
    target = Scheduler.parse("tls://127.0.0.1:9", files)
    # Dask retries a refused connection until its timeout; 5 s leaves a loaded machine time for the first attempt
    with pytest.raises(StudyError, match="connection refused: nothing listens"):
        target.connect(timeout="5s")


def test_loopback_rule():
    for host in ("127.0.0.1", "127.4.5.6", "::1", "[::1]", "localhost", "LOCALHOST.", "::ffff:127.0.0.1"):
        assert is_loopback(host), host
    for host in ("0.0.0.0", "10.0.0.5", "192.168.1.2", "::", "scheduler.example.org", "localhost.example.org", ""):
        assert not is_loopback(host), host
    assert Scheduler.parse("tcp://10.0.0.5:8786").plain_remote
    assert not Scheduler.parse("tcp://127.0.0.1:8786").plain_remote
    assert not Scheduler.parse("tcp://[::1]:8786").plain_remote


def test_the_warning_is_a_python_warning_for_api_callers():
    target = Scheduler.parse("tcp://0.0.0.0:9")  # nothing listens there either
    with pytest.warns(InsecureSchedulerWarning, match="plain TCP off loopback"):
        # Dask retries a refused connection until its timeout: on a loaded machine the 1 s can end first
        with pytest.raises(StudyError, match="connection refused|no answer"):
            target.connect(timeout="1s")


def test_dask_configuration_stands_in_for_the_options(certs, no_dask_tls):
    import dask

    with dask.config.set({"distributed.comm.tls.ca-file": str(certs / "ca.pem"),
                          "distributed.comm.tls.client.cert": str(certs / "client.pem"),
                          "distributed.comm.tls.client.key": str(certs / "client.key")}):
        target = Scheduler.parse("tls://127.0.0.1:9")
    assert target.tls.ca_file == str(certs / "ca.pem") and target.tls.names["ca_file"] == "distributed.comm.tls.ca-file"


# last, so the worker has started and imported nfsim (--preload) while the tests above ran
def test_study_over_tls_equals_the_serial_run(cluster, certs, scenario_file, serial, tmp_path):
    out = tmp_path / "tls"
    proc = subprocess.run([sys.executable, "-m", "nfsim.cli", "run", str(scenario_file), "--out", str(out),
                           "--scheduler", f"tls://127.0.0.1:{cluster}", *_tls_args(certs, "client")],
                          capture_output=True, text=True, env=_env(), timeout=180)
    assert proc.returncode == 0, proc.stderr
    assert "warning" not in proc.stderr and "Traceback" not in proc.stderr
    assert (out / "summary.csv").read_bytes() == (serial / "summary.csv").read_bytes()
    assert (out / "aggregate.csv").read_bytes() == (serial / "aggregate.csv").read_bytes()
