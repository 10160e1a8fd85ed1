#include "calib/cov_study.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <sstream>

namespace stalk {

void rank_study(StudyResult& s) {
    auto best = [&s](auto error_of) {
        double cov = 0, e = INFINITY;
        for (const StudyRow& r : s.rows)
            if (error_of(r) < e) e = error_of(r), cov = r.cov;
        return cov;
    };
    s.best_cov_bending = best([](const StudyRow& r) { return r.calibration.best.bending.enabled ? r.calibration.best.bending.error : INFINITY; });
    s.best_cov_compression = best([](const StudyRow& r) { return r.calibration.best.compression.enabled ? r.calibration.best.compression.error : INFINITY; });
    s.best_cov_cutting = best([](const StudyRow& r) { return r.calibration.best.cutting.enabled ? r.calibration.best.cutting.error : INFINITY; });
    s.best_cov_overall = best([](const StudyRow& r) { return r.calibration.best.objective; });
}

std::string study_markdown(const StudyResult& s, const MeasuredSet& meas) {
    std::ostringstream os;
    os.precision(3);
    os << "# CoV study: recalibrated mean strengths per coefficient of variation\n\n";
    os << "Measured set: " << meas.name << ". Errors: NRMSE of the seed-mean curve on the measured grid (bending, "
          "compression); |W_sim - W_meas| / sd_meas (cutting). Drops: sudden falls > 5 % of the peak between grid points; "
          "TV: total variation relative to the measured curve.\n\n";
    const int ke = s.space.modulus_index(), ks = s.space.softening_index();  // fitted as well: their columns
    os << "| CoV | S_C [MPa] | S_T [MPa] | S_S [MPa] | " << (ke >= 0 ? "E [MPa] | " : "") << (ks >= 0 ? "softening | " : "")
       << "J | bending NRMSE | peak err | drops | TV ratio | "
          "compression NRMSE | drops | TV ratio | cutting W [J] | cutting z | within ±sd | evals | NLopt |\n";
    os << "|---|---|---|---|" << (ke >= 0 ? "---|" : "") << (ks >= 0 ? "---|" : "") << "---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    for (const StudyRow& r : s.rows) {
        const Evaluation& b = r.calibration.best;
        os << "| " << r.cov << " | " << b.params[0] / 1e6 << " | " << b.params[1] / 1e6 << " | " << b.params[2] / 1e6 << " | ";
        if (ke >= 0) os << b.params.at(static_cast<std::size_t>(ke)) / 1e6 << " | ";
        if (ks >= 0) os << b.params.at(static_cast<std::size_t>(ks)) << " | ";
        os << b.objective << " | ";
        if (b.bending.enabled)
            os << b.bending.curve.nrmse << " | " << b.bending.curve.peak << " | " << b.bending.curve.drops << " | "
               << b.bending.curve.tv_ratio << " | ";
        else
            os << "– | – | – | – | ";
        if (b.compression.enabled)
            os << b.compression.curve.nrmse << " | " << b.compression.curve.drops << " | " << b.compression.curve.tv_ratio << " | ";
        else
            os << "– | – | – | ";
        if (b.cutting.enabled)
            os << b.cutting.work_mean << " ± " << b.cutting.work_sd << " | " << b.cutting.error << " | "
               << (r.cutting_within_sd ? "yes" : "no") << " | ";
        else
            os << "– | – | – | ";
        os << r.calibration.evaluations + r.calibration.replayed << " | " << r.calibration.nlopt_message << " |\n";
    }
    os << "\nBest CoV: bending " << s.best_cov_bending << ", compression " << s.best_cov_compression << ", cutting "
       << s.best_cov_cutting << ", overall (smallest J) " << s.best_cov_overall << ".\n";
    return os.str();
}

}  // namespace stalk
