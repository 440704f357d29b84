"""`nfsim view FILE.rrd` (nfsim.viewer): bad input is one line with exit status 2 and starts nothing;
the web viewer and the server that hands it the file listen on 127.0.0.1 only.

Needs neither a display nor a browser: the live test starts the real command with free ports,
checks where its processes listen, fetches the file the way the viewer's page does, and stops it
with Ctrl-C (SIGINT). tools/check_viewer.py renders the page in headless Chromium.
"""

import os
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.parse
import urllib.request
from pathlib import Path

import psutil
import pytest

from nfsim import viewer
from nfsim.cli import main

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def rrd(tmp_path_factory):
    """A small valid recording, written with the SDK directly (no simulation needed)."""
    import rerun as rr

    path = tmp_path_factory.mktemp("view") / "tiny.rrd"
    rec = rr.RecordingStream("nfsim-test", recording_id="tiny")
    rec.save(path)
    rec.set_time("tti", sequence=0)
    rec.log("metrics/gain", rr.Scalars(0.9))
    rec.flush()
    rec.disconnect()
    return path


@pytest.fixture
def nothing_starts(monkeypatch):
    """Fail the test if any process or server would start."""

    def refuse(*args, **kwargs):
        raise AssertionError("a viewer process was started for bad input")

    monkeypatch.setattr(viewer, "_start", refuse)
    monkeypatch.setattr(viewer, "RecordingServer", refuse)


def _error(capsys, argv) -> str:
    assert main(argv) == 2
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("nfsim: error: ") and "Traceback" not in captured.err
    return lines[0]


def test_a_missing_file(capsys, tmp_path, nothing_starts):
    line = _error(capsys, ["view", str(tmp_path / "nope.rrd")])
    assert "'FILE' must be a Rerun recording (.rrd)" in line and "nope.rrd': no such file" in line


def test_a_file_that_is_no_recording(capsys, tmp_path, rrd, nothing_starts):
    text = tmp_path / "notes.rrd"
    text.write_text("not a recording\n")
    assert "not an RRD file" in _error(capsys, ["view", str(text)])
    truncated = tmp_path / "truncated.rrd"
    truncated.write_bytes(rrd.read_bytes()[:200])
    assert "unreadable" in _error(capsys, ["view", str(truncated)])
    readme = ROOT / "README.md"
    assert "does not end in .rrd" in _error(capsys, ["view", str(readme)])
    assert "not a file" in _error(capsys, ["view", str(tmp_path)])


@pytest.mark.parametrize("option", ["--port", "--data-port"])
def test_a_port_in_use(capsys, rrd, nothing_starts, option):
    with socket.socket() as busy:
        busy.bind((viewer.HOST, 0))
        busy.listen()
        port = busy.getsockname()[1]
        line = _error(capsys, ["view", str(rrd), option, str(port)])
    assert f"'{option}' must be a free TCP port on 127.0.0.1 (got {port}: in use)" in line


def test_no_viewer_binary(capsys, rrd, nothing_starts, monkeypatch, tmp_path):
    monkeypatch.setenv("RERUN_CLI_PATH", str(tmp_path / "rerun"))
    assert "'RERUN_CLI_PATH' must name the rerun viewer binary" in _error(capsys, ["view", str(rrd), "--web"])
    monkeypatch.delenv("RERUN_CLI_PATH")
    monkeypatch.setattr(viewer, "_bundled_rerun", lambda suffix: None)
    monkeypatch.setenv("PATH", str(tmp_path))
    assert "the Rerun viewer was not found" in _error(capsys, ["view", str(rrd), "--web"])


def test_bad_input_through_the_real_command_line(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "nfsim.cli", "view", str(tmp_path / "missing.rrd")],
                          capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and "no such file" in proc.stderr and "Traceback" not in proc.stderr


