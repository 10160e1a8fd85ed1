// Calibration commands of the stalk program (calibrate, study, convergence).
#pragma once

#include "apps/config.h"

#include <atomic>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace stalk::app {

/// Set by SIGINT/SIGTERM (lock-free, signal-safe): every laboratory test of the program polls it
/// (RunOptions::cancel) and throws stalk::Cancelled; a calibration keeps its finished evaluations.
extern std::atomic<bool> g_stop_requested;

/// lab_setup(cfg) with its runs cancellable by g_stop_requested: what every command runs.
LabSetup program_lab(const StudyConfig& cfg);
/// A calibration's results.json, from its folder or the file itself (`--from` of diagnose and ensemble):
/// `file` is set to the path read. UsageError naming the path and the rule when it cannot be read, is not
/// JSON or is not stalk-calibration-results/1.
nlohmann::json read_calibration_results(const std::string& from, std::filesystem::path& file);
/// What a calibration evaluation depends on besides theta (cmd_calibrate.cpp): its fingerprint keys the
/// evaluation history, so that --resume replays only what the same inputs made.
nlohmann::json evaluation_inputs(const StudyConfig& cfg, const MeasuredSet& meas, double cov);
/// `--replay FILE` of calibrate, study and an end-to-end diagnose: FILE's evaluations made with log's
/// inputs are copied into log's history (EvaluationLog::import) and so replayed; says on stderr (also
/// when quiet) how many, and how many were left out or copied unchecked.
std::size_t replay_into(EvaluationLog& log, const std::string& file);

struct CalibrateArgs {
    std::string config;        ///< "" = defaults
    std::string out;           ///< results folder
    std::string measurements;  ///< "" = the config's measured set
    bool resume = false;       ///< continue from out/history*.jsonl without repeating an evaluation
    std::string replay;        ///< "" or another run's history: its evaluations with the same inputs are copied in and replayed
    bool quiet = false;
    int threads = 0;           ///< OpenMP threads (0 = default)
    std::optional<double> cov; ///< calibrate: the CoV; study: run only this CoV
    std::string command;       ///< the command line, recorded in results
    std::vector<std::uint64_t> seeds;  ///< convergence: seeds (empty = the calibration seeds of the config)
    std::vector<std::string> tests;    ///< convergence: which tests (empty = all three)
};

struct EnsembleArgs {
    std::string config, out, measurements, from;  ///< from: a calibration's results.json ("" = the config's strengths)
    int members = 30;                  ///< seeds
    std::uint64_t base_seed = 1000;    ///< member seeds derive_seed(base_seed, k)
    std::optional<double> cov;         ///< overrides the CoV of the source
    bool quiet = false;
    int threads = 0;
    std::string command;
};

struct DiagnoseArgs {
    std::string from;          ///< calibration results folder or its results.json ("" = end to end: calibrate first)
    std::string config, measurements, out;
    std::string replay;        ///< end to end: "" or a calibration history whose evaluations with the same inputs are replayed
    std::vector<std::string> runs;  ///< diagnosis simulation files (DIR/diagnosis_runs.jsonl) whose simulations with the same inputs are reused
    std::optional<double> cov; ///< end to end: the CoV; with --from it must match
    bool quiet = false;
    int threads = 0;
    std::string command;
};

struct SyntheticArgs {
    std::string config, out, truth_out;
    std::vector<std::string> effects;  ///< NAME=VALUE
    int specimens = 5;
    std::uint64_t first_seed = 100001;
    double noise = 0.01;
    std::uint64_t noise_seed = 1;
    std::optional<double> cov;
    double bending_travel = 0.006, compression_deflection = 0.4;
    bool specimen_curves = false;  ///< one curve file per specimen instead of their mean (SyntheticSpec)
    bool quiet = false;
    int threads = 0;
    std::string command;
};

struct MeasurementsArgs {
    std::string in;     ///< measured set folder (holds set.json)
    bool json = false;  ///< the summary as JSON instead of text
    bool quiet = false; ///< no output but errors (only the check)
};

int cmd_calibrate(const CalibrateArgs& a);
int cmd_measurements(const MeasurementsArgs& a);
/// A correlation length for people (cmd_measurements.cpp): "1.57 mm" for unit "m", "5.92 % of D" for "1".
std::string length_text(double length, const std::string& unit);
int cmd_diagnose(const DiagnoseArgs& a);
int cmd_make_synthetic(const SyntheticArgs& a);
int cmd_ensemble(const EnsembleArgs& a);
int cmd_study(const CalibrateArgs& a);
int cmd_convergence(const CalibrateArgs& a);

}  // namespace stalk::app
