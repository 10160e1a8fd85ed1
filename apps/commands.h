// Calibration commands of the stalk program (calibrate, study, convergence).
#pragma once

#include <atomic>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace stalk::app {

/// Set by SIGINT/SIGTERM: calibrations stop before their next evaluation (lock-free, signal-safe).
extern std::atomic<bool> g_stop_requested;

struct CalibrateArgs {
    std::string config;        ///< "" = defaults
    std::string out;           ///< results folder
    std::string measurements;  ///< "" = the config's measured set
    bool resume = false;       ///< continue from out/history*.jsonl without repeating an evaluation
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

int cmd_calibrate(const CalibrateArgs& a);
int cmd_ensemble(const EnsembleArgs& a);
int cmd_study(const CalibrateArgs& a);
int cmd_convergence(const CalibrateArgs& a);

}  // namespace stalk::app
