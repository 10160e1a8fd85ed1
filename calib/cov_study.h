// The CoV study of the seed paper, automated: recalibrate the mean strengths for every CoV and
// compare the fits test by test (the table the paper's section 6 builds by eye).
#pragma once

#include "calib/calibration.h"

#include <filesystem>
#include <functional>
#include <string>
#include <vector>

namespace stalk {

struct StudyRow {
    double cov = 0;
    CalibrationResult calibration;
    bool cutting_within_sd = false;  ///< |W_sim - W_meas| <= sd_meas
};

struct StudyResult {
    std::vector<StudyRow> rows;
    double best_cov_bending = 0, best_cov_compression = 0, best_cov_cutting = 0, best_cov_overall = 0;
    double wall_seconds = 0;
    ParameterSpace space;  ///< what the calibrations fitted (the table shows E and the softening when fitted)
};

/// Calibrate at each CoV (in order). `history_dir` (may be empty) holds one history file per CoV for --resume.
/// `per_cov` is called after each CoV with its row (for writing partial results).
StudyResult run_cov_study(const LabSetup& lab, const MeasuredSet& meas, const std::vector<double>& covs,
                          const CalibrationOptions& base, const std::filesystem::path& history_dir, bool resume,
                          const std::function<void(const StudyRow&)>& per_cov = {});

/// Pick the best CoV per test (smallest error) and overall (smallest objective).
void rank_study(StudyResult& s);

/// The comparison table as Markdown.
std::string study_markdown(const StudyResult& s, const MeasuredSet& meas);

}  // namespace stalk
