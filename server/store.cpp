#include "store.h"

#include <chrono>

#include <sqlite3.h>

namespace procbake {

namespace {

Error db_error(sqlite3* db, const std::string& what)
{
    return Error{ErrorKind::internal, "", what + ": " + (db ? sqlite3_errmsg(db) : "no database")};
}

// A prepared statement that finalizes itself.
class Stmt {
public:
    Stmt(sqlite3* db, const char* sql) { sqlite3_prepare_v2(db, sql, -1, &m_s, nullptr); }
    ~Stmt() { sqlite3_finalize(m_s); }
    Stmt(const Stmt&) = delete;
    Stmt& operator=(const Stmt&) = delete;
    bool ok() const { return m_s != nullptr; }
    Stmt& bind(int i, const std::string& v)
    {
        sqlite3_bind_text(m_s, i, v.data(), int(v.size()), SQLITE_TRANSIENT);
        return *this;
    }
    Stmt& bind_or_null(int i, const std::string& v)
    {
        if (v.empty())
            sqlite3_bind_null(m_s, i);
        else
            bind(i, v);
        return *this;
    }
    Stmt& bind(int i, double v)
    {
        sqlite3_bind_double(m_s, i, v);
        return *this;
    }
    Stmt& bind(int i, int64_t v)
    {
        sqlite3_bind_int64(m_s, i, v);
        return *this;
    }
    int step() { return m_s ? sqlite3_step(m_s) : SQLITE_ERROR; }
    std::string text(int c) const
    {
        auto p = sqlite3_column_text(m_s, c);
        return p ? std::string(reinterpret_cast<const char*>(p), size_t(sqlite3_column_bytes(m_s, c))) : std::string();
    }
    double real(int c) const { return sqlite3_column_double(m_s, c); }
    int64_t integer(int c) const { return sqlite3_column_int64(m_s, c); }

private:
    sqlite3_stmt* m_s = nullptr;
};

constexpr const char* kColumns =
    "id, tenant, state, created_at, started_at, finished_at, idem_key, body_sha, job_json, plan_json, "
    "report_json, error_kind, error_field, error_message, attempts, cancel_requested";

JobRow read_row(const Stmt& s)
{
    JobRow r;
    r.id = s.text(0);
    r.tenant = s.text(1);
    r.state = s.text(2);
    r.created_at = s.real(3);
    r.started_at = s.real(4);
    r.finished_at = s.real(5);
    r.idem_key = s.text(6);
    r.body_sha = s.text(7);
    r.job_json = s.text(8);
    r.plan_json = s.text(9);
    r.report_json = s.text(10);
    r.error_kind = s.text(11);
    r.error_field = s.text(12);
    r.error_message = s.text(13);
    r.attempts = int(s.integer(14));
    r.cancel_requested = s.integer(15) != 0;
    return r;
}

}  // namespace

Store::~Store()
{
    if (m_db)
        sqlite3_close(m_db);
}

Status Store::exec(const char* sql)
{
    char* err = nullptr;
    if (sqlite3_exec(m_db, sql, nullptr, nullptr, &err) != SQLITE_OK) {
        std::string msg = err ? err : "unknown error";
        sqlite3_free(err);
        return Error{ErrorKind::internal, "", std::string("database: ") + msg};
    }
    return {};
}

namespace {
double now_unix()
{
    return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}
}  // namespace

Status Store::recover_attempts()
{
    // Schema of earlier versions: no deaths column, no run table.
    bool has_deaths = false;
    {
        Stmt s(m_db, "PRAGMA table_info(jobs)");
        while (s.step() == SQLITE_ROW)
            has_deaths |= s.text(1) == "deaths";
    }
    if (!has_deaths)
        if (Status st = exec("ALTER TABLE jobs ADD COLUMN deaths INTEGER NOT NULL DEFAULT 0"); !st)
            return st;
    if (Status st = exec("CREATE TABLE IF NOT EXISTS runs (started_at REAL NOT NULL)"); !st)
        return st;
    double previous_start = 0;
    {
        Stmt s(m_db, "SELECT max(started_at) FROM runs");
        if (s.step() == SQLITE_ROW)
            previous_start = s.real(0);
    }
    int64_t finished_in_run = 0;
    {
        Stmt s(m_db,
               "SELECT count(*) FROM jobs WHERE state IN ('succeeded', 'failed', 'canceled')"
               " AND finished_at >= ?1");
        s.bind(1, previous_start);
        if (s.step() == SQLITE_ROW)
            finished_in_run = s.integer(0);
    }
    {
        Stmt s(m_db, finished_in_run > 0 ? "UPDATE jobs SET deaths = deaths + 1 WHERE state = 'running'"
                                         : "UPDATE jobs SET deaths = deaths + 1, attempts = max(attempts - 1, 0)"
                                           " WHERE state = 'running'");
        if (s.step() != SQLITE_DONE)
            return db_error(m_db, "database: recovery");
    }
    Stmt s(m_db, "INSERT INTO runs (started_at) VALUES (?1)");
    s.bind(1, now_unix());
    if (s.step() != SQLITE_DONE)
        return db_error(m_db, "database: recovery");
    return exec("DELETE FROM runs WHERE started_at < (SELECT max(started_at) FROM runs)");
}

Status Store::open(const std::string& path, int max_attempts, RecoveryReport* recovery)
{
    std::lock_guard lock(m_mutex);
    if (sqlite3_open_v2(path.c_str(), &m_db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX,
                        nullptr) != SQLITE_OK)
        return db_error(m_db, "database: cannot open jobs.sqlite");
    sqlite3_busy_timeout(m_db, 5000);
    {
        Stmt s(m_db, "PRAGMA integrity_check");
        if (s.step() != SQLITE_ROW || s.text(0) != "ok")
            return Error{ErrorKind::internal, "", "database: PRAGMA integrity_check failed: " + s.text(0)};
    }
    for (const char* sql : {"PRAGMA journal_mode=WAL", "PRAGMA synchronous=FULL", "PRAGMA foreign_keys=ON"})
        if (Status st = exec(sql); !st)
            return st;
    Status st = exec(
        "CREATE TABLE IF NOT EXISTS jobs ("
        " seq INTEGER PRIMARY KEY AUTOINCREMENT,"
        " id TEXT NOT NULL UNIQUE, tenant TEXT NOT NULL, state TEXT NOT NULL,"
        " created_at REAL NOT NULL, started_at REAL NOT NULL DEFAULT 0, finished_at REAL NOT NULL DEFAULT 0,"
        " idem_key TEXT, body_sha TEXT, job_json TEXT NOT NULL, plan_json TEXT, report_json TEXT,"
        " error_kind TEXT, error_field TEXT, error_message TEXT,"
        " attempts INTEGER NOT NULL DEFAULT 0, cancel_requested INTEGER NOT NULL DEFAULT 0,"
        " UNIQUE (tenant, idem_key));"
        "CREATE INDEX IF NOT EXISTS jobs_tenant ON jobs (tenant, seq);"
        "CREATE INDEX IF NOT EXISTS jobs_state ON jobs (state, seq);"
        "CREATE TABLE IF NOT EXISTS artifacts ("
        " job_id TEXT NOT NULL REFERENCES jobs (id), name TEXT NOT NULL, bytes INTEGER NOT NULL,"
        " sha256 TEXT NOT NULL, content_type TEXT NOT NULL, PRIMARY KEY (job_id, name));");
    if (!st)
        return st;
    // Recovery after a crash: the bake of a running job was lost with the process. A death
    // counts against the jobs running at it (the poison-pill rule, issue 15 D5) only when
    // other jobs finished during the run that died, so the daemon was working and these
    // jobs are suspects; a crash loop that lets nothing finish (kills from outside, a bad
    // host) gives the attempt back. `deaths` counts every death, so a job that alone
    // crashes every run is still failed after 3 × max-attempts deaths.
    RecoveryReport rec;
    if (Status st = recover_attempts(); !st)
        return st;
    {
        Stmt s(m_db,
               "UPDATE jobs SET state = 'failed', finished_at = ?1, error_kind = 'internal', error_field = '',"
               " error_message = 'the daemon stopped during this job ' || deaths || ' times (' || attempts ||"
               " ' while other jobs finished); not retried'"
               " WHERE state = 'running' AND (attempts >= ?2 OR deaths >= 3 * ?2)");
        s.bind(1, double(time(nullptr))).bind(2, int64_t(max_attempts));
        if (s.step() != SQLITE_DONE)
            return db_error(m_db, "database: recovery");
        rec.failed = sqlite3_changes(m_db);
    }
    {
        Stmt s(m_db, "UPDATE jobs SET state = 'queued' WHERE state = 'running'");
        if (s.step() != SQLITE_DONE)
            return db_error(m_db, "database: recovery");
        rec.requeued = sqlite3_changes(m_db);
    }
    {
        // A cancel asked for before the crash is honoured now.
        Stmt s(m_db,
               "UPDATE jobs SET state = 'canceled', finished_at = ?1 WHERE state = 'queued' AND cancel_requested = 1");
        s.bind(1, double(time(nullptr)));
        s.step();
    }
    if (recovery)
        *recovery = rec;
    return {};
}

Status Store::insert(const JobRow& r)
{
    std::lock_guard lock(m_mutex);
    Stmt s(m_db,
           "INSERT INTO jobs (id, tenant, state, created_at, idem_key, body_sha, job_json, plan_json)"
           " VALUES (?1, ?2, 'queued', ?3, ?4, ?5, ?6, ?7)");
    s.bind(1, r.id).bind(2, r.tenant).bind(3, r.created_at).bind_or_null(4, r.idem_key).bind(5, r.body_sha);
    s.bind(6, r.job_json).bind(7, r.plan_json);
    int rc = s.step();
    if (rc == SQLITE_CONSTRAINT)
        return Error{ErrorKind::invalid_input, "Idempotency-Key", "Idempotency-Key: already used"};
    if (rc != SQLITE_DONE)
        return db_error(m_db, "database: insert");
    return {};
}

std::optional<JobRow> Store::get(const std::string& id)
{
    std::lock_guard lock(m_mutex);
    Stmt s(m_db, (std::string("SELECT ") + kColumns + " FROM jobs WHERE id = ?1").c_str());
    s.bind(1, id);
    if (s.step() != SQLITE_ROW)
        return std::nullopt;
    return read_row(s);
}

std::optional<JobRow> Store::get_by_key(const std::string& tenant, const std::string& key)
{
    std::lock_guard lock(m_mutex);
    Stmt s(m_db, (std::string("SELECT ") + kColumns + " FROM jobs WHERE tenant = ?1 AND idem_key = ?2").c_str());
    s.bind(1, tenant).bind(2, key);
    if (s.step() != SQLITE_ROW)
        return std::nullopt;
    return read_row(s);
}

std::vector<JobRow> Store::list(const std::string& tenant, const std::string& state, int limit)
{
    std::lock_guard lock(m_mutex);
    Stmt s(m_db, (std::string("SELECT ") + kColumns +
                  " FROM jobs WHERE tenant = ?1 AND (?2 = '' OR state = ?2) ORDER BY seq DESC LIMIT ?3")
                     .c_str());
    s.bind(1, tenant).bind(2, state).bind(3, int64_t(limit));
    std::vector<JobRow> out;
    while (s.step() == SQLITE_ROW)
        out.push_back(read_row(s));
    return out;
}

std::vector<std::string> Store::queued_ids()
{
    std::lock_guard lock(m_mutex);
    Stmt s(m_db, "SELECT id FROM jobs WHERE state = 'queued' ORDER BY seq");
    std::vector<std::string> out;
    while (s.step() == SQLITE_ROW)
        out.push_back(s.text(0));
    return out;
}

std::vector<std::string> Store::all_ids()
{
    std::lock_guard lock(m_mutex);
    Stmt s(m_db, "SELECT id FROM jobs");
    std::vector<std::string> out;
    while (s.step() == SQLITE_ROW)
        out.push_back(s.text(0));
    return out;
}

int Store::count_active(const std::string& tenant)
{
    std::lock_guard lock(m_mutex);
    Stmt s(m_db, "SELECT count(*) FROM jobs WHERE tenant = ?1 AND state IN ('queued', 'running')");
    s.bind(1, tenant);
    return s.step() == SQLITE_ROW ? int(s.integer(0)) : 0;
}

std::vector<std::pair<std::string, int64_t>> Store::count_by_state()
{
    std::lock_guard lock(m_mutex);
    std::vector<std::pair<std::string, int64_t>> out;
    for (const char* st : {"queued", "running", "succeeded", "failed", "canceled"}) {
        Stmt s(m_db, "SELECT count(*) FROM jobs WHERE state = ?1");
        s.bind(1, std::string(st));
        out.emplace_back(st, s.step() == SQLITE_ROW ? s.integer(0) : 0);
    }
    return out;
}

bool Store::mark_running(const std::string& id, double now)
{
    std::lock_guard lock(m_mutex);
    Stmt s(m_db,
           "UPDATE jobs SET state = 'running', started_at = ?2, attempts = attempts + 1"
           " WHERE id = ?1 AND state = 'queued'");
    s.bind(1, id).bind(2, now);
    return s.step() == SQLITE_DONE && sqlite3_changes(m_db) == 1;
}

Status Store::mark_succeeded(const std::string& id, double now, const std::string& report_json,
                             const std::vector<StoredArtifact>& artifacts)
{
    std::lock_guard lock(m_mutex);
    if (Status st = exec("BEGIN IMMEDIATE"); !st)
        return st;
    auto fail = [&](const char* what) {
        Error e = db_error(m_db, what);
        exec("ROLLBACK");
        return e;
    };
    {
        Stmt s(m_db, "DELETE FROM artifacts WHERE job_id = ?1");
        s.bind(1, id);
        if (s.step() != SQLITE_DONE)
            return fail("database: artifacts");
    }
    for (const auto& a : artifacts) {
        Stmt s(m_db, "INSERT INTO artifacts (job_id, name, bytes, sha256, content_type) VALUES (?1, ?2, ?3, ?4, ?5)");
        s.bind(1, id).bind(2, a.name).bind(3, a.bytes).bind(4, a.sha256).bind(5, a.content_type);
        if (s.step() != SQLITE_DONE)
            return fail("database: artifacts");
    }
    {
        Stmt s(m_db, "UPDATE jobs SET state = 'succeeded', finished_at = ?2, report_json = ?3 WHERE id = ?1");
        s.bind(1, id).bind(2, now).bind(3, report_json);
        if (s.step() != SQLITE_DONE)
            return fail("database: succeeded");
    }
    if (Status st = exec("COMMIT"); !st) {
        exec("ROLLBACK");
        return st;
    }
    return {};
}

Status Store::mark_failed(const std::string& id, double now, const std::string& kind, const std::string& field,
                          const std::string& message)
{
    std::lock_guard lock(m_mutex);
    Stmt s(m_db,
           "UPDATE jobs SET state = 'failed', finished_at = ?2, error_kind = ?3, error_field = ?4,"
           " error_message = ?5 WHERE id = ?1");
    s.bind(1, id).bind(2, now).bind(3, kind).bind(4, field).bind(5, message);
    if (s.step() != SQLITE_DONE)
        return db_error(m_db, "database: failed");
    return {};
}

bool Store::mark_canceled(const std::string& id, double now)
{
    std::lock_guard lock(m_mutex);
    Stmt s(m_db,
           "UPDATE jobs SET state = 'canceled', finished_at = ?2, cancel_requested = 1"
           " WHERE id = ?1 AND state IN ('queued', 'running')");
    s.bind(1, id).bind(2, now);
    return s.step() == SQLITE_DONE && sqlite3_changes(m_db) == 1;
}

bool Store::mark_cancel_requested(const std::string& id)
{
    std::lock_guard lock(m_mutex);
    Stmt s(m_db, "UPDATE jobs SET cancel_requested = 1 WHERE id = ?1 AND state IN ('queued', 'running')");
    s.bind(1, id);
    return s.step() == SQLITE_DONE && sqlite3_changes(m_db) == 1;
}

Status Store::requeue(const std::string& id)
{
    std::lock_guard lock(m_mutex);
    Stmt s(m_db,
           "UPDATE jobs SET state = 'queued', attempts = max(attempts - 1, 0) WHERE id = ?1 AND state = 'running'");
    s.bind(1, id);
    if (s.step() != SQLITE_DONE)
        return db_error(m_db, "database: requeue");
    return {};
}

bool Store::delete_finished(const std::string& id)
{
    std::lock_guard lock(m_mutex);
    if (!exec("BEGIN IMMEDIATE"))
        return false;
    Stmt a(m_db,
           "DELETE FROM artifacts WHERE job_id = ?1 AND EXISTS (SELECT 1 FROM jobs WHERE id = ?1"
           " AND state IN ('succeeded', 'failed', 'canceled'))");
    a.bind(1, id);
    Stmt j(m_db, "DELETE FROM jobs WHERE id = ?1 AND state IN ('succeeded', 'failed', 'canceled')");
    j.bind(1, id);
    if (a.step() != SQLITE_DONE || j.step() != SQLITE_DONE || sqlite3_changes(m_db) != 1 || !exec("COMMIT")) {
        exec("ROLLBACK");
        return false;
    }
    return true;
}

std::vector<std::string> Store::finished_before(double before)
{
    std::lock_guard lock(m_mutex);
    Stmt s(m_db,
           "SELECT id FROM jobs WHERE state IN ('succeeded', 'failed', 'canceled') AND finished_at > 0"
           " AND finished_at < ?1 ORDER BY finished_at");
    s.bind(1, before);
    std::vector<std::string> out;
    while (s.step() == SQLITE_ROW)
        out.push_back(s.text(0));
    return out;
}

int64_t Store::tenant_bytes(const std::string& tenant)
{
    std::lock_guard lock(m_mutex);
    Stmt s(m_db,
           "SELECT coalesce(sum(a.bytes), 0) FROM artifacts a JOIN jobs j ON a.job_id = j.id WHERE j.tenant = ?1");
    s.bind(1, tenant);
    return s.step() == SQLITE_ROW ? s.integer(0) : 0;
}

std::vector<StoredArtifact> Store::artifacts(const std::string& id)
{
    std::lock_guard lock(m_mutex);
    Stmt s(m_db, "SELECT name, bytes, sha256, content_type FROM artifacts WHERE job_id = ?1 ORDER BY rowid");
    s.bind(1, id);
    std::vector<StoredArtifact> out;
    while (s.step() == SQLITE_ROW)
        out.push_back({s.text(0), s.integer(1), s.text(2), s.text(3)});
    return out;
}

}  // namespace procbake