def test_the_command_lines_bind_the_loopback_interface_only(rrd):
    native = viewer.native_command("/x/rerun", rrd)
    assert native[:3] == ["/x/rerun", "--bind", "127.0.0.1"] and native[-1] == str(rrd)
    source = "http://127.0.0.1:5001/tiny.rrd"
    web = viewer.web_command("/x/rerun", source, web_port=5000)
    assert web == ["/x/rerun", "--serve-web", "--bind", "127.0.0.1", "--web-viewer-port", "5000", source]
    assert not any("0.0.0.0" in arg or arg == "::" for arg in native + web)
    url = viewer.web_url(5000, source, renderer="webgl")
    assert url == "http://127.0.0.1:5000/?url=http%3A%2F%2F127.0.0.1%3A5001%2Ftiny.rrd&renderer=webgl"
    assert urllib.parse.parse_qs(urllib.parse.urlparse(url).query)["url"] == [source]


def test_display_detection():
    assert viewer.has_display({"DISPLAY": ":0"}, "linux") and viewer.has_display({"WAYLAND_DISPLAY": "w"}, "linux")
    assert not viewer.has_display({}, "linux") and not viewer.has_display({"DISPLAY": ""}, "linux")
    assert viewer.has_display({}, "darwin") and viewer.has_display({}, "win32")


def _listening(pids) -> list[tuple[str, int]]:
    addresses = []
    for pid in pids:
        try:
            conns = psutil.Process(pid).net_connections(kind="inet")
        except psutil.NoSuchProcess:
            continue
        addresses += [(c.laddr.ip, c.laddr.port) for c in conns if c.status == psutil.CONN_LISTEN]
    return addresses


def _other_address() -> str | None:
    """An address of this machine other than loopback (to check nothing answers there), if any."""
    for addrs in psutil.net_if_addrs().values():
        for a in addrs:
            if a.family == socket.AF_INET and not a.address.startswith("127."):
                return a.address
    return None


def test_the_web_viewer_serves_on_127_0_0_1_only_and_stops_on_ctrl_c(rrd):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    # Ctrl-C as a terminal sends it: restore SIGINT in the child (a background shell may have ignored it)
    proc = subprocess.Popen([sys.executable, "-m", "nfsim.cli", "view", str(rrd), "--port", "0"], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    children = []
    try:
        lines = []
        while len(lines) < 4:  # the banner: serving ..., the URL, the webgl URL, the ssh hint
            line = proc.stdout.readline()
            assert line, f"nfsim view ended early: {proc.stderr.read()}"
            lines.append(line.strip())
        url = lines[1]
        assert url.startswith("http://127.0.0.1:") and lines[2].endswith("&renderer=webgl")
        web_port = urllib.parse.urlparse(url).port
        source = urllib.parse.parse_qs(urllib.parse.urlparse(url).query)["url"][0]
        data_port = urllib.parse.urlparse(source).port
        children = [c.pid for c in psutil.Process(proc.pid).children(recursive=True)]
        assert len(children) == 1 and psutil.Process(children[0]).name() == "rerun"

        listening = _listening([proc.pid, *children])
        assert sorted(listening) == sorted([("127.0.0.1", web_port), ("127.0.0.1", data_port)]), listening
        with urllib.request.urlopen(url, timeout=10) as page:  # the viewer's page
            assert page.status == 200
        with urllib.request.urlopen(source, timeout=10) as data:  # the file, for the page's origin only
            assert data.read() == rrd.read_bytes()
            assert data.headers["Access-Control-Allow-Origin"] == f"http://127.0.0.1:{web_port}"
        with pytest.raises(urllib.error.HTTPError):
            urllib.request.urlopen(source.rsplit("/", 1)[0] + "/etc/passwd", timeout=10)
        other = _other_address()
        if other is not None:
            for port in (web_port, data_port):
                with pytest.raises(OSError):
                    socket.create_connection((other, port), timeout=1).close()

        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=15)
        assert proc.returncode == 0, err
        assert "stopped serving" in out and "Traceback" not in err
        deadline = time.monotonic() + 5
        while any(psutil.pid_exists(pid) and psutil.Process(pid).status() != psutil.STATUS_ZOMBIE for pid in children):
            assert time.monotonic() < deadline, "the rerun server outlived nfsim view"
            time.sleep(0.1)
    finally:
        for pid in [proc.pid, *children]:  # a failed assertion must not leave a server running
            try:
                psutil.Process(pid).kill()
            except psutil.NoSuchProcess:
                pass
        proc.wait(timeout=10)
