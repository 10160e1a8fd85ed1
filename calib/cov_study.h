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


/// Pick the best CoV per test (smallest error) and overall (smallest objective).
void rank_study(StudyResult& s);

/// The comparison table as Markdown.
std::string study_markdown(const StudyResult& s, const MeasuredSet& meas);

}  // namespace stalk
