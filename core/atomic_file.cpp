#include "core/atomic_file.h"

#include <cerrno>
#include <cstring>
#include <fcntl.h>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <sys/stat.h>
#include <unistd.h>

namespace stalk {
namespace {

std::string errno_text(int err) { return err != 0 ? std::string(std::strerror(err)) : std::string("unknown error"); }

[[noreturn]] void fail(const std::filesystem::path& target, const std::string& what) {
    throw std::runtime_error("write_file_atomically: cannot write '" + target.string() + "': " + what);
}

/// fsync a file (or directory) by path; returns 0 or the errno value.
int fsync_path(const std::filesystem::path& p, int flags) {
    const int fd = ::open(p.c_str(), flags | O_CLOEXEC);
    if (fd < 0) return errno;
    int err = 0;
    if (::fsync(fd) != 0) err = errno;
    if (::close(fd) != 0 && err == 0) err = errno;
    return err;
}

/// Removes the temporary file on scope exit unless released.
struct TempGuard {
    std::filesystem::path path;
    bool active = true;
    ~TempGuard() {
        if (active) {
            std::error_code ec;
            std::filesystem::remove(path, ec);
        }
    }
};

}  // namespace

void write_file_atomically(const std::filesystem::path& target,
                           const std::function<void(std::ostream&)>& writer) {
    if (target.empty()) fail(target, "empty path");
    std::filesystem::path tmp = target;
    tmp += ".tmp." + std::to_string(static_cast<long long>(::getpid()));
    TempGuard guard{tmp};

    {
        std::ofstream out;
        out.open(tmp, std::ios::out | std::ios::trunc | std::ios::binary);
        if (!out.is_open()) {
            const int err = errno;
            guard.active = false;  // nothing was created
            fail(target, "cannot create temporary file '" + tmp.string() + "': " + errno_text(err));
        }
        try {
            writer(out);
        } catch (const std::exception& e) {
            fail(target, std::string("writer failed: ") + e.what());
        } catch (...) {
            fail(target, "writer threw a non-standard exception");
        }
        errno = 0;
        out.flush();
        if (!out) fail(target, "stream error while writing '" + tmp.string() + "': " + errno_text(errno));
        out.close();
        if (out.fail()) fail(target, "error closing '" + tmp.string() + "': " + errno_text(errno));
    }

    if (const int err = fsync_path(tmp, O_RDONLY); err != 0)
        fail(target, "fsync of '" + tmp.string() + "' failed: " + errno_text(err));

    if (::rename(tmp.c_str(), target.c_str()) != 0) {
        const int err = errno;
        fail(target, "rename from '" + tmp.string() + "' failed: " + errno_text(err));
    }
    guard.active = false;

    // Make the rename durable. Failure here is not fatal: the content is already in place.
    std::filesystem::path dir = target.parent_path();
    if (dir.empty()) dir = ".";
    (void)fsync_path(dir, O_RDONLY | O_DIRECTORY);
}

std::string read_file(const std::filesystem::path& file) {
    std::ifstream in(file, std::ios::in | std::ios::binary);
    if (!in.is_open()) {
        const int err = errno;
        throw std::runtime_error("read_file: cannot open '" + file.string() + "': " + errno_text(err));
    }
    std::ostringstream ss;
    ss << in.rdbuf();
    if (in.bad() || ss.fail()) {
        // An empty file makes operator<<(streambuf*) set failbit on ss; that is not an error.
        if (in.bad() || std::filesystem::file_size(file) != 0)
            throw std::runtime_error("read_file: error reading '" + file.string() + "'");
    }
    return ss.str();
}

void append_line_synced(const std::filesystem::path& file, const std::string& line, const std::string& what) {
    const std::string text = line + "\n";
    const int fd = ::open(file.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
    if (fd < 0) throw std::runtime_error("cannot write the " + what + " " + file.string() + ": " + errno_text(errno));
    const off_t end = ::lseek(fd, 0, SEEK_END);
    const ssize_t n = ::write(fd, text.data(), text.size());
    int err = n < 0 ? errno : n != static_cast<ssize_t>(text.size()) ? ENOSPC : 0;
    // a line written in part is cut off again, so that the next append starts a line (if that fails too,
    // readers skip the cut line and end_last_line ends it)
    if (n > 0 && err != 0 && end >= 0 && ::ftruncate(fd, end) != 0) err = err != 0 ? err : errno;
    if (err == 0 && ::fsync(fd) != 0) err = errno;
    ::close(fd);
    if (err != 0) throw std::runtime_error("cannot write the " + what + " " + file.string() + ": " + errno_text(err));
}

void end_last_line(const std::filesystem::path& file, const std::string& what) {
    std::ifstream in(file, std::ios::binary);
    if (!in) return;
    in.seekg(0, std::ios::end);
    if (!in || in.tellg() <= 0) return;
    in.seekg(-1, std::ios::end);
    if (in.get() == '\n') return;
    in.close();
    const int fd = ::open(file.c_str(), O_WRONLY | O_APPEND | O_CLOEXEC);
    const bool ok = fd >= 0 && ::write(fd, "\n", 1) == 1 && ::fsync(fd) == 0;
    const int err = ok ? 0 : errno;
    if (fd >= 0) ::close(fd);
    if (!ok) throw std::runtime_error("cannot write the " + what + " " + file.string() + ": " + errno_text(err));
}

}  // namespace stalk
