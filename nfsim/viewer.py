"""Replaying a recording: ``nfsim view FILE.rrd`` opens it in the Rerun viewer that ships with rerun-sdk.

Where a display exists (``DISPLAY`` or ``WAYLAND_DISPLAY`` set, or macOS / Windows) this runs the
native viewer, ``rerun --bind 127.0.0.1 FILE.rrd``, until its window closes (``--bind``: the
viewer's own gRPC server would otherwise listen on 0.0.0.0). Otherwise (or with ``--web``) it
serves Rerun's web viewer, prints the URL and serves until Ctrl-C. Two servers, both on 127.0.0.1
only: ``rerun --serve-web --bind 127.0.0.1`` hosts the viewer's page, and a small HTTP server in
this process hands it the file (the viewer loads an ``.rrd`` from a URL). Rerun can serve the
file itself from a gRPC server, but in rerun 0.41 that server then keeps about half a core busy
while idle (measured here: 14 s of CPU per 30 s with no viewer connected); the page server alone
idles at zero.

Everything a user can get wrong (a missing file, a file that is no readable recording, a port in
use, no viewer binary) is checked before any process starts and ends as one line with exit
status 2. The viewer is the ``rerun`` binary of the installed ``rerun_cli`` package, run directly
rather than through its Python wrapper (which does not pass a terminate signal on), in its own
process group, which nfsim stops on Ctrl-C, SIGTERM or SIGHUP.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import warnings
from pathlib import Path
from urllib.parse import quote

from ._validate import NfsimValueError

__all__ = ["HOST", "add_view_command", "has_display", "find_rerun", "check_recording", "port_free", "free_port",
           "native_command", "web_command", "web_url", "RecordingServer", "serve_web", "run_native"]

HOST = "127.0.0.1"  # every socket the viewer opens: the loopback interface only
RRD_MAGIC = b"RRF"  # an .rrd file starts with RRF0/RRF1/RRF2 (0.41 writes RRF2)
START_TIMEOUT_S = 30.0  # the servers listen within a second here; a loaded machine may take longer


def has_display(env=None, platform: str | None = None) -> bool:
    """Whether a native viewer window can open: macOS, Windows, or an X11 / Wayland display.

    Parameters
    ----------
    env : mapping, optional
        The environment to look in (default ``os.environ``).
    platform : str, optional
        ``sys.platform`` to assume (default: this one).
    """
    env = os.environ if env is None else env
    platform = sys.platform if platform is None else platform
    if platform == "darwin" or platform.startswith("win"):
        return True
    return bool(env.get("DISPLAY") or env.get("WAYLAND_DISPLAY"))


def find_rerun(env=None) -> str:
    """The path of the ``rerun`` viewer binary: the one bundled with rerun-sdk, else ``rerun`` on PATH.

    ``RERUN_CLI_PATH`` overrides both, as it does for rerun-sdk's own ``rerun`` script.

    Parameters
    ----------
    env : mapping, optional
        The environment to look in (default ``os.environ``).

    Returns
    -------
    str
        An existing executable.

    Raises
    ------
    NfsimValueError
        When no viewer binary is found.
    """
    env = os.environ if env is None else env
    suffix = ".exe" if sys.platform.startswith("win") else ""
    if env.get("RERUN_CLI_PATH"):
        path = env["RERUN_CLI_PATH"]
        path = path if path.endswith(suffix) else path + suffix
        if not os.access(path, os.X_OK) or not os.path.isfile(path):
            raise NfsimValueError(f"'RERUN_CLI_PATH' must name the rerun viewer binary (got {path!r}: "
                                  "no executable file there)")
        return path
    bundled = _bundled_rerun(suffix)
    if bundled:
        return bundled
    found = shutil.which("rerun", path=env.get("PATH"))
    if found:
        return found
    raise NfsimValueError("the Rerun viewer was not found (no rerun_cli package with its binary, no `rerun` on "
                          "PATH): install it with `pip install 'rerun-sdk==0.41.*'`")


def _bundled_rerun(suffix: str) -> str | None:
    """The binary inside the rerun_cli package: it matches the rerun-sdk that wrote the file (a `rerun` on PATH may not)."""
    spec = importlib.util.find_spec("rerun_cli")
    if spec is None or not spec.origin:
        return None
    folder = Path(spec.origin).parent
    for path in (folder / "Rerun.app" / "Contents" / "MacOS" / "Rerun", folder / f"rerun{suffix}"):
        if path.is_file() and os.access(path, os.X_OK):
            return str(path)
    return None


def check_recording(path) -> Path:
    """Check that ``path`` is a readable Rerun recording and return it as an absolute path.

    Reads the file's header and its manifest (or, for a file without one, its messages) with
    ``rerun.chunk.RrdReader``; the data itself is left to the viewer.

    Parameters
    ----------
    path : str or Path
        The ``.rrd`` file.

    Returns
    -------
    Path
        The absolute path (so the viewer never reads a name starting with ``-`` as an option).

    Raises
    ------
    NfsimValueError
        A missing file, a folder, a name without ``.rrd``, a file that is no RRD or holds no recording.
    """
    p = Path(path)
    rule = "'FILE' must be a Rerun recording (.rrd)"
    if not p.exists():
        raise NfsimValueError(f"{rule} (got {str(path)!r}: no such file)")
    if not p.is_file():
        raise NfsimValueError(f"{rule} (got {str(path)!r}: not a file)")
    if p.suffix.lower() != ".rrd":
        # the viewer picks its loader by the suffix: an RRD under another name would not open as one
        raise NfsimValueError(f"{rule} (got {str(path)!r}: the name does not end in .rrd)")
    try:
        with open(p, "rb") as f:
            head = f.read(len(RRD_MAGIC) + 1)
    except OSError as exc:
        raise NfsimValueError(f"{rule} (got {str(path)!r}: {exc.strerror or exc})") from None
    if not head.startswith(RRD_MAGIC):
        raise NfsimValueError(f"{rule} (got {str(path)!r}: not an RRD file, it lacks the RRF header)")
    import rerun.chunk as rc

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "no footer/manifest": older files are scanned instead, fine
            stores = rc.RrdReader(p).recordings()
    except Exception as exc:  # the reader raises RuntimeError for a truncated or corrupt file
        reason = str(exc).replace(f" at {p}", "").strip() or type(exc).__name__
        raise NfsimValueError(f"{rule} (got {str(path)!r}: unreadable: {reason})") from None
    if not stores:
        raise NfsimValueError(f"{rule} (got {str(path)!r}: it holds no recording, only blueprints)")
    return p.resolve()


def port_free(port: int, host: str = HOST) -> bool:
    """Whether a TCP server could listen on ``host:port`` now.

    Parameters
    ----------
    port : int
        The port (1-65535).
    host : str
        The address (default 127.0.0.1).
    """
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        # as the viewer's own listeners do: a port whose last connection sits in TIME_WAIT is free
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


def free_port(host: str = HOST) -> int:
    """A TCP port that is free on ``host`` now, picked by the OS.

    Parameters
    ----------
    host : str
        The address (default 127.0.0.1).
    """
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def native_command(rerun: str, path) -> list[str]:
    """The command line of the native viewer on ``path``; its own gRPC server listens on 127.0.0.1 only.

    Parameters
    ----------
    rerun : str
        The viewer binary (:func:`find_rerun`).
    path : str or Path
        The recording.
    """
    return [rerun, "--bind", HOST, str(path)]


def web_command(rerun: str, recording_url: str, *, web_port: int) -> list[str]:
    """The command line that hosts the web viewer on 127.0.0.1 only, opening ``recording_url``.

    Parameters
    ----------
    rerun : str
        The viewer binary (:func:`find_rerun`).
    recording_url : str
        Where the viewer loads the recording from (:class:`RecordingServer`). Given a URL the
        viewer can load itself, ``--serve-web`` starts no gRPC server, only the page server.
    web_port : int
        The HTTP port of the web viewer (the URL's port).
    """
    return [rerun, "--serve-web", "--bind", HOST, "--web-viewer-port", str(web_port), recording_url]


def web_url(web_port: int, recording_url: str, *, renderer: str | None = None) -> str:
    """The URL that opens the web viewer on ``recording_url``.

    Parameters
    ----------
    web_port : int
        The port of :func:`web_command`.
    recording_url : str
        The recording's URL (:attr:`RecordingServer.url`).
    renderer : {"webgl", "webgpu"}, optional
        Force the viewer's renderer (``webgl`` works under software rendering, where WebGPU crashes).
    """
    return f"http://{HOST}:{web_port}/?url={quote(recording_url, safe='')}" + (
        f"&renderer={renderer}" if renderer else "")


class RecordingServer:
    """An HTTP server on 127.0.0.1 that serves one file, to the web viewer's page only.

    Parameters
    ----------
    path : Path
        The file to serve (read anew at each request, so a reload shows a re-recorded run).
    port : int
        The port (0: any free one).
    viewer_origin : str
        The origin of the viewer's page (``http://127.0.0.1:PORT``), the only one whose scripts may
        read the file (CORS): another site open in the same browser may not.

    Attributes
    ----------
    port : int
        The port it listens on.
    url : str
        The file's URL.
    """

    def __init__(self, path: Path, port: int, *, viewer_origin: str) -> None:
        import http.server

        route = "/" + quote(path.name)

        class Handler(http.server.BaseHTTPRequestHandler):
            def do_GET(self):  # noqa: N802 - the http.server protocol
                self._reply(body=True)

            def do_HEAD(self):  # noqa: N802
                self._reply(body=False)

            def _reply(self, body: bool) -> None:
                if self.path.split("?")[0] != route:
                    self.send_error(404)
                    return
                try:
                    f = open(path, "rb")
                except OSError:
                    self.send_error(404)
                    return
                with f:
                    self.send_response(200)
                    self.send_header("Content-Type", "application/octet-stream")
                    self.send_header("Content-Length", str(os.fstat(f.fileno()).st_size))
                    self.send_header("Access-Control-Allow-Origin", viewer_origin)
                    self.send_header("Cache-Control", "no-store")
                    self.end_headers()
                    if body:
                        shutil.copyfileobj(f, self.wfile, 1 << 20)

            def log_message(self, *args):  # the terminal shows the URL, not one line per request
                pass

        class Server(http.server.ThreadingHTTPServer):
            daemon_threads = True

            def handle_error(self, request, client_address):
                pass  # a browser that closes the tab mid-transfer: nothing to report

        try:
            self._server = Server((HOST, port), Handler)
        except OSError as exc:
            raise NfsimValueError(f"'--data-port' must be a free TCP port on {HOST} (got {port}: "
                                  f"{exc.strerror or exc})") from None
        self.port = self._server.server_address[1]
        self.url = f"http://{HOST}:{self.port}{route}"
        self._thread = threading.Thread(target=self._server.serve_forever, kwargs={"poll_interval": 0.5},
                                        name="nfsim-recording-server", daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Stop serving and close the socket."""
        self._server.shutdown()
        self._server.server_close()
        self._thread.join()


def _viewer_env() -> dict:
    env = dict(os.environ)
    env["CI"] = env.get("CI") or "1"  # the rerun CLI sends analytics unless CI is set
    env.setdefault("RUST_LOG", "warn")  # its INFO lines repeat what nfsim prints
    return env


def _listening(port: int) -> bool:
    try:
        with socket.create_connection((HOST, port), timeout=0.5):
            return True
    except OSError:
        return False


def _last_line(log) -> str:
    log.seek(0)
    lines = [re.sub(r"\x1b\[[0-9;]*m", "", ln).strip() for ln in log.read().decode("utf-8", "replace").splitlines()]
    lines = [ln for ln in lines if ln and not ln.startswith(("stack backtrace", "note:"))]
    return lines[-1] if lines else "no message"


class _Stop(Exception):
    """SIGTERM or SIGHUP arrived: stop the viewer as Ctrl-C would."""


def _raise_stop(signum, frame):
    raise _Stop(signum)


_STOP_SIGNALS = tuple(getattr(signal, name) for name in ("SIGTERM", "SIGHUP") if hasattr(signal, name))


def _catch_stop_signals() -> dict:
    """Turn SIGTERM / SIGHUP into :class:`_Stop` (their default would kill nfsim and leave the server running)."""
    if threading.current_thread() is not threading.main_thread():
        return {}  # only the main thread may set handlers; a caller in a thread stops the server itself
    return {s: signal.signal(s, _raise_stop) for s in _STOP_SIGNALS}


def _restore(handlers: dict) -> None:
    for s, h in handlers.items():
        signal.signal(s, h)


def _start(cmd: list[str], **kw) -> subprocess.Popen:
    # its own process group, so that stopping it stops whatever it runs too (a `rerun` found on PATH may be a
    # wrapper script around the binary)
    group = {"start_new_session": True} if os.name == "posix" else {}
    try:
        return subprocess.Popen(cmd, stdin=subprocess.DEVNULL, env=_viewer_env(), **group, **kw)
    except OSError as exc:  # not executable, wrong architecture...
        raise NfsimValueError(f"the Rerun viewer {cmd[0]!r} could not be started: {exc.strerror or exc}") from None


def _signal(proc: subprocess.Popen, sig) -> None:
    try:
        if os.name == "posix":
            os.killpg(proc.pid, sig)
        else:
            proc.send_signal(sig)
    except (ProcessLookupError, PermissionError):
        pass  # already gone


def _stop(proc: subprocess.Popen) -> None:
    """Terminate the viewer's process group and reap it, ignoring further stop signals meanwhile."""
    # a second Ctrl-C or SIGTERM while the viewer shuts down must not leave it running or print a traceback
    ignored = {}
    if threading.current_thread() is threading.main_thread():
        ignored = {s: signal.signal(s, signal.SIG_IGN) for s in (signal.SIGINT, *_STOP_SIGNALS)}
    try:
        _signal(proc, signal.SIGTERM)
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            _signal(proc, getattr(signal, "SIGKILL", signal.SIGTERM))
            proc.wait()
    finally:
        _restore(ignored)


def serve_web(rerun: str, path: Path, *, web_port: int, data_port: int = 0, renderer: str | None = None,
              open_browser: bool = False, out=None) -> int:
    """Serve ``path`` to Rerun's web viewer on 127.0.0.1, print its URL and serve until Ctrl-C.

    Parameters
    ----------
    rerun : str
        The viewer binary.
    path : Path
        A checked recording (:func:`check_recording`).
    web_port : int
        A free port for the viewer's page (:func:`port_free`, :func:`free_port`).
    data_port : int
        The port of the server that hands the viewer the file (0: any free one).
    renderer : {"webgl", "webgpu"}, optional
        Put ``&renderer=...`` in the URL.
    open_browser : bool
        Open the URL in the default browser once the servers listen.
    out : file, optional
        Where the URL goes (default ``sys.stdout``).

    Returns
    -------
    int
        0 after Ctrl-C (or SIGTERM / SIGHUP); the viewer is stopped and reaped, the sockets closed.

    Raises
    ------
    NfsimValueError
        When a server cannot start, the viewer does not listen within ``START_TIMEOUT_S`` or stops by itself.
    """
    out = sys.stdout if out is None else out
    proc = server = None
    handlers = _catch_stop_signals()
    with tempfile.TemporaryFile() as log:  # the viewer's own messages, for the one line if it fails
        try:
            server = RecordingServer(path, data_port, viewer_origin=f"http://{HOST}:{web_port}")
            while server.port == web_port:  # the OS may hand out the viewer's (still unbound) port again
                server.close()
                server = RecordingServer(path, data_port, viewer_origin=f"http://{HOST}:{web_port}")
            url = web_url(web_port, server.url, renderer=renderer)
            proc = _start(web_command(rerun, server.url, web_port=web_port), stdout=log, stderr=subprocess.STDOUT)
            deadline = time.monotonic() + START_TIMEOUT_S
            while not _listening(web_port):
                if proc.poll() is not None:
                    raise NfsimValueError(f"the Rerun web viewer did not start (exit status {proc.returncode}): "
                                          f"{_last_line(log)}")
                if time.monotonic() > deadline:
                    raise NfsimValueError(f"the Rerun web viewer did not listen on {HOST}:{web_port} within "
                                          f"{START_TIMEOUT_S:g} s: {_last_line(log)}")
                time.sleep(0.1)
            print(f"serving {path} to Rerun's web viewer on {HOST} only (viewer port {web_port}, data port "
                  f"{server.port}); Ctrl-C stops", file=out)
            print(f"  {url}", file=out)
            if renderer is None:
                print(f"  without a GPU (headless or software rendering, where WebGPU crashes): {url}&renderer=webgl",
                      file=out)
            print(f"  from another machine: ssh -L {web_port}:{HOST}:{web_port} -L {server.port}:{HOST}:{server.port} "
                  "HOST, then open the URL there", file=out, flush=True)
            if open_browser:
                import webbrowser

                try:
                    webbrowser.open(url)
                except Exception:  # no usable browser: the printed URL is enough
                    pass
            proc.wait()
            raise NfsimValueError(f"the Rerun web viewer stopped by itself (exit status {proc.returncode}): "
                                  f"{_last_line(log)}")
        except (KeyboardInterrupt, _Stop):
            print("stopped serving", file=out, flush=True)
            return 0
        finally:
            if proc is not None:
                _stop(proc)
            if server is not None:
                server.close()
            _restore(handlers)


def run_native(rerun: str, path) -> int:
    """Open ``path`` in the native viewer and wait until its window closes (or Ctrl-C).

    Parameters
    ----------
    rerun : str
        The viewer binary.
    path : Path
        A checked recording.

    Returns
    -------
    int
        0 when the viewer closed normally or on Ctrl-C, 1 when it failed.
    """
    proc = _start(native_command(rerun, path))
    handlers = _catch_stop_signals()
    try:
        status = proc.wait()
    except (KeyboardInterrupt, _Stop):
        return 0
    finally:
        _stop(proc)
        _restore(handlers)
    if status != 0:
        print(f"nfsim: the native Rerun viewer exited with status {status} (no usable GPU? `nfsim view --web` "
              "serves the web viewer instead)", file=sys.stderr)
        return 1
    return 0


def _port(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer (got {text!r})") from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"must be in 0..65535 (got {value})")
    return value


def _view(args) -> int:
    path = check_recording(args.file)
    rerun = find_rerun()
    if not (args.web or args.port is not None or args.data_port is not None or not has_display()):
        return run_native(rerun, path)
    if args.port in (None, 0):
        # Rerun's own default, when free: a bookmarked URL keeps working
        web_port = 9090 if args.port is None and port_free(9090) else free_port()
    elif not port_free(args.port):
        raise NfsimValueError(f"'--port' must be a free TCP port on {HOST} (got {args.port}: in use)")
    else:
        web_port = args.port
    data_port = args.data_port or 0
    if data_port == web_port:
        raise NfsimValueError(f"'--data-port' must differ from the viewer's port (got {data_port})")
    if data_port and not port_free(data_port):
        raise NfsimValueError(f"'--data-port' must be a free TCP port on {HOST} (got {data_port}: in use)")
    return serve_web(rerun, path, web_port=web_port, data_port=data_port, renderer=args.renderer,
                     open_browser=has_display() and not args.no_open)


def add_view_command(sub) -> None:
    """Register ``view`` on an argparse sub-parser collection."""
    p = sub.add_parser("view", help="open a Rerun recording (native viewer, or the web viewer on 127.0.0.1)",
                       description="Open a recording in the native Rerun viewer where a display exists; otherwise "
                                   "(or with --web) serve Rerun's web viewer on 127.0.0.1 only, print its URL and "
                                   "serve until Ctrl-C.")
    p.add_argument("file", metavar="FILE.rrd", help="a recording (`nfsim simulate --record FILE.rrd`)")
    p.add_argument("--web", action="store_true", help="serve the web viewer even where a display exists")
    p.add_argument("--port", type=_port, default=None,
                   help="the web viewer's HTTP port (implies --web; default 9090 if free, else any; 0: any)")
    p.add_argument("--data-port", type=_port, default=None,
                   help="the port of the server that hands the viewer the file (implies --web; default: any free)")
    p.add_argument("--renderer", choices=("webgl", "webgpu"), default=None,
                   help="the web viewer's renderer, added to the URL (webgl for software rendering)")
    p.add_argument("--no-open", action="store_true", help="do not open a browser on the URL (web viewer)")
    p.set_defaults(func=_view)
