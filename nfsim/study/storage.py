"""The output folder of a study: atomic part files, the manifest, the lock, the final CSVs.

Layout of DIR::

    study.json          the scenario's fingerprint and settings (refuses a mismatched resume)
    parts/<task>.parquet one file per finished task, written atomically (tmp file + rename)
    recordings/         Rerun files of --record-first runs
    summary.csv         one row per trajectory and scheme (written last, atomically)
    aggregate.csv       one row per scheme and parameter point
    .lock               flock()ed by the running `nfsim run` (its pid inside); a second run refuses

The lock is an advisory ``flock`` on ``.lock``: the kernel releases it when its process dies, even
by SIGKILL, so a killed run never leaves a stale lock and a reused pid cannot hold one. Files are
written as ``.tmp-<name>-<pid>`` and renamed: a reader never sees a torn part, and the tmp files a
killed run leaves behind are removed by the next run (it holds the lock, so no one else writes).
"""

from __future__ import annotations

import fcntl
import json
import os
import socket
from pathlib import Path

import pandas as pd

from .._validate import NfsimValueError

__all__ = ["StudyDir", "StudyError"]


class StudyError(NfsimValueError):
    """The study cannot go on (folder in use, mismatched resume, unwritable disk...); one line."""


class StudyDir:
    """Access to one study's output folder."""

    def __init__(self, path) -> None:
        self.path = Path(path)
        self.parts = self.path / "parts"
        self.lock_path = self.path / ".lock"
        self._lock_fd: int | None = None

    # -- lifecycle --------------------------------------------------------------------------
    def open(self, manifest: dict, *, growable: bool = False) -> None:
        """Create the folder, take the lock, check or write the manifest.

        ``growable``: no task's results depend on how many trajectories the study has (no benchmark
        derived from a point's or the study's pooled runs), so a folder started with N trajectories,
        N a multiple of the batch, may be resumed with more: its tasks are the first tasks of the
        larger study, bit for bit (a trajectory's seed is its index's).
        """
        try:
            self.parts.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise StudyError(f"cannot create the output folder {self.path}: {exc.strerror}") from None
        self._lock()
        for stale in [*self.path.glob(".tmp-*"), *self.parts.glob(".tmp-*"),
                      *(self.path / "recordings").glob(".tmp-*")]:  # left by a killed run
            stale.unlink(missing_ok=True)
        existing = self.path / "study.json"
        if existing.exists():
            try:
                old = json.loads(existing.read_text())
            except (OSError, ValueError):
                old = None
            if old is not None and old.get("fingerprint") != manifest["fingerprint"]:
                self.close()
                raise StudyError(
                    f"{self.path} holds results of a different study (fingerprint {old.get('fingerprint')} != "
                    f"{manifest['fingerprint']}): use another --out folder or delete it"
                )
            before, now = (old or {}).get("trajectories"), manifest["trajectories"]
            if old is not None and before != now:
                grows = (growable and isinstance(before, int) and now > before
                         and before % manifest["batch"] == 0 and old.get("batch") == manifest["batch"])
                if not grows:
                    self.close()
                    why = ("a study may not shrink" if isinstance(before, int) and now < before else
                           "a study may grow only from a multiple of its batch, and only if no benchmark is derived "
                           "from pooled runs")
                    raise StudyError(
                        f"{self.path} was started with --trajectories {before} (got {now}; {why}): use the same "
                        "value or another --out folder"
                    )
        self.write_text("study.json", json.dumps(manifest, indent=2, sort_keys=True, default=str) + "\n")

    def _lock(self) -> None:
        record = f"{os.getpid()} {socket.gethostname()}\n".encode()
        for _ in range(10):
            try:
                fd = os.open(self.lock_path, os.O_CREAT | os.O_RDWR, 0o644)
            except OSError as exc:
                raise StudyError(f"cannot write to the output folder {self.path}: {exc.strerror}") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                holder = os.pread(fd, 256, 0).decode(errors="replace").split()
                os.close(fd)
                if isinstance(exc, BlockingIOError):
                    pid, host = (holder + ["?", "?"])[:2]
                    raise StudyError(
                        f"{self.path} is in use by another nfsim run (pid {pid} on {host}); "
                        "wait for it to finish or use another --out folder"
                    ) from None
                raise StudyError(f"cannot lock {self.lock_path}: {exc.strerror}") from None
            try:  # the holder we waited out may have unlinked the file: lock the one at the path
                same = os.stat(self.lock_path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if not same:
                os.close(fd)
                continue
            os.ftruncate(fd, 0)
            os.pwrite(fd, record, 0)
            self._lock_fd = fd
            return
        raise StudyError(f"could not take the lock {self.lock_path}")

    def close(self) -> None:
        if self._lock_fd is not None:
            self.lock_path.unlink(missing_ok=True)  # while still holding it (see _lock)
            os.close(self._lock_fd)
            self._lock_fd = None

    # -- files ----------------------------------------------------------------------------
    def _atomic(self, target: Path, write) -> None:
        tmp = target.with_name(f".tmp-{target.name}-{os.getpid()}")
        try:
            write(tmp)
            with open(tmp, "rb") as fh:
                os.fsync(fh.fileno())
            os.replace(tmp, target)
        except OSError as exc:
            tmp.unlink(missing_ok=True)
            raise StudyError(f"cannot write {target}: {exc.strerror or exc}; finished parts are kept in {self.parts}") from None

    def write_text(self, name: str, text: str) -> None:
        self._atomic(self.path / name, lambda p: p.write_text(text))

    def write_csv(self, name: str, frame: pd.DataFrame) -> None:
        self._atomic(self.path / name, lambda p: frame.to_csv(p, index=False, float_format="%.10g"))

    def write_part(self, task_id: str, frame: pd.DataFrame) -> None:
        self._atomic(self.parts / f"{task_id}.parquet", lambda p: frame.to_parquet(p, index=False))

    def done(self) -> set[str]:
        """Task ids whose part file is complete (readable); unreadable ones are removed and redone."""
        out = set()
        for f in self.parts.glob("*.parquet"):
            try:
                import pyarrow.parquet as pq

                pq.read_metadata(f)
            except Exception:  # a torn file cannot exist (atomic rename) but a foreign one might
                f.unlink(missing_ok=True)
                continue
            out.add(f.stem)
        return out

    def read_parts(self, task_ids) -> pd.DataFrame:
        frames = [pd.read_parquet(self.parts / f"{t}.parquet") for t in task_ids]
        return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()
