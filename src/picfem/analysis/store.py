"""The result store: one SQLite row per finished run, committed at once.

Rows are keyed by every parameter that defines a run, so a study run again
skips what is already there, and an interrupted one resumes where it
stopped. SQLite's write-ahead log and a busy timeout let several processes
write one store at once.
"""

from __future__ import annotations

import json
import sqlite3
import time
from dataclasses import asdict, dataclass
from pathlib import Path

__all__ = ["Case", "ResultStore", "StoreError", "STORE_NAME"]

STORE_NAME = "picfem.sqlite"
_APP_ID = 0x70696366  # "picf"
_SCHEMA = 1


class StoreError(ValueError):
    """The store file cannot be used (unreadable, or not a picfem store)."""


@dataclass(frozen=True, order=True)
class Case:
    """Every parameter that defines one run."""

    model: str
    element: str
    n: int
    param: float | None
    viscosity: str
    recovery: str = "nodal"
    ppc: int = 32
    layout: str = "spacefiller"
    seed: int = 0
    averaging: str = "none"

    def key(self, version: str) -> str:
        d = asdict(self)
        d["param"] = None if self.param is None else float(f"{self.param:.12g}")
        d["version"] = version
        if d["averaging"] == "none":  # the runs stored before averaging existed keep their keys
            del d["averaging"]
        return json.dumps(d, sort_keys=True)


class ResultStore:
    """A SQLite file of finished runs.

    Parameters
    ----------
    path : str or Path
        The file; created (with its folder) when missing.

    Raises
    ------
    StoreError
        If the file exists but is not a readable picfem store; the file is
        left untouched.
    """

    def __init__(self, path):
        self.path = Path(path)
        exists = self.path.exists()
        if exists:
            self._check_foreign()
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self._db = sqlite3.connect(self.path, timeout=60.0)
            self._db.execute("PRAGMA busy_timeout = 60000")
            self._initialise()
        except sqlite3.DatabaseError as exc:
            raise StoreError(f"result store {self.path}: {exc}") from exc

    def _initialise(self, attempts: int = 200):
        # Switching to WAL needs a moment alone with the file, and SQLite may
        # answer "locked" at once rather than wait while another process opens
        # the same new store: retry for a while.
        for attempt in range(attempts):
            try:
                if self._db.execute("PRAGMA journal_mode").fetchone()[0].lower() != "wal":
                    self._db.execute("PRAGMA journal_mode = WAL")
                # the table first, then the id: whoever sees the id finds the table
                self._db.execute(
                    "CREATE TABLE IF NOT EXISTS runs (key TEXT PRIMARY KEY, model TEXT, element TEXT,"
                    " n INTEGER, param REAL, viscosity TEXT, recovery TEXT, ppc INTEGER, layout TEXT,"
                    " seed INTEGER, version TEXT, summary TEXT, finished REAL)"
                )
                self._db.commit()
                if self._app_id() == 0:
                    self._db.execute(f"PRAGMA application_id = {_APP_ID}")
                    self._db.execute(f"PRAGMA user_version = {_SCHEMA}")
                    self._db.commit()
                return
            except sqlite3.OperationalError as exc:
                if "locked" not in str(exc) or attempt == attempts - 1:
                    raise
                time.sleep(0.05)

    def _check_foreign(self):
        try:
            with open(self.path, "rb") as fh:
                head = fh.read(100)
        except OSError as exc:
            raise StoreError(f"result store {self.path} cannot be read: {exc}") from exc
        if len(head) == 0:
            return
        if not head.startswith(b"SQLite format 3\x00"):
            raise StoreError(f"{self.path} is not a picfem result store (not an SQLite file); choose another --store")
        # ask SQLite, not the file header: in WAL mode a fresh store's header
        # may not carry the application id yet while another process writes it
        try:
            db = sqlite3.connect(self.path, timeout=60.0)
            try:
                app = db.execute("PRAGMA application_id").fetchone()[0]
                tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
            finally:
                db.close()
        except sqlite3.DatabaseError as exc:
            raise StoreError(f"result store {self.path} cannot be read: {exc}") from exc
        if app == _APP_ID or (app == 0 and tables <= {"runs"}):
            return
        raise StoreError(f"{self.path} is an SQLite file of another application; choose another --store")

    def _app_id(self) -> int:
        return self._db.execute("PRAGMA application_id").fetchone()[0]

    def close(self):
        self._db.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def has(self, case: Case, version: str) -> bool:
        return self._db.execute("SELECT 1 FROM runs WHERE key = ?", (case.key(version),)).fetchone() is not None

    def keys(self) -> set[str]:
        return {r[0] for r in self._db.execute("SELECT key FROM runs")}

    def put(self, case: Case, version: str, summary: dict) -> None:
        """Write one finished run and commit it."""
        row = (case.key(version), case.model, case.element, case.n, case.param, case.viscosity, case.recovery,
               case.ppc, case.layout, case.seed, version, json.dumps(summary, allow_nan=True), time.time())
        with self._db:
            self._db.execute("INSERT OR REPLACE INTO runs VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?)", row)

    def summaries(self, **where) -> list[dict]:
        """Summaries of the stored runs matching ``column=value`` filters."""
        sql = "SELECT summary FROM runs"
        if where:
            sql += " WHERE " + " AND ".join(f"{k} = ?" for k in where)
        return [json.loads(r[0]) for r in self._db.execute(sql, tuple(where.values()))]

    def summaries_for(self, cases, version: str) -> list[dict]:
        """Summaries of the given cases that are in the store."""
        wanted = {c.key(version) for c in cases}
        rows = self._db.execute("SELECT key, summary FROM runs")
        return [json.loads(s) for k, s in rows if k in wanted]

    def count(self) -> int:
        return self._db.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
