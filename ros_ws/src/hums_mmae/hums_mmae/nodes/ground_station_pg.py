"""Ground-station store on PostgreSQL (issue 30.3: a fleet server): the same API and the same
rules as the embedded SQLite store (ground_station_store.GroundStationStore) for a ``db_path``
that is a PostgreSQL URL (``postgresql://...``; psycopg 3).

Every experiment is keyed "TAIL/experiment" (parameter ``aircraft``), every run and evidence row
by (experiment, stamp_ns, run) with INSERT ... ON CONFLICT DO NOTHING: several ground stations
(one per aircraft) write one database at once without losing or double-counting a run. The
schema is created under a transaction-level advisory lock, so two stations starting together
do not race on CREATE TABLE. Each statement is its own transaction (autocommit): a row is
committed before the verdict that counts it is published.
"""

from __future__ import annotations

import time
import uuid

from hums_mmae.nodes.ground_station_store import (
    SCHEMA_VERSION,
    Design,
    StoreError,
    StoreRows,
)

SCHEMA_LOCK = 30_0303   # pg_advisory_xact_lock key of the schema creation

PG_SCHEMA = """
CREATE TABLE IF NOT EXISTS store_meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS experiments (
    name TEXT PRIMARY KEY, experiment_id TEXT NOT NULL, created_ns BIGINT NOT NULL,
    n_required INTEGER NOT NULL, n_threshold INTEGER NOT NULL, p_fa DOUBLE PRECISION NOT NULL,
    p_d DOUBLE PRECISION NOT NULL, design_p_fa DOUBLE PRECISION NOT NULL,
    design_p_d DOUBLE PRECISION NOT NULL, target_p_fa DOUBLE PRECISION,
    target_p_d DOUBLE PRECISION, source TEXT NOT NULL, stop_early INTEGER NOT NULL,
    aircraft TEXT, last_verdict TEXT);
CREATE TABLE IF NOT EXISTS runs (
    experiment TEXT NOT NULL REFERENCES experiments(name), stamp_ns BIGINT NOT NULL,
    run INTEGER NOT NULL, identified_index INTEGER NOT NULL, identified_name TEXT NOT NULL,
    detected INTEGER NOT NULL, fitness TEXT NOT NULL, counted INTEGER NOT NULL,
    received_ns BIGINT NOT NULL, PRIMARY KEY (experiment, stamp_ns, run));
CREATE TABLE IF NOT EXISTS evidence (
    experiment TEXT NOT NULL REFERENCES experiments(name), stamp_ns BIGINT NOT NULL,
    run INTEGER NOT NULL, identified_index INTEGER NOT NULL, identified_name TEXT NOT NULL,
    log_likelihood_ratios TEXT NOT NULL, received_ns BIGINT NOT NULL,
    samples_used INTEGER, samples_rejected INTEGER,
    PRIMARY KEY (experiment, stamp_ns, run));
ALTER TABLE evidence ADD COLUMN IF NOT EXISTS samples_used INTEGER;
ALTER TABLE evidence ADD COLUMN IF NOT EXISTS samples_rejected INTEGER;
CREATE TABLE IF NOT EXISTS severity (
    experiment TEXT NOT NULL REFERENCES experiments(name), stamp_ns BIGINT NOT NULL,
    run INTEGER NOT NULL, fault TEXT NOT NULL, flight_id TEXT NOT NULL,
    flight_hours DOUBLE PRECISION, flight_elapsed_s DOUBLE PRECISION NOT NULL,
    identified INTEGER NOT NULL, change DOUBLE PRECISION NOT NULL,
    change_sd DOUBLE PRECISION NOT NULL, grid_changes TEXT NOT NULL,
    log_likelihood_profile TEXT NOT NULL, first_sample INTEGER NOT NULL,
    samples_used INTEGER NOT NULL, received_ns BIGINT NOT NULL,
    PRIMARY KEY (experiment, stamp_ns, run, fault));
CREATE TABLE IF NOT EXISTS onsets (
    experiment TEXT NOT NULL REFERENCES experiments(name), stamp_ns BIGINT NOT NULL,
    run INTEGER NOT NULL, hypothesis TEXT NOT NULL, onset_revolution INTEGER NOT NULL,
    onset_stamp_ns BIGINT NOT NULL, alarm_revolution INTEGER NOT NULL,
    log_likelihood_ratios TEXT NOT NULL, samples_used INTEGER NOT NULL,
    received_ns BIGINT NOT NULL, PRIMARY KEY (experiment, stamp_ns, run));
"""


