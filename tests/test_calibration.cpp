// Calibration: recovery of known strengths from synthetic measurements, resume after an
// interruption, and refusal of bad options.
#include "tests/calib_fixtures.h"

#include <catch2/catch.hpp>

#include "tests/temp_dir.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>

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

TEST_CASE("calibration fits the bonds' softening together with the strengths", "[calibration][slow]") {
    // Data: the model at the truth with softening s = 3 (fracture energy 4x the brittle bond's) on the
    // calibration's own seeds, so the truth is an exact zero of J; longer strokes than the strength
    // test's (12 mm, 60 %), so that the curves go past their peaks where softening acts. The
    // calibration starts at the true strengths and s = 1.5 and fits all four (log scale).
    constexpr double kSoftening = 3.0, kStart = 1.5;
    LabSetup truth_lab = small_lab();
    truth_lab.material.bond.softening = kSoftening;
    const MeasuredSet meas = synthetic_measurements(truth_lab, kTruth, kCov, {1, 2}, 0.012, 0.6);
    LabSetup lab = lab_started_at(kTruth);
    lab.material.bond.softening = kStart;
    CalibrationOptions o = small_options();
    o.space.fit_softening = true;
    o.optimiser.local_evaluations = 40;
    REQUIRE(o.space.size() == 4);
    REQUIRE(o.space.softening_index() == 3);
    REQUIRE(o.space.names().back() == "softening");
    const CalibrationResult r = calibrate(lab, meas, o, nullptr);
    REQUIRE(r.best.params.size() == 4);
    INFO("best S_C " << r.best.params[0] / 1e6 << " S_T " << r.best.params[1] / 1e6 << " S_S " << r.best.params[2] / 1e6
                     << " MPa, softening " << r.best.params[3] << ", J = " << r.best.objective << " (start "
                     << r.history.front().objective << ") after " << r.evaluations << " evaluations");
    CHECK(r.history.front().params[3] == Approx(kStart).epsilon(1e-12));  // started where the lab said
    CHECK(r.best_material.bond.softening == r.best.params[3]);             // the fitted s is the material's
    // s is a dimension the optimiser moves: its values over the history span more than a factor 1.5
    // (SBPLX's first step is a tenth of the log range, ln(300) / 10: a factor 1.77)
    double s_lo = INFINITY, s_hi = 0;
    for (const Evaluation& e : r.history) s_lo = std::min(s_lo, e.params[3]), s_hi = std::max(s_hi, e.params[3]);
    CHECK(s_hi / s_lo > 1.5);
    // the layout: J at the truth through the four parameters is round-off, and s is a real lever of J
    // at the true strengths (s / 2 and 2 s: J 3.5 and 6.3 measured)
    LabSetup aligned = small_lab();
    align_protocols(aligned, meas);
    const MeasuredSet window = fit_window(meas, o.objective);
    const auto j_at = [&](double s) {
        std::vector<double> p = kTruth;
        p.push_back(s);
        return score(run_model(aligned, material_at(aligned, p, kCov, o.space), o.objective.seeds, true, true, true), window,
                     o.objective).objective;
    };
    const double j_truth = j_at(kSoftening), j_half = j_at(0.5 * kSoftening), j_double = j_at(2 * kSoftening);
    INFO("J(truth) " << j_truth << ", s / 2: " << j_half << ", 2 s: " << j_double);
    CHECK(j_truth < 1e-12);
    CHECK(j_half > 1.0);
    CHECK(j_double > 1.0);
    // The fit: J from 3.5 at the start to below 0.1 (measured 0.058). What it does not pin is s apart
    // from S_T: a stronger, more brittle bond fits these curves almost as well (from this start:
    // S_T 79 MPa, s 1.47, J 0.058; from s = 0.5: S_T 97 MPa, s 0.58, J 0.067; truth 50 MPa, 3), so s
    // itself is not asserted (see the README, "Identifiability").
    CHECK(r.best.objective < 0.1);
    CHECK(r.best.objective < r.history.front().objective / 10);
}

