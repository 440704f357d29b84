"""The output folder of a study: atomic part files, the manifest, the lock, the final CSVs.

Layout of DIR::

    study.json          the scenario's fingerprint and settings (refuses a mismatched resume)
    parts/<task>.parquet one file per finished task, written atomically (tmp file + rename)
    recordings/         Rerun files of --record-first runs
    summary.csv         one row per trajectory and scheme (written last, atomically)
    aggregate.csv       one row per scheme and parameter point
    .lock               held by the running `nfsim run` (pid); a second run refuses
"""

from __future__ import annotations

import json
import os
import socket
from pathlib import Path

import pandas as pd

from .._validate import NfsimValueError

__all__ = ["StudyDir", "StudyError"]


class StudyError(NfsimValueError):
    """The study cannot go on (folder in use, mismatched resume, unwritable disk...); one line."""


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class StudyDir:
    """Access to one study's output folder."""

    def __init__(self, path) -> None:
        self.path = Path(path)
        self.parts = self.path / "parts"
        self.lock_path = self.path / ".lock"
        self._locked = False

    # -- lifecycle --------------------------------------------------------------------------
    def open(self, manifest: dict) -> None:
        """Create the folder, take the lock, check or write the manifest."""
        try:
            self.parts.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise StudyError(f"cannot create the output folder {self.path}: {exc.strerror}") from None
        self._lock()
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
            if old is not None and old.get("trajectories") != manifest["trajectories"]:
                self.close()
                raise StudyError(
                    f"{self.path} was started with --trajectories {old.get('trajectories')} "
                    f"(got {manifest['trajectories']}): use the same value or another --out folder"
                )
        self.write_text("study.json", json.dumps(manifest, indent=2, sort_keys=True, default=str) + "\n")

    def _lock(self) -> None:
        record = f"{os.getpid()} {socket.gethostname()}\n"
        for _ in range(2):
            try:
                fd = os.open(self.lock_path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                try:
                    pid_text, host = self.lock_path.read_text().split()[:2]
                    pid = int(pid_text)
                except (OSError, ValueError):
                    pid, host = -1, ""
                if host == socket.gethostname() and pid > 0 and not _pid_alive(pid):
                    self.lock_path.unlink(missing_ok=True)  # stale: its run was killed
                    continue
                raise StudyError(
                    f"{self.path} is in use by another nfsim run (pid {pid} on {host or '?'}); "
                    "wait for it to finish or use another --out folder"
                ) from None
            except OSError as exc:
                raise StudyError(f"cannot write to the output folder {self.path}: {exc.strerror}") from None
            with os.fdopen(fd, "w") as fh:
                fh.write(record)
            self._locked = True
            return
        raise StudyError(f"could not take the lock {self.lock_path}")

    def close(self) -> None:
        if self._locked:
            self.lock_path.unlink(missing_ok=True)
            self._locked = False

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
