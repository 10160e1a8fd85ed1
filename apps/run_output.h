// Results of one laboratory run on disk, and the folder they are written into.
//
// A results folder DIR is built in "DIR.tmp.<pid>" next to it and renamed into place by commit(),
// so a crash or an error never leaves a half-written DIR (an unfinished temp folder is removed by
// the destructor). An existing DIR is replaced only if it is empty or looks like a previous results
// folder (has run.json); anything else is refused.
#pragma once

#include "apps/config.h"
#include "core/lab.h"

#include <nlohmann/json.hpp>

#include <filesystem>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace stalk::app {

/// Bad command-line input (exit code 2).
struct UsageError : std::runtime_error {
    using std::runtime_error::runtime_error;
};

class ResultsDir {
   public:
    explicit ResultsDir(const std::filesystem::path& target);  ///< throws UsageError for an unusable target
    ~ResultsDir();
    ResultsDir(const ResultsDir&) = delete;
    ResultsDir& operator=(const ResultsDir&) = delete;

    const std::filesystem::path& tmp() const { return tmp_; }        ///< write here
    const std::filesystem::path& target() const { return target_; }  ///< final location
    void commit();  ///< rename tmp() to target() (replacing a previous results folder)

   private:
    std::filesystem::path target_, tmp_;
    bool committed_ = false;
};

/// Where the run came from (recorded in run.json).
struct RunProvenance {
    std::string config_file;  ///< as given on the command line; "" = defaults
    std::string command;      ///< the command line
};

/// Abscissa of the curve of a test: column header and a short description.
std::string curve_x_column(const std::string& test);

/// curve.csv, breaks.csv and run.json into `dir` (each written atomically).
void write_run_outputs(const std::filesystem::path& dir, const TestRun& run, const StudyConfig& cfg,
                       const RunProvenance& prov, std::size_t vtk_frames);

/// The energy account's terms [J] in the account's order: work in and its parts, stored and its parts,
/// dissipated and its parts, the balance error (run.json's "energy" object holds them, sorted by name).
std::vector<std::pair<std::string, double>> energy_terms(const EnergyAccount& e);

/// The run.json document.
nlohmann::json run_json(const TestRun& run, const StudyConfig& cfg, const RunProvenance& prov, std::size_t vtk_frames);

/// Human-readable summary (several lines, ends with '\n').
std::string run_summary(const TestRun& run, const std::filesystem::path& out);

}  // namespace stalk::app
