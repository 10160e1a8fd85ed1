// Calibration: recovery of known strengths from synthetic measurements, resume after an
// interruption, and refusal of bad options.
#include "tests/calib_fixtures.h"

#include <catch2/catch.hpp>

#include "tests/temp_dir.h"

#include <cmath>
#include <filesystem>

using namespace stalk;
using namespace stalk::testing;

namespace {
const std::vector<double> kTruth{80e6, 50e6, 30e6};  // S_C, S_T, S_S [Pa]
constexpr double kCov = 0.4;

CalibrationOptions small_options() {
    CalibrationOptions o;
    o.cov = kCov;
    o.objective.seeds = {1, 2};
    o.space.strength_min = 20e6;   // a box of a factor ~2.5-6 around the truth
    o.space.strength_max = 200e6;
    o.optimiser.global_algorithm = "";  // start from a point away from the truth, local stage only
    o.optimiser.local_algorithm = "LN_SBPLX";
    o.optimiser.local_evaluations = 60;
    o.optimiser.xtol_rel = 1e-3;
    return o;
}

LabSetup lab_started_at(const std::vector<double>& start) {
    LabSetup lab = small_lab();
    lab.material.strength.mean_compressive = start[0];
    lab.material.strength.mean_tensile = start[1];
    lab.material.strength.mean_shear = start[2];
    return lab;
}
}  // namespace

TEST_CASE("calibration recovers known strengths from synthetic measurements", "[calibration][slow]") {
    // Data: the model at the truth (recorded here) with the calibration's own seeds (1, 2): the truth
    // is an exact zero of J, so any error is the optimiser's or the pipeline's. (With other data seeds
    // the seed noise lets S_T and S_S trade off along a valley: J = 0.13 at (65, 64, 45) MPa against
    // J(truth) ~ 0.3, i.e. the three tests do not pin each strength to better than ~50 % at this
    // noise; see the README, "What does not work yet".)
    const MeasuredSet meas = synthetic_measurements(small_lab(), kTruth, kCov, {1, 2});
    const LabSetup lab = lab_started_at({104e6, 40e6, 36e6});  // a different start: +30 %, -20 %, +20 %
    CalibrationOptions o = small_options();
    o.optimiser.local_evaluations = 50;
    const CalibrationResult r = calibrate(lab, meas, o, nullptr);
    INFO("best S_C " << r.best.params[0] / 1e6 << " S_T " << r.best.params[1] / 1e6 << " S_S " << r.best.params[2] / 1e6
                     << " MPa, J = " << r.best.objective << " after " << r.evaluations << " evaluations");
    // Tolerance: a 20 % change of a single strength raises J to >= 1 on this lab, but combined changes
    // trade off along a shallow valley: the local stage stops at J = 0.063 with S_C +10 %, S_T -9 %,
    // S_S +20 % (measured), i.e. curves within NRMSE ~0.1 and the cutting work within 0.25 sd. The
    // assertion is the extent of that valley (J < 0.1, every strength within 25 %); a wrong sign,
    // unit or seed handling anywhere in the pipeline puts J above 1 and the strengths far outside.
    for (int k = 0; k < 3; ++k) CHECK(std::abs(r.best.params[k] / kTruth[k] - 1.0) < 0.25);
    CHECK(r.best.objective < 0.1);
    CHECK(r.best.objective < r.history.front().objective / 10);  // and the optimiser made real progress
    CHECK(r.evaluations == static_cast<int>(r.history.size()));
    CHECK(r.nlopt_message.size() > 0);
}

