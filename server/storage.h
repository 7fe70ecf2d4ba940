#pragma once
/// Free space on the data folder and the pause after a full disk (issue 15, D4). A job
/// never fails for lack of space: when a write of a running job fails (ENOSPC, EDQUOT, or
/// any other io error on --data: a job cannot choose where it writes, so such an error is
/// never the job's own), the queue puts the job back and calls fault(); while ok() is false
/// no job starts and submits answer 507. ok() turns true again by itself once the free
/// space is at least the floor (--min-free-bytes) plus what the faulting job needed, and a
/// probe write under the folder succeeds.
/// Threads: every method is thread-safe. Cost: one statvfs per ok(); the probe (64 KiB
/// written, fsynced, removed) at most once a second, only while paused.
#include <atomic>
#include <cstdint>
#include <mutex>
#include <string>

namespace procbake {

class StorageWatch {
public:
    /// dir: the data folder; min_free_bytes ≥ 0 (0: only faults pause).
    StorageWatch(std::string dir, int64_t min_free_bytes);
    /// Bytes an unprivileged writer may still use on dir (statvfs f_bavail × f_frsize),
    /// -1 when statvfs fails.
    int64_t free_bytes() const;
    /// True when work may go on (see the file comment). Updates low().
    bool ok();
    /// A write failed; `needed` ≥ 0: the bytes the failing job is estimated to need.
    /// Work resumes once free ≥ floor + needed and a probe write succeeds.
    void fault(int64_t needed);
    /// The state the last ok() found (false before any call), for /healthz and /metrics.
    bool low() const { return m_low.load(); }
    int64_t floor() const { return m_floor; }
    uint64_t faults() const { return m_faults.load(); }

private:
    bool probe();
    std::string m_dir;
    int64_t m_floor;
    std::mutex m_mutex;
    bool m_faulted = false;
    int64_t m_needed = 0;
    double m_last_probe = 0;
    std::atomic<bool> m_low{false};
    std::atomic<uint64_t> m_faults{0};
};

}  // namespace procbake