def is_url(path) -> bool:
    return str(path).startswith(("postgresql://", "postgres://"))


class PostgresStore(StoreRows):
    """The fleet server's store (module docstring); its rows: StoreRows, in PostgreSQL's
    dialect."""

    PLACEHOLDER = "%s"
    INSERT_NEW = "INSERT INTO {table} VALUES ({values}) ON CONFLICT DO NOTHING"

    def __init__(self, url: str, experiment: str, design: Design, new_store: bool = False,
                 aircraft: str = ""):
        try:
            import psycopg
        except ImportError:
            raise StoreError("a PostgreSQL store needs psycopg (pip install 'psycopg[binary]')") \
                from None
        self.aircraft = str(aircraft)
        if "/" in self.aircraft:
            raise StoreError(f"aircraft {self.aircraft!r}: a tail number without '/'")
        self.path = url
        experiment = f"{self.aircraft}/{experiment}" if self.aircraft else experiment
        self.experiment = experiment
        try:
            self.db = psycopg.connect(url, autocommit=True)
        except psycopg.Error as e:
            raise StoreError(f"ground-station store {url}: cannot connect ({e})".strip()) from None
        with self.db.transaction():
            self.db.execute("SELECT pg_advisory_xact_lock(%s)", (SCHEMA_LOCK,))
            self.db.execute(PG_SCHEMA)
            meta = dict(self.db.execute("SELECT key, value FROM store_meta").fetchall())
            if not meta:
                meta = {"schema_version": str(SCHEMA_VERSION), "store_id": str(uuid.uuid4()),
                        "created_ns": str(time.time_ns()),
                        "format": "hums ground-station store"}
                for k, v in meta.items():
                    self.db.execute("INSERT INTO store_meta VALUES (%s, %s)", (k, v))
            if int(meta.get("schema_version", 0)) != SCHEMA_VERSION:
                raise StoreError(f"ground-station store {url} has schema version "
                                 f"{meta.get('schema_version')}; this version reads "
                                 f"{SCHEMA_VERSION}")
            self.store_id = meta["store_id"]
            row = self.db.execute(
                "SELECT n_required, n_threshold, p_fa, p_d, design_p_fa, design_p_d, source, "
                "target_p_fa, target_p_d, stop_early, experiment_id FROM experiments WHERE "
                "name = %s", (experiment,)).fetchone()
            if row is None:
                self.experiment_id = str(uuid.uuid4())
                self.db.execute(
                    "INSERT INTO experiments (name, experiment_id, created_ns, n_required, "
                    "n_threshold, p_fa, p_d, design_p_fa, design_p_d, target_p_fa, target_p_d, "
                    "source, stop_early, aircraft) VALUES "
                    "(%s,%s,%s,%s,%s,%s,%s,%s,%s,%s,%s,%s,%s,%s)",
                    (experiment, self.experiment_id, time.time_ns(), design.n_required,
                     design.n_threshold, design.p_fa, design.p_d, design.design_p_fa,
                     design.design_p_d, design.target_p_fa, design.target_p_d, design.source,
                     int(design.stop_early), self.aircraft))
                self.design, self.resumed = design, False
            else:
                stored = Design(row[0], row[1], row[2], row[3], row[4], row[5], row[6], row[7],
                                row[8], bool(row[9]))
                if (stored.n_required, stored.n_threshold) != (design.n_required,
                                                               design.n_threshold):
                    raise StoreError(
                        f"experiment {experiment!r} in {url} was started with N="
                        f"{stored.n_required}, n_D={stored.n_threshold}; this start asks for "
                        f"N={design.n_required}, n_D={design.n_threshold}: use another "
                        "experiment name")
                self.design, self.resumed = stored, True
                self.experiment_id = row[10]


def fleet_report(url: str) -> list:
    """As ground_station_store.fleet_report, for a PostgreSQL store."""
    import psycopg

    with psycopg.connect(url, autocommit=True) as db:
        out = []
        for name, source, tail, last in db.execute(
                "SELECT name, source, aircraft, last_verdict FROM experiments ORDER BY name"):
            tail = tail or ""
            runs = db.execute("SELECT COUNT(*) FROM runs WHERE experiment = %s",
                              (name,)).fetchone()[0]
            ev = db.execute("SELECT COUNT(*) FROM evidence WHERE experiment = %s",
                            (name,)).fetchone()[0]
            out.append({"aircraft": tail, "experiment": name[len(tail) + 1:] if tail else name,
                        "design": source, "final_decisions": int(runs), "evidence_runs": int(ev),
                        "last_verdict": last or ""})
        return out