TEST_CASE("an interrupted calibration resumes to the same result", "[calibration][slow]") {
    const MeasuredSet meas = synthetic_measurements(small_lab(), kTruth, kCov, {7, 8});
    const LabSetup lab = lab_started_at({110e6, 40e6, 40e6});
    CalibrationOptions o = small_options();
    o.optimiser.local_evaluations = 8;
    const testing::TempDir tmp("resume");
    const std::filesystem::path& dir = tmp.path;

    const CalibrationResult full = calibrate(lab, meas, o, nullptr);

    std::atomic<bool> stop{false};
    CalibrationOptions oi = o;
    oi.stop = &stop;
    oi.progress = [&stop](const Evaluation&, const Evaluation&, int count) {
        if (count == 3) stop = true;  // Ctrl-C after the 3rd evaluation
    };
    EvaluationLog log1(dir / "history.jsonl", false);
    const CalibrationResult cut = calibrate(lab, meas, oi, &log1);
    CHECK(cut.interrupted);
    CHECK(cut.history.size() == 3);

    EvaluationLog log2(dir / "history.jsonl", true);
    CHECK(log2.cached() == 3);
    const CalibrationResult resumed = calibrate(lab, meas, o, &log2);
    CHECK(resumed.replayed == 3);                                   // nothing run twice
    CHECK(resumed.evaluations + resumed.replayed == full.evaluations);
    CHECK(resumed.best.params == full.best.params);                 // bitwise: same inputs, same seeds
    CHECK(resumed.best.objective == full.best.objective);
}

TEST_CASE("calibration options are validated", "[calibration]") {
    const MeasuredSet meas = synthetic_measurements(small_lab(), kTruth, 0.0, {1}, 0.002, 0.1);
    CalibrationOptions o = small_options();
    o.cov = 1.2;
    CHECK_THROWS_WITH(calibrate(small_lab(), meas, o, nullptr), Catch::Contains("calibration.cov") && Catch::Contains("[0, 1]"));
    o = small_options();
    o.optimiser.local_algorithm = "LN_NOPE";
    CHECK_THROWS_WITH(calibrate(small_lab(), meas, o, nullptr), Catch::Contains("calibration.local_algorithm") && Catch::Contains("LN_NOPE"));
    o = small_options();
    o.objective.seeds.clear();
    CHECK_THROWS_WITH(calibrate(small_lab(), meas, o, nullptr), Catch::Contains("calibration.seeds"));
    o = small_options();
    o.space.strength_max = 1e6;
    CHECK_THROWS_WITH(calibrate(small_lab(), meas, o, nullptr), Catch::Contains("calibration.strength_max_Pa"));
}

TEST_CASE("the compression fit window keeps the rows up to the limit on both branches", "[calibration]") {
    MeasuredSet meas;
    meas.specimen.diameter_m = 0.02;
    MeasuredCurve c;
    c.test = "compression";
    c.x_unit = "1";
    c.x = {0.1, 0.5, 0.65, 0.7, 0.75, 0.7, 0.6, 0.3};
    c.y = {1, 2, 3, 4, 5, 6, 7, 8};
    c.y_sd = {.1, .2, .3, .4, .5, .6, .7, .8};
    c.branch = {0, 0, 0, 0, 0, 1, 1, 1};
    meas.compression = c;
    ObjectiveOptions o;  // default limit 0.65
    const MeasuredSet w = fit_window(meas, o);
    // 0.65 itself is kept (the rule is "above the limit is left out"); 0.7, 0.75 and the unloading 0.7 go
    CHECK(w.compression->x == std::vector<double>{0.1, 0.5, 0.65, 0.6, 0.3});
    CHECK(w.compression->y == std::vector<double>{1, 2, 3, 7, 8});
    CHECK(w.compression->y_sd == std::vector<double>{.1, .2, .3, .7, .8});
    CHECK(w.compression->branch == std::vector<int>{0, 0, 0, 1, 1});
    // the same curve in metres (deflection x D) gives the same rows
    MeasuredSet m2 = meas;
    for (double& x : m2.compression->x) x *= 0.02;
    m2.compression->x_unit = "m";
    CHECK(fit_window(m2, o).compression->y == w.compression->y);
    // 1 keeps everything; a limit below every row is refused with the field and the rule
    o.compression_max_deflection = 1.0;
    CHECK(fit_window(meas, o).compression->x.size() == 8);
    o.compression_max_deflection = 0.05;
    CHECK_THROWS_WITH(fit_window(meas, o), Catch::Contains("calibration.compression_max_deflection") &&
                                              Catch::Contains("at least 2 rows"));
    o.compression_max_deflection = 0.0;
    CHECK_THROWS_WITH(validate(o), Catch::Contains("calibration.compression_max_deflection") && Catch::Contains("(0, 1]"));
}
