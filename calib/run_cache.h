// The diagnosis's single simulations, kept on disk (JSON lines) so that a diagnosis that stops (a signal,
// an error, a blow-up, a crash) and is run again does not repeat the simulations it had finished, and so
// that a finished diagnosis's simulations can serve another one with other statistical options.
//
// A simulation of the diagnosis (lab_model's task) is one test of one seed (and, in the cutting test,
// one of the seed's cutting specimens) at one model point (log parameters theta, the active effects and
// their sizes). What it gives is fixed by that and by the inputs: the configuration less what only steers
// a search, the measured data (their grids), the CoV, the program's version and the engine's kernel
// variant, fingerprinted by the caller. Each line holds
//   {"inputs": fingerprint, "test": "bending", "seed": 3, "sub": 0, "theta": [...], "effects": [[name, g]],
//    "values": [...]}
// theta and g written as the hexadecimal bits of the doubles (exact), the values as JSON numbers (the
// shortest form that reads back to the same double: a replayed simulation gives the diagnosis the same
// bits as the simulation did, and the diagnosis is the same). Lines of other inputs are kept but never
// used (stale()); a last line a crash cut is skipped and ended before the next append (skipped()); a
// file with no simulation line at all is refused. Lines are appended and fsynced one by one, from any
// thread; a line written only in part (a full disk) is cut off again.
#pragma once

#include <cstdint>
#include <exception>
#include <filesystem>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace stalk {

/// The cache's file cannot be read or written, or is not a simulation file. On purpose no
/// std::runtime_error: the diagnosis takes a runtime_error of the model for a failed simulation (a
/// blown-up point), and a file that cannot be written must stop the run instead.
class RunCacheError : public std::exception {
   public:
    explicit RunCacheError(std::string what) : what_(std::move(what)) {}
    const char* what() const noexcept override { return what_.c_str(); }

   private:
    std::string what_;
};

class RunCache {
   public:
    /// The file's lines with this fingerprint are cached (a missing file is an empty cache; one that exists
    /// but cannot be read, or whose lines are none of them simulations, throws RunCacheError naming it); a
    /// last line cut by a crash is ended with a newline. The file is created by the first append.
    RunCache(std::filesystem::path file, std::string inputs);
    /// Another file's lines with this fingerprint that are not cached yet, appended to this file and cached.
    /// Returns how many. A missing, unreadable or foreign file throws RunCacheError naming it.
    std::size_t import(const std::filesystem::path& other);

    /// The key of one simulation: the test (0 bending, 1 compression, 2 cutting), the seed, the cutting
    /// specimen `sub` (0 otherwise), theta and the effects with their sizes, as exact bits.
    static std::string key(int test, std::uint64_t seed, int sub, const std::vector<double>& theta,
                           const std::vector<std::pair<std::string, double>>& effects);
    /// The cached outputs of `key` if they hold `size` values (counted in hits()); else nothing.
    std::optional<std::vector<double>> lookup(const std::string& key, std::size_t size) const;
    /// Records one simulation (counted in runs()) and appends its outputs (fsynced) unless the key already
    /// holds as many values; thread-safe. Values that are not finite are not kept (JSON has no NaN): such a
    /// simulation is run again. Throws RunCacheError naming the file when it cannot be written.
    void put(int test, std::uint64_t seed, int sub, const std::vector<double>& theta,
             const std::vector<std::pair<std::string, double>>& effects, const std::vector<double>& values);

    std::size_t cached() const;                           ///< simulations in the cache (read, imported and put)
    std::size_t runs() const { return locked(runs_); }     ///< put() calls: simulations run
    std::size_t written() const { return locked(written_); }  ///< lines put() appended
    std::size_t hits() const { return locked(hits_); }     ///< lookups answered from the cache
    std::size_t stale() const { return locked(stale_); }   ///< lines read with another inputs fingerprint
    std::size_t skipped() const { return locked(skipped_); }  ///< lines read that are not simulations (cut by a crash)
    const std::filesystem::path& path() const { return file_; }

   private:
    std::filesystem::path file_;
    std::string inputs_;
    std::map<std::string, std::vector<double>> cache_;
    std::size_t stale_ = 0, skipped_ = 0, runs_ = 0, written_ = 0;
    mutable std::size_t hits_ = 0;
    mutable std::mutex mutex_;
    std::size_t locked(const std::size_t& count) const;  ///< a counter, read under mutex_
    std::size_t read(const std::filesystem::path& from, bool append);
    void write_line(const std::string& line);  ///< under mutex_
};

}  // namespace stalk
