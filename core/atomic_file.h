// Atomic file output: write to a temporary file in the target's directory, fsync, rename.
//
// A reader (or a crash) never sees a half-written target: either the previous content or
// the complete new content is present.
#pragma once

#include <filesystem>
#include <functional>
#include <ostream>
#include <string>

namespace stalk {

/// Write `target` atomically. `writer` fills the stream; it is written to
/// "<target>.tmp.<pid>" in the same directory, the stream state is checked, the data is
/// flushed and fsync'ed, and the temporary is renamed over `target`.
/// On any failure (including an exception thrown by `writer`) the temporary file is removed
/// and std::runtime_error is thrown naming the path and the cause; `target` is unchanged.
void write_file_atomically(const std::filesystem::path& target,
                           const std::function<void(std::ostream&)>& writer);

/// Append-only JSON-lines files (histories, caches) that a crash can cut: `line` (without its newline)
/// plus a newline appended to `file` (created if missing) and fsynced. A line written only in part (a
/// full disk) is cut off again, so that the file keeps ending after a whole line. Throws
/// std::runtime_error "cannot write the <what> <file>: <cause>" on failure.
void append_line_synced(const std::filesystem::path& file, const std::string& line, const std::string& what);
/// Ends `file` with a newline if its last line lacks one (a line a crash cut, which readers skip), so
/// that the next appended line is not glued to it. A missing or empty file is left alone. Throws like
/// append_line_synced.
void end_last_line(const std::filesystem::path& file, const std::string& what);

/// Whole file content as a string. Throws std::runtime_error naming the path on error.
std::string read_file(const std::filesystem::path& file);

}  // namespace stalk
