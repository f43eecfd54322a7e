"""Ground-station store (embedded SQLite) and the N-of-n_D statistical experiment (E12, E13).

Every single run's final decision is kept under (experiment, stamp_ns, run); inserting the same
run twice is a no-op, so a restarted ground station that receives the (transient-local) decision
history again, or a replayed bag, never double-counts, and nothing counted is lost (WAL journal,
synchronous=FULL: a row is on disk before the verdict that counts it is published).

The file carries its schema version and identity (table ``store_meta``: schema_version,
store_id, created_ns) and every experiment its own (``experiments.experiment_id``, a UUID). An
existing file that is empty (SQLite would take it for a new database: a store truncated to 0 bytes
would silently start a new count) or not a HUMS store is an error naming the path; an empty file
becomes a new store only when asked (``new_store``). A file that is not SQLite or another
program's SQLite database is never touched. A store of schema 1 (before the version was kept) is
upgraded in place.

rclpy-free: the ground-station node, ``hums analyze`` and the tests use it directly.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sqlite3
import time
import uuid
from pathlib import Path

PENDING, NO_DAMAGE, DAMAGE = 0, 1, 2
DECISION_NAMES = {PENDING: "pending", NO_DAMAGE: "no_damage", DAMAGE: "damage"}

SCHEMA_VERSION = 2  # 1: experiments + runs; 2: + store_meta, experiments.experiment_id
SQLITE_MAGIC = b"SQLite format 3\x00"

SCHEMA = """
CREATE TABLE IF NOT EXISTS store_meta (
    key TEXT PRIMARY KEY,
    value TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS experiments (
    name TEXT PRIMARY KEY,
    experiment_id TEXT NOT NULL,
    created_ns INTEGER NOT NULL,
    n_required INTEGER NOT NULL,
    n_threshold INTEGER NOT NULL,
    p_fa REAL NOT NULL,
    p_d REAL NOT NULL,
    design_p_fa REAL NOT NULL,
    design_p_d REAL NOT NULL,
    target_p_fa REAL,
    target_p_d REAL,
    source TEXT NOT NULL,
    stop_early INTEGER NOT NULL
);
CREATE TABLE IF NOT EXISTS runs (
    experiment TEXT NOT NULL REFERENCES experiments(name),
    stamp_ns INTEGER NOT NULL,
    run INTEGER NOT NULL,
    identified_index INTEGER NOT NULL,
    identified_name TEXT NOT NULL,
    detected INTEGER NOT NULL,
    fitness TEXT NOT NULL,
    counted INTEGER NOT NULL,
    received_ns INTEGER NOT NULL,
    PRIMARY KEY (experiment, stamp_ns, run)
);
CREATE TABLE IF NOT EXISTS evidence (
    experiment TEXT NOT NULL REFERENCES experiments(name),
    stamp_ns INTEGER NOT NULL,
    run INTEGER NOT NULL,
    identified_index INTEGER NOT NULL,
    identified_name TEXT NOT NULL,
    log_likelihood_ratios TEXT NOT NULL,
    received_ns INTEGER NOT NULL,
    samples_used INTEGER,
    samples_rejected INTEGER,
    PRIMARY KEY (experiment, stamp_ns, run)
);
"""
# the per-run evidence of the sequential and identity verdicts (E19; issue 30): a table added to
# schema 2 (created in an older store of schema 2 when opened; older code ignores it)
EVIDENCE_TABLE = SCHEMA[SCHEMA.index("CREATE TABLE IF NOT EXISTS evidence"):]
# per run and fault its severity estimate (E21-E23; issue 31: the trend's input, E24-E26) and
# per run a fault's onset within it (issue 32): tables added to schema 2 the same way
SEVERITY_TABLE = """
CREATE TABLE IF NOT EXISTS severity (
    experiment TEXT NOT NULL REFERENCES experiments(name),
    stamp_ns INTEGER NOT NULL,
    run INTEGER NOT NULL,
    fault TEXT NOT NULL,
    flight_id TEXT NOT NULL,
    flight_hours REAL,
    flight_elapsed_s REAL NOT NULL,
    identified INTEGER NOT NULL,
    change REAL NOT NULL,
    change_sd REAL NOT NULL,
    grid_changes TEXT NOT NULL,
    log_likelihood_profile TEXT NOT NULL,
    first_sample INTEGER NOT NULL,
    samples_used INTEGER NOT NULL,
    received_ns INTEGER NOT NULL,
    PRIMARY KEY (experiment, stamp_ns, run, fault)
);
"""
ONSET_TABLE = """
CREATE TABLE IF NOT EXISTS onsets (
    experiment TEXT NOT NULL REFERENCES experiments(name),
    stamp_ns INTEGER NOT NULL,
    run INTEGER NOT NULL,
    hypothesis TEXT NOT NULL,
    onset_revolution INTEGER NOT NULL,
    onset_stamp_ns INTEGER NOT NULL,
    alarm_revolution INTEGER NOT NULL,
    log_likelihood_ratios TEXT NOT NULL,
    samples_used INTEGER NOT NULL,
    received_ns INTEGER NOT NULL,
    PRIMARY KEY (experiment, stamp_ns, run)
);
"""
ADDED_TABLES = {"evidence": EVIDENCE_TABLE, "severity": SEVERITY_TABLE, "onsets": ONSET_TABLE}
ADDED_COLUMNS = ("aircraft", "last_verdict")   # of experiments (issue 30), nullable
# of evidence: the run's sample counts, whether its sums cover a design run (core/sequential
# run_coverage); NULL in rows stored before them (counted, as they were)
ADDED_EVIDENCE_COLUMNS = ("samples_used", "samples_rejected")
BUSY_TIMEOUT_S = 30.0   # another station's write transaction is waited for this long


def _execute_script(db, script: str) -> None:
    """The statements of a script one by one (sqlite3's executescript commits first: it
    would end the write transaction a schema change runs in)."""
    for statement in script.split(";"):
        if statement.strip():
            db.execute(statement)


def _meta_rows(**extra) -> dict:
    return {"schema_version": str(SCHEMA_VERSION), "store_id": str(uuid.uuid4()),
            "created_ns": str(time.time_ns()), "format": "hums ground-station store", **extra}


def _create_store_file(path: Path) -> str:
    """A new store at ``path``, made whole under a temporary name and hard-linked in: another
    station opening the same new file at once (two aircraft's ground stations starting together)
    sees either no file or a complete store, never the empty or table-less file of a store being
    made (which it would refuse as "empty" or "another program's database"); the station whose
    link loses opens the winner's store. -> "sqlite"."""
    tmp = path.with_name(f".{path.name}.new-{uuid.uuid4().hex}")
    db = sqlite3.connect(str(tmp), isolation_level=None)
    try:
        db.execute("PRAGMA journal_mode=WAL")
        db.execute("BEGIN IMMEDIATE")
        _execute_script(db, SCHEMA)
        for script in ADDED_TABLES.values():
            _execute_script(db, script)
        for col in ADDED_COLUMNS:
            db.execute(f"ALTER TABLE experiments ADD COLUMN {col} TEXT")
        db.executemany("INSERT OR REPLACE INTO store_meta VALUES (?, ?)", _meta_rows().items())
        db.execute("COMMIT")
    finally:
        db.close()
    try:
        os.link(tmp, path)
    except FileExistsError:
        pass               # another station made it first: its store is the one
    except OSError:        # a file system without hard links: the file as it is
        if not path.exists():
            os.replace(tmp, path)
    finally:
        for leftover in (tmp, Path(f"{tmp}-wal"), Path(f"{tmp}-shm")):
            leftover.unlink(missing_ok=True)
    return "sqlite"


class StoreError(RuntimeError):
    pass


@dataclasses.dataclass(frozen=True)
class Design:
    n_required: int  # N
    n_threshold: int  # n_D
    p_fa: float  # single run
    p_d: float
    design_p_fa: float  # E12
    design_p_d: float  # E13
    source: str
    target_p_fa: float | None = None
    target_p_d: float | None = None
    stop_early: bool = True


def p_tail(n_total: int, n_threshold: int, p: float) -> float:
    """P(n >= n_D) for n ~ Binomial(N, p) (E12/E13); via the core when available."""
    try:
        from hums_mmae.core.experiment import p_tail as core_tail

        return float(core_tail(n_total, n_threshold, p))
    except Exception:  # noqa: BLE001 - the formula itself
        return float(sum(math.comb(n_total, i) * p ** i * (1 - p) ** (n_total - i)
                         for i in range(max(n_threshold, 0), n_total + 1)))


def make_design(p_fa: float, p_d: float, target_p_fa: float = 0.05, target_p_d: float = 0.95,
                n_required: int = 0, n_threshold: int = 0, source: str = "parameters",
                stop_early: bool = True, n_max: int = 500) -> Design:
    """N and n_D given directly (both > 0), or designed from single-run p_FA/p_D (the smallest
    N meeting the targets, experiment.design)."""
    for name, v in (("p_fa", p_fa), ("p_d", p_d)):
        if not (isinstance(v, (int, float)) and 0.0 <= v <= 1.0):
            raise ValueError(f"single-run {name} must be in [0, 1], got {v!r}")
    if n_required > 0 or n_threshold > 0:
        if not (n_required >= 1 and 0 <= n_threshold <= n_required + 1):
            raise ValueError(f"need N >= 1 and 0 <= n_D <= N + 1, got N={n_required}, "
                             f"n_D={n_threshold}")
        return Design(n_required, n_threshold, p_fa, p_d, p_tail(n_required, n_threshold, p_fa),
                      p_tail(n_required, n_threshold, p_d), source, target_p_fa, target_p_d,
                      stop_early)
    from hums_mmae.core.experiment import design

    d = design(p_fa, p_d, target_p_fa, target_p_d, n_max)
    if not d.achievable:
        raise ValueError(f"no N-of-n_D design: {d.message}")
    return Design(int(d.n_total), int(d.n_threshold), p_fa, p_d, float(d.P_FA), float(d.P_D),
                  source, target_p_fa, target_p_d, stop_early)


def _read_json(path):
    try:
        return json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ValueError(f"calibration {path}: cannot be read ({e})") from None


def is_baseline_calibration(path) -> bool:
    """A `hums calibrate` file (core/calibration.py) rather than a Monte-Carlo result."""
    data = _read_json(path)
    return isinstance(data, dict) and data.get("format") == "hums-calibration"


def has_monte_carlo(path) -> bool:
    """A `hums calibrate` file carrying the Monte-Carlo figures of its calibrated bank."""
    data = _read_json(path)
    return isinstance(data, dict) and isinstance(data.get("monte_carlo"), dict)


def calibration_run_revs(path) -> int:
    """The single runs' length in revolutions that a Monte-Carlo result's p_FA / p_D belong to:
    a `hums calibrate` file's Monte-Carlo figures (monte_carlo.revs_per_run), else the cells'
    own revs_per_run (study_cell's results; every cell must agree). A file that records none
    was made before the run length was a parameter: of the paper's runs (DEFAULT_RUN_REVS).
    Cells of different lengths are a ValueError naming the file."""
    from hums_truth.acquisition import DEFAULT_RUN_REVS

    data = _read_json(path)
    if isinstance(data, dict) and isinstance(data.get("monte_carlo"), dict) \
            and "revs_per_run" in data["monte_carlo"]:
        return int(data["monte_carlo"]["revs_per_run"])
    found = set()
    found.update(int(c["revs_per_run"]) for c in _cells(data)
                 if isinstance(c.get("revs_per_run"), int))
    if len(found) > 1:
        raise ValueError(f"calibration {path}: cells of runs of {sorted(found)} revolutions: "
                         "the single-run p_FA / p_D of one run length are needed")
    return found.pop() if found else DEFAULT_RUN_REVS


def _cells(x):
    """Every dict with a "p_fa" or "p_d" entry in a nesting of dicts and lists (Monte-Carlo
    cell results), depth first."""
    if isinstance(x, dict):
        if "p_fa" in x or "p_d" in x:
            yield x
        for v in x.values():
            yield from _cells(v)
    elif isinstance(x, list):
        for v in x:
            yield from _cells(v)


def read_calibration(path, fault: str = "") -> tuple[float, float, str]:
    """Single-run (p_fa, p_d, description) from a Monte-Carlo result JSON.

    A `hums calibrate` file gives the Monte-Carlo cells of its calibrated bank ("monte_carlo":
    the undamaged and damaged cells on the truth it was calibrated on), read the same way.

    Accepted: {"p_fa": x, "p_d": y} at the top level, or any nesting of cell results (dicts
    with "p_fa" / "p_d" entries and "names" / "true_index", as montecarlo.CellResult.to_dict
    writes them). p_fa comes from the undamaged-truth cell; p_d from the damaged cell of
    ``fault`` if given, else the smallest p_d of all damaged cells (conservative).
    """
    data = _read_json(path)
    source = f"{path}"
    if isinstance(data, dict) and data.get("format") == "hums-calibration":
        mc = data.get("monte_carlo")
        if not isinstance(mc, dict):
            raise ValueError(f"calibration {path}: a baseline calibration without Monte-Carlo "
                             "figures (hums calibrate --monte-carlo RUNS): give --p-fa / --p-d")
        source = f"{path} (Monte Carlo of the calibrated bank: {mc.get('description', '')})"
        data = mc.get("cells", mc)
    if isinstance(data, dict) and isinstance(data.get("p_fa"), (int, float)) and isinstance(
            data.get("p_d"), (int, float)):
        return float(data["p_fa"]), float(data["p_d"]), source
    cells = list(_cells(data))
    pfa = [c["p_fa"] for c in cells if isinstance(c.get("p_fa"), (int, float))]
    pd_cells = [c for c in cells if isinstance(c.get("p_d"), (int, float))]
    if fault:
        pd_cells = [c for c in pd_cells if _true_name(c) == fault]
    if not pfa or not pd_cells:
        raise ValueError(f"calibration {path}: need an undamaged cell with p_fa and a damaged "
                         f"cell with p_d{f' for {fault}' if fault else ''}")
    pd = min(float(c["p_d"]) for c in pd_cells)
    return float(max(pfa)), pd, source + (f" ({fault})" if fault else " (min p_d)")


def _true_name(cell) -> str:
    names, ti = cell.get("names"), cell.get("true_index")
    if isinstance(names, list) and isinstance(ti, int) and 0 <= ti < len(names):
        return str(names[ti])
    return str(cell.get("true", ""))


@dataclasses.dataclass
class Verdict:
    design: Design
    runs_counted: int
    detections: int
    decision: int
    complete: bool
    last_identified: str
    last_stamp_ns: int

    @property
    def decision_name(self) -> str:
        return DECISION_NAMES[self.decision]

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self.design)
        return {"N": self.design.n_required, "n_D": self.design.n_threshold,
                "runs_counted": self.runs_counted, "detections": self.detections,
                "decision": self.decision_name, "complete": self.complete,
                "design_P_FA": self.design.design_p_fa, "design_P_D": self.design.design_p_d,
                "single_run_p_fa": self.design.p_fa, "single_run_p_d": self.design.p_d,
                "source": self.design.source, "last_identified": self.last_identified,
                "design": d}


SEVERITY_COLUMNS = ("stamp_ns", "run", "fault", "flight_id", "flight_hours", "flight_elapsed_s",
                    "identified", "change", "change_sd", "grid_changes",
                    "log_likelihood_profile", "first_sample", "samples_used")


@dataclasses.dataclass(frozen=True)
class SeverityRow:
    """One run's severity estimate of one fault as the store keeps it (SeverityEstimate.msg):
    the profile on its grid (E21) is what a flight's estimate sums."""
    stamp_ns: int
    run: int
    fault: str
    flight_id: str
    flight_hours: float | None     # None: not given onboard (the recorded flight time counts)
    flight_elapsed_s: float
    identified: bool
    change: float
    change_sd: float
    grid_changes: tuple
    log_likelihood_profile: tuple
    first_sample: int = 0
    samples_used: int = 0

    def values(self) -> tuple:
        """The row's columns in SEVERITY_COLUMNS order, as stored (lists as JSON)."""
        return (int(self.stamp_ns), int(self.run), str(self.fault), str(self.flight_id),
                None if self.flight_hours is None else float(self.flight_hours),
                float(self.flight_elapsed_s), int(bool(self.identified)), float(self.change),
                float(self.change_sd), json.dumps([float(x) for x in self.grid_changes]),
                json.dumps([float(x) for x in self.log_likelihood_profile]),
                int(self.first_sample), int(self.samples_used))

    @classmethod
    def of(cls, r) -> SeverityRow:
        return cls(int(r[0]), int(r[1]), r[2], r[3], None if r[4] is None else float(r[4]),
                   float(r[5]), bool(r[6]), float(r[7]), float(r[8]), tuple(json.loads(r[9])),
                   tuple(json.loads(r[10])), int(r[11]), int(r[12]))


ONSET_COLUMNS = ("stamp_ns", "run", "hypothesis", "onset_revolution", "onset_stamp_ns",
                 "alarm_revolution", "log_likelihood_ratios", "samples_used")


@dataclasses.dataclass(frozen=True)
class Onset:
    """A run's fault onset as the store keeps it (OnsetEstimate.msg, final)."""
    stamp_ns: int
    run: int
    hypothesis: str
    onset_revolution: int
    onset_stamp_ns: int
    alarm_revolution: int
    log_likelihood_ratios: tuple
    samples_used: int

    @classmethod
    def of(cls, r) -> Onset:
        return cls(int(r[0]), int(r[1]), r[2], int(r[3]), int(r[4]), int(r[5]),
                   tuple(json.loads(r[6])), int(r[7]))


def evaluate(design: Design, runs: int, detections: int) -> tuple[int, bool]:
    """(decision, complete) of the N-of-n_D rule after ``runs`` counted runs."""
    n, nd = design.n_required, design.n_threshold
    if detections >= nd:
        return DAMAGE, runs >= n or design.stop_early
    if detections + (n - runs) < nd:  # cannot reach n_D any more
        return NO_DAMAGE, runs >= n or design.stop_early
    return PENDING, False


def check_store_file(path: Path, new_store: bool = False) -> str:
    """What ``path`` is: "absent", "empty" (allowed with ``new_store`` only) or "sqlite";
    StoreError naming the path for an empty file without ``new_store`` and for a file that is
    not SQLite."""
    if not path.exists():
        return "absent"
    if path.is_dir():
        raise StoreError(f"ground-station store {path} is a directory")
    with open(path, "rb") as f:
        head = f.read(len(SQLITE_MAGIC))
    if not head:
        if new_store:
            return "empty"
        raise StoreError(f"ground-station store {path} is empty (0 bytes): its runs are gone or "
                         "it was never a store; refusing to start a new count in it (ask for a "
                         "new store: parameter new_store / hums fly --new-store)")
    if head != SQLITE_MAGIC:
        raise StoreError(f"ground-station store {path} is not a SQLite file: not touching it")
    return "sqlite"


class StoreRows:
    """The rows of an experiment, read and written the same way in every store dialect: the
    SQLite file (GroundStationStore) and the PostgreSQL server (ground_station_pg.PostgresStore).
    A subclass sets ``db`` (a DB-API connection in autocommit), ``experiment``, ``design`` and
    its dialect: ``PLACEHOLDER`` and ``INSERT_NEW`` (an insert that keeps an existing row: the
    key (experiment, stamp_ns, run) makes a run stored twice a no-op, no double counting)."""

    PLACEHOLDER = "?"
    INSERT_NEW = "INSERT OR IGNORE INTO {table} VALUES ({values})"

    def _query(self, sql: str, args=()):
        """``sql`` written with ``?`` placeholders, run in this store's dialect."""
        return self.db.execute(sql.replace("?", self.PLACEHOLDER), args)

    def _insert_new(self, table: str, values: tuple) -> bool:
        """One row into ``table`` unless its key is stored; -> new."""
        sql = self.INSERT_NEW.format(table=table,
                                     values=",".join([self.PLACEHOLDER] * len(values)))
        return self.db.execute(sql, values).rowcount == 1

    def add_run(self, stamp_ns: int, run: int, identified_index: int, identified_name: str,
                detected: bool, fitness) -> tuple[bool, bool]:
        """-> (new, counted). A run already stored is ignored (no double counting)."""
        counted = not self.verdict().complete
        new = self._insert_new("runs", (
            self.experiment, int(stamp_ns), int(run), int(identified_index), str(identified_name),
            int(bool(detected)), json.dumps([float(x) for x in fitness]), int(counted),
            time.time_ns()))
        return new, new and counted

    def add_evidence(self, stamp_ns: int, run: int, identified_index: int, identified_name: str,
                     log_likelihood_ratios, samples_used: int | None = None,
                     samples_rejected: int | None = None) -> bool:
        """One run's evidence (E19) and its sample counts; -> new. A run already stored is
        ignored (no double counting, as add_run). Every run is kept, also one whose evidence
        is partial: whether it counts is decided when the verdict is replayed."""
        return self._insert_new("evidence", (
            self.experiment, int(stamp_ns), int(run), int(identified_index),
            str(identified_name), json.dumps([float(x) for x in log_likelihood_ratios]),
            time.time_ns(), None if samples_used is None else int(samples_used),
            None if samples_rejected is None else int(samples_rejected)))

    def evidence(self) -> list:
        """The experiment's runs of evidence in flight order: (stamp_ns, run, identified_index,
        identified_name, log-likelihood ratios, samples_used, samples_rejected); the counts
        None in rows stored before they were kept."""
        rows = self._query("SELECT stamp_ns, run, identified_index, identified_name, "
                           "log_likelihood_ratios, samples_used, samples_rejected FROM evidence "
                           "WHERE experiment = ? ORDER BY stamp_ns, run",
                           (self.experiment,)).fetchall()
        return [(r[0], r[1], r[2], r[3], json.loads(r[4]), r[5], r[6]) for r in rows]

    def add_severity(self, row: SeverityRow) -> bool:
        """One run's severity estimate of one fault (E21-E23); -> new (a run's fault stored once,
        as add_run)."""
        return self._insert_new("severity", (self.experiment, *row.values(), time.time_ns()))

    def severity(self) -> list:
        """The experiment's severity estimates (SeverityRow) in flight order."""
        rows = self._query(f"SELECT {', '.join(SEVERITY_COLUMNS)} FROM severity WHERE "
                           "experiment = ? ORDER BY stamp_ns, run, fault",
                           (self.experiment,)).fetchall()
        return [SeverityRow.of(r) for r in rows]

    def add_onset(self, stamp_ns: int, run: int, hypothesis: str, onset_revolution: int,
                  onset_stamp_ns: int, alarm_revolution: int, log_likelihood_ratios,
                  samples_used: int) -> bool:
        """A run's fault onset (issue 32) with its evidence from the onset on; -> new."""
        return self._insert_new("onsets", (
            self.experiment, int(stamp_ns), int(run), str(hypothesis), int(onset_revolution),
            int(onset_stamp_ns), int(alarm_revolution),
            json.dumps([float(x) for x in log_likelihood_ratios]), int(samples_used),
            time.time_ns()))

    def onsets(self) -> dict:
        """(stamp_ns, run) of the run's final decision -> Onset."""
        rows = self._query(f"SELECT {', '.join(ONSET_COLUMNS)} FROM onsets WHERE "
                           "experiment = ?", (self.experiment,)).fetchall()
        return {(r[0], r[1]): Onset.of(r) for r in rows}

    def set_last_verdict(self, text: str) -> None:
        """The verdict as last published, for the fleet report (fleet_report)."""
        self._query("UPDATE experiments SET last_verdict = ? WHERE name = ?",
                    (str(text), self.experiment))

    def verdict(self) -> Verdict:
        runs, det = self._query(
            "SELECT COUNT(*), COALESCE(SUM(detected), 0) FROM runs WHERE experiment = ? AND "
            "counted = 1", (self.experiment,)).fetchone()
        last = self._query("SELECT identified_name, stamp_ns FROM runs WHERE experiment = ? "
                           "AND counted = 1 ORDER BY received_ns DESC, stamp_ns DESC LIMIT 1",
                           (self.experiment,)).fetchone()
        decision, complete = evaluate(self.design, int(runs), int(det))
        return Verdict(self.design, int(runs), int(det), decision, complete,
                       last[0] if last else "", int(last[1]) if last else 0)

    def runs(self) -> list:
        cols = ("stamp_ns", "run", "identified_index", "identified_name", "detected", "fitness",
                "counted", "received_ns")
        rows = self._query(f"SELECT {', '.join(cols)} FROM runs WHERE experiment = ? ORDER BY "
                           "stamp_ns, run", (self.experiment,)).fetchall()
        return [dict(zip(cols, r)) for r in rows]

    def close(self):
        self.db.close()


class GroundStationStore(StoreRows):
    """The embedded store: one SQLite file (module docstring); its rows: StoreRows."""

    def __init__(self, path, experiment: str, design: Design, new_store: bool = False,
                 aircraft: str = ""):
        """``aircraft``: the tail number whose runs these are (issue 30.3): several aircraft's
        experiments live in one store, each under the key "TAIL/experiment" (the experiment
        alone for ""), its tail in the experiments' ``aircraft`` column; every run and evidence
        row is keyed by that experiment key, so two aircraft never share a count."""
        self.aircraft = str(aircraft)
        if "/" in self.aircraft:
            raise StoreError(f"aircraft {self.aircraft!r}: a tail number without '/'")
        experiment = f"{self.aircraft}/{experiment}" if self.aircraft else experiment
        self.path = Path(path)
        state = check_store_file(self.path, new_store)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if state == "absent":   # made whole elsewhere, then linked in: never seen half-made
            state = _create_store_file(self.path)
        self.db = sqlite3.connect(str(self.path), isolation_level=None, check_same_thread=False,
                                  timeout=BUSY_TIMEOUT_S)
        try:
            self._open_schema(state)
        except (StoreError, sqlite3.DatabaseError) as e:
            self.db.close()
            if isinstance(e, StoreError):
                raise
            raise StoreError(f"ground-station store {self.path} is unreadable: {e}") from None
        self.experiment = experiment
        row = self.db.execute("SELECT n_required, n_threshold, p_fa, p_d, design_p_fa, design_p_d,"
                              " source, target_p_fa, target_p_d, stop_early, experiment_id FROM "
                              "experiments WHERE name = ?", (experiment,)).fetchone()
        created = False
        if row is None:   # INSERT OR IGNORE: a station starting the same experiment at once wins
            self.experiment_id = str(uuid.uuid4())
            cur = self.db.execute(
                "INSERT OR IGNORE INTO experiments (name, experiment_id, created_ns, n_required,"
                " n_threshold, p_fa, p_d, design_p_fa, design_p_d, target_p_fa, "
                "target_p_d, source, stop_early, aircraft) VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?)",
                (experiment, self.experiment_id, time.time_ns(), design.n_required,
                 design.n_threshold, design.p_fa, design.p_d, design.design_p_fa,
                 design.design_p_d, design.target_p_fa, design.target_p_d,
                 design.source, int(design.stop_early), self.aircraft))
            created = cur.rowcount == 1
            if not created:
                row = self.db.execute(
                    "SELECT n_required, n_threshold, p_fa, p_d, design_p_fa, design_p_d, source, "
                    "target_p_fa, target_p_d, stop_early, experiment_id FROM experiments WHERE "
                    "name = ?", (experiment,)).fetchone()
        if created:
            self.design = design
            self.resumed = False
        else:
            stored = Design(row[0], row[1], row[2], row[3], row[4], row[5], row[6], row[7], row[8],
                            bool(row[9]))
            if (stored.n_required, stored.n_threshold) != (design.n_required, design.n_threshold):
                raise StoreError(
                    f"experiment {experiment!r} in {self.path} was started with N="
                    f"{stored.n_required}, n_D={stored.n_threshold}; this start asks for N="
                    f"{design.n_required}, n_D={design.n_threshold}: use another experiment name")
            self.design = stored
            self.experiment_id = row[10]
            self.resumed = True

    def _open_schema(self, state: str) -> None:
        tables = {r[0] for r in self.db.execute("SELECT name FROM sqlite_master WHERE type = "
                                                "'table'")}
        if state == "sqlite" and not {"experiments", "runs"} <= tables:
            raise StoreError(f"ground-station store {self.path} is another program's SQLite "
                             f"database (tables {sorted(tables)}): not touching it")
        self.db.execute("PRAGMA journal_mode=WAL")
        self.db.execute("PRAGMA synchronous=FULL")
        # every change of the schema in one write transaction, the tables read again inside it:
        # two stations opening one file at once upgrade it once, in turn (the other waits)
        self.db.execute("BEGIN IMMEDIATE")
        try:
            self._upgrade_schema()
            self.db.execute("COMMIT")
        except BaseException:
            self.db.execute("ROLLBACK")
            raise
        meta = dict(self.db.execute("SELECT key, value FROM store_meta"))
        version = int(meta.get("schema_version", 0))
        if version != SCHEMA_VERSION:
            raise StoreError(f"ground-station store {self.path} has schema version {version}; "
                             f"this version reads {SCHEMA_VERSION}")
        self.store_id = meta["store_id"]

    def _upgrade_schema(self) -> None:
        """Inside a write transaction: a schema 1 store upgraded, the tables and columns added
        to schema 2 since created."""
        tables = {r[0] for r in self.db.execute("SELECT name FROM sqlite_master WHERE type = "
                                                "'table'")}
        if "store_meta" not in tables and "experiments" in tables:  # schema 1: upgrade
            self.db.execute("CREATE TABLE store_meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)")
            self.db.execute("ALTER TABLE experiments ADD COLUMN experiment_id TEXT")
            for (name,) in self.db.execute("SELECT name FROM experiments").fetchall():
                self.db.execute("UPDATE experiments SET experiment_id = ? WHERE name = ?",
                                (str(uuid.uuid4()), name))
            self._write_meta(upgraded_from="1")
        elif "store_meta" not in tables:
            _execute_script(self.db, SCHEMA)
            self._write_meta()
        for table, script in ADDED_TABLES.items():   # added to schema 2 since
            if table not in tables:
                _execute_script(self.db, script)
        columns = {r[1] for r in self.db.execute("PRAGMA table_info(experiments)")}
        for col in ADDED_COLUMNS:
            if col not in columns:
                self.db.execute(f"ALTER TABLE experiments ADD COLUMN {col} TEXT")
        columns = {r[1] for r in self.db.execute("PRAGMA table_info(evidence)")}
        for col in ADDED_EVIDENCE_COLUMNS:   # appended: after received_ns, as in SCHEMA
            if col not in columns:
                self.db.execute(f"ALTER TABLE evidence ADD COLUMN {col} INTEGER")

    def _write_meta(self, **extra) -> None:
        self.db.executemany("INSERT OR REPLACE INTO store_meta VALUES (?, ?)",
                            _meta_rows(**extra).items())


def fleet_report(path) -> list:
    """Every aircraft's experiments in a store (``hums fleet STORE``): aircraft, experiment, the
    design's source, runs and evidence stored, the last verdict published. Read-only."""
    path = Path(path)
    if check_store_file(path) != "sqlite":
        raise StoreError(f"ground-station store {path} does not exist")
    db = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    try:
        cols = {r[1] for r in db.execute("PRAGMA table_info(experiments)")}
        if not cols:
            raise StoreError(f"ground-station store {path} has no experiments table")
        has_ev = db.execute("SELECT 1 FROM sqlite_master WHERE name = 'evidence'").fetchone()
        out = []
        for name, source in db.execute("SELECT name, source FROM experiments ORDER BY name"):
            row = dict(zip(("aircraft", "last_verdict"), db.execute(
                "SELECT " + ", ".join(c if c in cols else "NULL" for c in
                                      ("aircraft", "last_verdict"))
                + " FROM experiments WHERE name = ?", (name,)).fetchone()))
            tail = row["aircraft"] or ""
            runs = db.execute("SELECT COUNT(*) FROM runs WHERE experiment = ?", (name,)).fetchone()[0]
            ev = db.execute("SELECT COUNT(*) FROM evidence WHERE experiment = ?",
                            (name,)).fetchone()[0] if has_ev else 0
            out.append({"aircraft": tail, "experiment": name[len(tail) + 1:] if tail else name,
                        "design": source, "final_decisions": int(runs), "evidence_runs": int(ev),
                        "last_verdict": row["last_verdict"] or ""})
        return out
    finally:
        db.close()
