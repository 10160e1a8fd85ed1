// The diagnosis's model on the virtual laboratory (calib/diagnose_lab.cpp): rows x seeds from direct
// runs of the tests, and the cutting work of a seed as the mean over DiagnoseOptions::cutting_seeds
// specimens.
#include "calib/diagnose.h"
#include "tests/calib_fixtures.h"

#include <catch2/catch.hpp>
#include <omp.h>

#include <set>

using namespace stalk;
using namespace stalk::testing;

TEST_CASE("the model's cutting work of a seed is the mean over its cutting specimens", "[diagnose]") {
    omp_set_num_threads(2);
    const LabSetup lab = small_lab();
    const std::vector<double> strengths{60e6, 40e6, 20e6};
    const double cov = 0.4;
    MeasuredSet meas;  // the cutting work alone: one row
    meas.name = "cut only";
    meas.specimen.diameter_m = lab.specimen.diameter;
    meas.cutting_work = MeasuredScalar{"cutting", "cutting_work", "J", 1.0, 0.1, 6};
    const OutputRows rows = output_rows(meas);
    REQUIRE(rows.size() == 1);
    std::vector<double> theta;
    for (double s : strengths) theta.push_back(std::log(s));
    const std::vector<std::uint64_t> seeds{4, 9};
    const MaterialSpec mat = material_at(lab, strengths, cov);
    auto cut = [&](std::uint64_t seed) { return run_cutting(lab.specimen, mat, lab.cutting, seed, lab.run).cutting_work; };

    // the k-th specimen: the seed itself first, then distinct derived seeds
    CHECK(cutting_specimen_seed(4, 0) == 4);
    std::set<std::uint64_t> distinct;
    for (std::uint64_t s : seeds)
        for (int k = 0; k < 3; ++k) distinct.insert(cutting_specimen_seed(s, k));
    CHECK(distinct.size() == 6);

    const Eigen::MatrixXd one = lab_model(lab, meas, rows, cov, CalibrationOptions{}.space, 1).run({ModelPoint{theta, {}}}, seeds)[0];
    const Eigen::MatrixXd three = lab_model(lab, meas, rows, cov, CalibrationOptions{}.space, 3).run({ModelPoint{theta, {}}}, seeds)[0];
    for (std::size_t s = 0; s < seeds.size(); ++s) {
        INFO("seed " << seeds[s]);
        const Eigen::Index c = static_cast<Eigen::Index>(s);
        CHECK(one(0, c) == cut(seeds[s]));  // bitwise: one specimen per seed is today's model
        double mean = 0;  // the same sum in the same order
        for (int k = 0; k < 3; ++k) mean += cut(cutting_specimen_seed(seeds[s], k)) / 3;
        CHECK(three(0, c) == mean);
        CHECK(three(0, c) != one(0, c));  // brittle cuts of different specimens differ
    }
    CHECK_THROWS_AS(lab_model(lab, meas, rows, cov, CalibrationOptions{}.space, 0), std::invalid_argument);
    // the diagnosis states what the model ran: options that say otherwise are refused
    DiagnoseOptions o;
    o.cutting_seeds = 3;
    CHECK_THROWS_WITH(diagnose(lab_model(lab, meas, rows, cov, CalibrationOptions{}.space, 1), rows, theta, o),
                      Catch::Contains("runs 1 cutting specimens per seed but /diagnosis/cutting_seeds is 3"));
    omp_set_num_threads(1);
}