TEST_CASE("a configured start outside the bounds is clamped and reported", "[calibration]") {
    // S_C configured at 500 MPa, above strength_max 200 MPa; S_T and S_S inside: one evaluation, at the bound
    const MeasuredSet meas = synthetic_measurements(small_lab(), kTruth, kCov, {7});
    const LabSetup lab = lab_started_at({500e6, 40e6, 40e6});
    CalibrationOptions o = small_options();
    o.optimiser.local_evaluations = 1;
    const CalibrationResult r = calibrate(lab, meas, o, nullptr);
    CHECK(r.start_clamped == std::vector<std::string>{"S_C"});
    REQUIRE(r.start.size() == 3);
    CHECK(r.start[0] == Approx(200e6).epsilon(1e-12));
    CHECK(r.start[1] == Approx(40e6).epsilon(1e-12));
    REQUIRE(!r.history.empty());
    CHECK(r.history.front().params[0] == Approx(200e6).epsilon(1e-12));  // the first evaluation is the start
    // a brittle start with the softening fitted begins at softening_min without being reported as clamped
    o.space.fit_softening = true;
    LabSetup brittle = lab_started_at({60e6, 40e6, 40e6});
    brittle.material.bond.softening = 0;
    const CalibrationResult b = calibrate(brittle, meas, o, nullptr);
    CHECK(b.start_clamped.empty());
    REQUIRE(b.start.size() == 4);
    CHECK(b.start[3] == Approx(o.space.softening_min).epsilon(1e-12));
}

TEST_CASE("the history replays only evaluations made with the same inputs", "[calibration]") {
    // fingerprint: FNV-1a 64 of the compact dump; the key order an object was built in does not matter
    const nlohmann::json a = {{"x", 1}, {"y", {1.5, 2.0}}};
    nlohmann::json b;
    b["y"] = {1.5, 2.0};
    b["x"] = 1;
    CHECK(fingerprint(a) == fingerprint(b));
    CHECK(fingerprint(a).size() == 16);
    b["x"] = 2;
    CHECK(fingerprint(a) != fingerprint(b));
    // references from an independent FNV-1a 64 (Python) that reproduces the published test vectors
    // ("" cbf29ce484222325, "a" af63dc4c8601ec8c, "foobar" 85944171f73967e8)
    CHECK(fingerprint(nlohmann::json::object()) == "08f44b07b5901a25");  // "{}"
    CHECK(fingerprint(a) == "94c9ab19d1aa879b");                         // {"x":1,"y":[1.5,2.0]}

    const testing::TempDir tmp("history_inputs");
    const std::filesystem::path file = tmp.path / "history.jsonl";
    Evaluation e;
    e.theta = {std::log(60e6), std::log(40e6), std::log(20e6)};
    e.params = {60e6, 40e6, 20e6};
    e.objective = 1.25;
    {
        EvaluationLog log(file, false, "inputs-A");
        log.append(e);
    }
    {
        const EvaluationLog same(file, true, "inputs-A");
        CHECK(same.cached() == 1);
        CHECK(same.stale() == 0);
        CHECK(same.unverified() == 0);
        REQUIRE(same.lookup(e.theta));
        CHECK(same.lookup(e.theta)->objective == 1.25);
    }
    {
        const EvaluationLog other(file, true, "inputs-B");  // another configuration, data or CoV
        CHECK(other.cached() == 0);
        CHECK(other.stale() == 1);
        CHECK_FALSE(other.lookup(e.theta));
    }
    {
        const EvaluationLog unchecked(file, true);  // the caller checks nothing: every line replays
        CHECK(unchecked.cached() == 1);
        CHECK(unchecked.stale() == 0);
    }
    {
        EvaluationLog old(file, false);  // a line without a fingerprint, as before session 20
        old.append(e);
    }
    const EvaluationLog from_old(file, true, "inputs-A");
    CHECK(from_old.cached() == 1);
    CHECK(from_old.unverified() == 1);
    CHECK(from_old.stale() == 0);
}

TEST_CASE("a history whose last line a crash cut is ended before the next line is appended", "[calibration]") {
    const testing::TempDir tmp("history_cut");
    const std::filesystem::path file = tmp.path / "history.jsonl";
    Evaluation e1, e2;
    e1.theta = {std::log(60e6), std::log(40e6), std::log(20e6)};
    e1.params = {60e6, 40e6, 20e6};
    e1.objective = 1.25;
    e2 = e1;
    e2.theta[0] = std::log(61e6);
    e2.params[0] = 61e6;
    e2.objective = 2.5;
    {
        EvaluationLog log(file, false, "inputs-A");
        log.append(e1);
    }
    {
        std::ofstream cut(file, std::ios::app);
        cut << "{\"bending\":{\"area_rel\":0.1";  // the start of a line, as a crash leaves it
    }
    {
        EvaluationLog log(file, true, "inputs-A");  // resume: the cut line is skipped and ended
        CHECK(log.cached() == 1);
        log.append(e2);
    }
    const EvaluationLog back(file, true, "inputs-A");
    CHECK(back.cached() == 2);  // without the newline e2 would be glued to the cut line and lost
    REQUIRE(back.lookup(e2.theta));
    CHECK(back.lookup(e2.theta)->objective == 2.5);
    std::ifstream in(file);
    std::string line;
    int lines = 0;
    while (std::getline(in, line)) ++lines;
    CHECK(lines == 3);  // e1, the cut line, e2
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
    o = small_options();
    o.space.fit_softening = true;
    o.space.softening_min = 0;  // a log scale: 0 is not on it
    CHECK_THROWS_WITH(calibrate(small_lab(), meas, o, nullptr), Catch::Contains("calibration.softening_min"));
    o.space.softening_min = 2;
    o.space.softening_max = 1;
    CHECK_THROWS_WITH(calibrate(small_lab(), meas, o, nullptr), Catch::Contains("calibration.softening_max"));
}

