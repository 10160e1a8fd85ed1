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

TEST_CASE("calibration fits synthetic measurements from a distant start and recovers the strength the tests pin",
          "[calibration][slow]") {
    // Data: the model at the truth (recorded here) with the calibration's own seeds (1, 2): the truth
    // is an exact zero of J, so any misfit is the optimiser's or the pipeline's. (With other data seeds
    // the seed noise lets S_T and S_S trade off along a valley: J = 0.13 at (65, 64, 45) MPa against
    // J(truth) ~ 0.3; see the README, "What does not work yet".)
    const MeasuredSet meas = synthetic_measurements(small_lab(), kTruth, kCov, {1, 2});
    // the start lies outside the accepted band in every strength: +40 %, -35 %, +40 %
    const std::vector<double> start{112e6, 32.5e6, 42e6};
    const LabSetup lab = lab_started_at(start);
    CalibrationOptions o = small_options();
    o.optimiser.local_evaluations = 50;
    const CalibrationResult r = calibrate(lab, meas, o, nullptr);
    INFO("best S_C " << r.best.params[0] / 1e6 << " S_T " << r.best.params[1] / 1e6 << " S_S " << r.best.params[2] / 1e6
                     << " MPa, J = " << r.best.objective << " after " << r.evaluations << " evaluations");
    // The fit: a wrong sign, unit or seed handling anywhere in the pipeline leaves J above 1 (a 20 %
    // change of S_T alone raises it to >= 1 on this lab); J(start) is 1.9.
    CHECK(r.best.objective < 0.1);
    CHECK(r.best.objective < r.history.front().objective / 10);  // and the optimiser made real progress
    CHECK(r.evaluations == static_cast<int>(r.history.size()));
    CHECK(r.nlopt_message.size() > 0);
    // The strengths. The data pin S_T in both directions and S_S from below only: J at the truth with
    // one strength changed (the same seeds) is checked below: S_T -30 % and S_S -30 % give J > 0.5
    // (measured 11.0 and 7.2), while S_S +40 % stays near the valley floor (J < 0.1, measured 0.064):
    // stronger shear bonds that never break first leave the curves as they are. S_C trades off
    // against S_T (this run stops at S_C +104 %, S_T -18 %, S_S +129 % with J = 0.029; from a start
    // of +30 %, -20 %, +20 % the run stopped at +10 %, -9 %, +20 %), so only S_T is asserted two-sided
    // (band 25 %: the -18 % measured plus margin; the start is outside it) and S_S one-sided.
    CHECK(std::abs(start[1] / kTruth[1] - 1.0) > 0.3);  // the band is not met by the start
    CHECK(std::abs(r.best.params[1] / kTruth[1] - 1.0) < 0.25);
    CHECK(r.best.params[2] > 0.75 * kTruth[2]);
    LabSetup aligned = small_lab();
    align_protocols(aligned, meas);
    const MeasuredSet window = fit_window(meas, o.objective);
    const auto j_at = [&](const std::vector<double>& p) {
        return score(run_model(aligned, material_at(aligned, p, kCov), o.objective.seeds, true, true, true), window,
                     o.objective).objective;
    };
    const double j_truth = j_at(kTruth);
    const double j_t_down = j_at({kTruth[0], 0.7 * kTruth[1], kTruth[2]});
    const double j_s_down = j_at({kTruth[0], kTruth[1], 0.7 * kTruth[2]});
    const double j_s_up = j_at({kTruth[0], kTruth[1], 1.4 * kTruth[2]});
    INFO("J(truth) " << j_truth << ", S_T -30 %: " << j_t_down << ", S_S -30 %: " << j_s_down << ", S_S +40 %: " << j_s_up);
    CHECK(j_truth < 1e-12);  // the data are the model at the truth on the same seeds: J is round-off
    CHECK(j_t_down > 0.5);
    CHECK(j_s_down > 0.5);
    CHECK(j_s_up < 0.1);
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
    // the whole history, not only the best point (which may be among the replayed three): every
    // evaluation after the resume is the one the uninterrupted run made, bitwise
    REQUIRE(resumed.history.size() == full.history.size());
    for (std::size_t k = 0; k < full.history.size(); ++k) {
        INFO("evaluation " << k);
        CHECK(resumed.history[k].params == full.history[k].params);
        CHECK(resumed.history[k].objective == full.history[k].objective);
    }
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
