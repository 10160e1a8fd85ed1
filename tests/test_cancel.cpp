// Cancellation (Ctrl-C, SIGTERM): a test polls RunOptions::cancel where it reports progress and throws
// stalk::Cancelled; the parallel batches, the diagnosis and the calibration pass it on instead of
// taking it for a failed simulation; a calibration cancelled inside an evaluation keeps the finished
// ones and resumes to the result of an uninterrupted run.
#include "calib/diagnose.h"
#include "tests/calib_fixtures.h"
#include "tests/temp_dir.h"

#include <catch2/catch.hpp>
#include <omp.h>

#include <atomic>
#include <stdexcept>

using namespace stalk;
using namespace stalk::testing;

namespace {
const std::vector<double> kStrengths{60e6, 40e6, 20e6};  // S_C, S_T, S_S [Pa]
constexpr double kCov = 0.4;
}  // namespace

TEST_CASE("a cancelled test stops at its next poll with Cancelled", "[cancel]") {
    LabSetup lab = small_lab();
    const MaterialSpec mat = material_at(lab, kStrengths, kCov);
    std::atomic<bool> flag{false};
    for (const char* test : {"bending", "compression", "cutting"}) {
        INFO(test);
        flag = false;
        int calls = 0;
        RunOptions opt = lab.run;
        opt.cancel = &flag;
        // progress is reported every 1 % of the estimated steps, right after the poll: the flag set in
        // the 5th report stops the run at the 6th poll, before a 6th report (the cut ends early, after
        // about 16 reports of its estimate over the longest swing)
        opt.progress = [&](double, const std::string&) {
            if (++calls == 5) flag = true;
        };
        const std::string t = test;
        auto run = [&] {
            if (t == "bending") return run_bending(lab.specimen, mat, lab.bending, 1, opt);
            if (t == "compression") return run_compression(lab.specimen, mat, lab.compression, 1, opt);
            return run_cutting(lab.specimen, mat, lab.cutting, 1, opt);
        };
        CHECK_THROWS_AS(run(), Cancelled);
        CHECK(calls == 5);
        // a run that would start after the cancel (queued in a batch) does not start: no report at all
        calls = 0;
        CHECK_THROWS_AS(run(), Cancelled);
        CHECK(calls == 0);
        // without the flag the same run completes (the poll changes nothing else)
        flag = false;
        calls = 0;
        opt.progress = [&](double, const std::string&) { ++calls; };
        const TestRun done = run();
        CHECK(calls >= 6);
        CHECK(!done.curve.empty());
    }
}

TEST_CASE("Cancelled passes through the parallel batches and the diagnosis", "[cancel]") {
    omp_set_num_threads(2);
    LabSetup lab = small_lab();
    const MeasuredSet meas = synthetic_measurements(lab, kStrengths, kCov, {5});
    std::atomic<bool> flag{true};  // set before: every simulation stops at its first poll
    lab.run.cancel = &flag;
    const MaterialSpec mat = material_at(lab, kStrengths, kCov);
    // the calibration's batch (it turns a blow-up into a failure text, anything else is rethrown)
    CHECK_THROWS_AS(run_model(lab, mat, {1, 2, 3}, true, true, true), Cancelled);
    // the diagnosis's batch, and the diagnosis itself, which takes a std::exception from a trial
    // point for a failed point: Cancelled is not one
    const OutputRows rows = output_rows(meas);
    const DiagnosisModel model = lab_model(lab, meas, rows, kCov, CalibrationOptions{}.space);
    std::vector<double> theta;
    for (double s : kStrengths) theta.push_back(std::log(s));
    CHECK_THROWS_AS(model.run({ModelPoint{theta, {}}}, {1, 2}), Cancelled);
    DiagnoseOptions d;
    d.noise_members = 3;
    CHECK_THROWS_AS(diagnose(model, rows, theta, d), Cancelled);
    omp_set_num_threads(1);
}

TEST_CASE("task errors: a cancellation first, else the lowest task's exception", "[cancel]") {
    std::vector<std::exception_ptr> e(6);
    CHECK_NOTHROW(rethrow_task_errors(e));
    e[4] = std::make_exception_ptr(std::logic_error("four"));
    e[2] = std::make_exception_ptr(std::runtime_error("two"));
    CHECK_THROWS_WITH(rethrow_task_errors(e), "two");
    e[5] = std::make_exception_ptr(Cancelled{});
    CHECK_THROWS_AS(rethrow_task_errors(e), Cancelled);
}

TEST_CASE("a calibration cancelled inside an evaluation keeps the finished ones and resumes", "[cancel][calibration]") {
    const LabSetup base = small_lab();
    const MeasuredSet meas = synthetic_measurements(base, {80e6, 50e6, 30e6}, kCov, {7});
    LabSetup lab = base;
    lab.material.strength.mean_compressive = 110e6;
    lab.material.strength.mean_tensile = 40e6;
    lab.material.strength.mean_shear = 40e6;
    CalibrationOptions o;
    o.cov = kCov;
    o.objective.seeds = {1};
    o.space.strength_min = 20e6;
    o.space.strength_max = 200e6;
    o.optimiser.global_algorithm = "";
    o.optimiser.local_algorithm = "LN_SBPLX";
    o.optimiser.local_evaluations = 4;
    const CalibrationResult full = calibrate(lab, meas, o, nullptr);
    REQUIRE(full.evaluations == 4);

    const testing::TempDir tmp("cancel");
    std::atomic<bool> flag{false};
    LabSetup lc = lab;
    lc.run.cancel = &flag;
    CalibrationOptions oc = o;
    oc.progress = [&flag](const Evaluation&, const Evaluation&, int count) {
        if (count == 2) flag = true;  // the signal arrives after the 2nd evaluation, during the 3rd
    };
    EvaluationLog log1(tmp.path / "history.jsonl", false);
    const CalibrationResult cut = calibrate(lc, meas, oc, &log1);
    CHECK(cut.interrupted);
    CHECK(cut.history.size() == 2);  // the 3rd, cancelled in its simulations, is neither kept nor logged

    // cancelled inside the first evaluation there is no best point: Cancelled, and nothing logged
    flag = true;
    EvaluationLog log0(tmp.path / "first.jsonl", false);
    CHECK_THROWS_AS(calibrate(lc, meas, o, &log0), Cancelled);
    CHECK(log0.cached() == 0);
    flag = false;

    EvaluationLog log2(tmp.path / "history.jsonl", true);
    CHECK(log2.cached() == 2);
    const CalibrationResult resumed = calibrate(lab, meas, o, &log2);
    CHECK(resumed.replayed == 2);
    REQUIRE(resumed.history.size() == full.history.size());
    for (std::size_t k = 0; k < full.history.size(); ++k) {
        INFO("evaluation " << k);
        CHECK(resumed.history[k].params == full.history[k].params);  // bitwise
        CHECK(resumed.history[k].objective == full.history[k].objective);
    }
}
