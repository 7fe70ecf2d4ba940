#include "storage.h"

#include <fcntl.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <chrono>
#include <string>

#include <spdlog/spdlog.h>

namespace procbake {

namespace {

double now_s()
{
    return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

}  // namespace

StorageWatch::StorageWatch(std::string dir, int64_t min_free_bytes) : m_dir(std::move(dir)), m_floor(min_free_bytes) {}

int64_t StorageWatch::free_bytes() const
{
    struct statvfs st;
    if (::statvfs(m_dir.c_str(), &st) != 0)
        return -1;
    return int64_t(st.f_bavail) * int64_t(st.f_frsize);
}

bool StorageWatch::probe()
{
    // A real write: a quota (EDQUOT) or a read-only remount is not visible in statvfs.
    std::string path = m_dir + "/.storage-probe";
    int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC | O_NOFOLLOW, 0600);
    if (fd < 0)
        return false;
    static const char block[64 << 10] = {};
    bool ok = ::write(fd, block, sizeof block) == ssize_t(sizeof block) && ::fsync(fd) == 0;
    ::close(fd);
    ::unlink(path.c_str());
    return ok;
}

bool StorageWatch::ok()
{
    int64_t free = free_bytes();
    std::lock_guard lock(m_mutex);
    bool good = free >= 0 && free >= m_floor + m_needed;
    if (good && m_faulted) {
        double t = now_s();
        if (t - m_last_probe < 1.0)
            good = false;
        else {
            m_last_probe = t;
            good = probe();
            if (good) {
                m_faulted = false;
                m_needed = 0;
            }
        }
    }
    if (m_low.exchange(!good) != !good) {
        if (good)
            spdlog::info("storage: {} bytes free on the data folder; taking work again", free);
        else
            spdlog::warn("storage: low ({} bytes free, floor {}); no job starts, submits get 507", free, m_floor);
    }
    return good;
}

void StorageWatch::fault(int64_t needed)
{
    std::lock_guard lock(m_mutex);
    m_faulted = true;
    m_needed = std::max(m_needed, std::max<int64_t>(needed, 0));
    m_last_probe = now_s();
    m_faults++;
    m_low = true;
}

}  // namespace procbake