TEST_CASE("the calibrated parameters by name: layout, results.json object and back", "[calibration]") {
    ParameterSpace s;
    CHECK(s.names() == std::vector<std::string>{"S_C_Pa", "S_T_Pa", "S_S_Pa"});
    s.fit_softening = true;
    CHECK(s.softening_index() == 3);
    s.fit_modulus = true;
    CHECK(s.modulus_index() == 3);
    CHECK(s.softening_index() == 4);
    REQUIRE(s.size() == 5);
    CHECK(s.lower()[4] == Approx(std::log(0.1)).epsilon(1e-15));
    CHECK(s.upper()[3] == Approx(std::log(20e9)).epsilon(1e-15));
    const std::vector<double> p{1e7, 2e7, 3e7, 5e8, 4.0};
    const nlohmann::json j = parameters_json(s, p);
    CHECK(j.at("E_Pa") == 5e8);
    CHECK(j.at("softening") == 4.0);
    const ParameterSpace back = parameter_layout(j, "r.json: /best/parameters");
    CHECK(back.fit_modulus);
    CHECK(back.fit_softening);
    CHECK(parameters_from_json(j, back, "r.json: /best/parameters") == p);
    // the material: E on bonds and particles, s on the bonds
    LabSetup lab = small_lab();
    lab.material.bond.softening = 2.5;  // configured, not fitted: kept by the three-strength layout below
    const MaterialSpec m = material_at(lab, p, 0.3, s);
    CHECK(m.bond.youngs_modulus == 5e8);
    CHECK(m.particle.youngs_modulus == 5e8);
    CHECK(m.bond.softening == 4.0);
    CHECK(m.strength.mean_shear == 3e7);
    CHECK(m.strength.cov_tensile == 0.3);
    CHECK(material_at(lab, {1e7, 2e7, 3e7}, 0.3).bond.softening == 2.5);  // not fitted: as configured
    CHECK(material_at(lab, {1e7, 2e7, 3e7, 5e8}, 0.3).bond.softening == 2.5);
    CHECK(material_at(lab, {1e7, 2e7, 3e7, 5e8}, 0.3).bond.youngs_modulus == 5e8);
    CHECK_THROWS_WITH(material_at(lab, p, 0.3), Catch::Contains("S_C, S_T, S_S [, E] expected (got 5 values"));
    CHECK_THROWS_WITH(material_at(lab, {1e7, 2e7, 3e7}, 0.3, s), Catch::Contains("3 parameters for a space of 5"));
    // a results file and a configuration that disagree, an unknown key, a bad value: refused by name
    ParameterSpace three;
    CHECK_THROWS_WITH(parameters_from_json(j, three, "r.json: /best/parameters"),
                      Catch::Contains("r.json: /best/parameters") && Catch::Contains("holds 5 parameters but the configuration fits 3"));
    CHECK_THROWS_WITH(parameters_from_json(parameters_json(three, {1e7, 2e7, 3e7}), s, "r.json: /best/parameters"),
                      Catch::Contains("r.json: /best/parameters/E_Pa: missing"));
    nlohmann::json odd = j;
    odd["G_Pa"] = 1e8;
    CHECK_THROWS_WITH(parameter_layout(odd, "r.json: /best/parameters"), Catch::Contains("r.json: /best/parameters/G_Pa: not a calibrated parameter"));
    odd = j;
    odd["softening"] = -1;
    CHECK_THROWS_WITH(parameters_from_json(odd, s, "r.json: /best/parameters"), Catch::Contains("/best/parameters/softening: must be a number > 0"));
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
