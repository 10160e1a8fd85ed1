// The diagnosis's simulation cache (calib/run_cache.h): what it reads back is the same bits as what was
// put, only for the same inputs, test, seed, cutting specimen, theta and effects; a crash-cut line is
// skipped and ended; and the diagnosis model gives the same outputs from the cache as from simulations.
#include "calib/diagnose.h"
#include "calib/run_cache.h"
#include "tests/calib_fixtures.h"
#include "tests/temp_dir.h"

#include <catch2/catch.hpp>
#include <omp.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <random>

using namespace stalk;
using namespace stalk::testing;

namespace {

std::size_t lines_of(const std::filesystem::path& f) {
    std::ifstream in(f);
    std::size_t n = 0;
    for (std::string l; std::getline(in, l);) n += !l.empty();
    return n;
}

bool same_bits(const std::vector<double>& a, const std::vector<double>& b) {
    return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0;
}

}  // namespace

TEST_CASE("a cached simulation reads back to the same bits, for the same key only", "[run_cache]") {
    TempDir dir("run_cache");
    const auto file = dir.path / "runs.jsonl";
    // doubles of every kind: random bit patterns (finite ones), subnormals, -0, extremes, decimals
    std::mt19937_64 rng(20261225);
    std::vector<double> values{0.1, -0.0, 5e-324, 2.2250738585072014e-308, 1.7976931348623157e308, -123.456, 1.0 / 3.0};
    while (values.size() < 2000) {
        const std::uint64_t b = rng();
        double v;
        std::memcpy(&v, &b, sizeof v);
        if (std::isfinite(v)) values.push_back(v);
    }
    const std::vector<double> theta{std::log(60e6), std::log(40e6), std::log(20e6)};
    const std::vector<std::pair<std::string, double>> effects{{"compliance", 5e-6}, {"seating", 1e-4}};
    {
        RunCache c(file, "inputs-a");
        CHECK(c.cached() == 0);
        c.put(0, 7, 0, theta, effects, values);
        c.put(2, 7, 1, theta, {}, {0.375});
        c.put(2, 7, 1, theta, {}, {0.375});  // the same key again: not a second line
        c.put(1, 7, 0, theta, {}, {1.0, std::numeric_limits<double>::quiet_NaN()});  // not finite: not kept
        CHECK(c.cached() == 2);
        CHECK(c.written() == 2);
        CHECK(c.runs() == 4);  // every simulation recorded counts as run, kept or not
    }
    CHECK(lines_of(file) == 2);
    RunCache again(file, "inputs-a");
    REQUIRE(again.cached() == 2);
    const auto hit = again.lookup(RunCache::key(0, 7, 0, theta, effects), values.size());
    REQUIRE(hit);
    CHECK(same_bits(*hit, values));  // JSON numbers round-trip: the diagnosis sees the simulation's bits
    CHECK(again.lookup(RunCache::key(2, 7, 1, theta, {}), 1) == std::vector<double>{0.375});
    CHECK(again.hits() == 2);
    CHECK_FALSE(again.lookup(RunCache::key(2, 7, 1, theta, {}), 2));  // another length: not the run asked for
    CHECK(again.hits() == 2);
    // any difference in the key is a miss: one ulp of one theta, an effect's size, their order, the seed,
    // the cutting specimen, the test
    std::vector<double> ulp = theta;
    ulp[1] = std::nextafter(ulp[1], 10.0);
    CHECK_FALSE(again.lookup(RunCache::key(0, 7, 0, ulp, effects), values.size()));
    CHECK_FALSE(again.lookup(RunCache::key(0, 7, 0, theta, {{"compliance", 5e-6}, {"seating", std::nextafter(1e-4, 1.0)}}), values.size()));
    CHECK_FALSE(again.lookup(RunCache::key(0, 7, 0, theta, {{"seating", 1e-4}, {"compliance", 5e-6}}), values.size()));
    CHECK_FALSE(again.lookup(RunCache::key(0, 8, 0, theta, effects), values.size()));
    CHECK_FALSE(again.lookup(RunCache::key(2, 7, 0, theta, {}), 1));
    CHECK_FALSE(again.lookup(RunCache::key(1, 7, 0, theta, effects), values.size()));
    CHECK_FALSE(again.lookup(RunCache::key(1, 7, 0, theta, {}), 2));  // the NaN run
    // other inputs (configuration, data, CoV): nothing used, every line counted as stale
    RunCache other(file, "inputs-b");
    CHECK(other.cached() == 0);
    CHECK(other.stale() == 2);
}

TEST_CASE("a simulation cache whose last line a crash cut skips it and ends it before appending", "[run_cache]") {
    TempDir dir("run_cache_cut");
    const auto file = dir.path / "runs.jsonl";
    const std::vector<double> theta{1.0, 2.0};
    { RunCache(file, "x").put(1, 3, 0, theta, {}, {1.5, 2.5}); }
    {
        std::ofstream out(file, std::ios::app);
        out << R"({"effects":[],"inputs":"x","seed":4,"sub":0,"test":"compre)";  // cut mid-line
    }
    {
        RunCache c(file, "x");
        CHECK(c.cached() == 1);
        c.put(1, 5, 0, theta, {}, {3.5});
    }
    RunCache c(file, "x");
    CHECK(c.cached() == 2);  // the line after the cut one is whole
    CHECK(c.skipped() == 1);  // the cut one, now ended, between two whole ones
    CHECK(c.lookup(RunCache::key(1, 5, 0, theta, {}), 1) == std::vector<double>{3.5});
    CHECK(lines_of(file) == 3);
    // outputs of another length under a key (not what the model asks for) are replaced by the next run's
    c.put(0, 1, 0, theta, {}, {1.0, 2.0});
    c.put(0, 1, 0, theta, {}, {1.0, 2.0, 3.0});
    c.put(0, 1, 0, theta, {}, {1.0, 2.0, 3.0});
    CHECK(c.written() == 2);
    CHECK(RunCache(file, "x").lookup(RunCache::key(0, 1, 0, theta, {}), 3) == std::vector<double>{1.0, 2.0, 3.0});
    // a file none of whose lines is a simulation (here a calibration history's kind of line) is refused
    const auto foreign = dir.path / "history.jsonl";
    std::ofstream(foreign) << R"({"inputs":"x","theta":[17.9,17.5,16.8],"objective":0.6})" << "\n";
    CHECK_THROWS_WITH(RunCache(foreign, "x"), Catch::Contains("history.jsonl line 1: not a simulation of a diagnosis"));
    CHECK_THROWS_AS(c.import(foreign), RunCacheError);
}

TEST_CASE("a simulation cache imports another file's lines of the same inputs once", "[run_cache]") {
    TempDir dir("run_cache_import");
    const std::vector<double> theta{0.5};
    {
        RunCache a(dir.path / "a.jsonl", "x");
        a.put(0, 1, 0, theta, {}, {1.0});
        a.put(0, 2, 0, theta, {}, {2.0});
        RunCache b(dir.path / "a.jsonl", "y");  // a line of other inputs in the same file
        b.put(0, 3, 0, theta, {}, {3.0});
    }
    RunCache c(dir.path / "c.jsonl", "x");
    c.put(0, 1, 0, theta, {}, {1.0});
    CHECK(c.import(dir.path / "a.jsonl") == 1);  // seed 2; seed 1 is there, seed 3 is another run's
    CHECK(c.stale() == 1);
    CHECK(c.import(dir.path / "a.jsonl") == 0);
    CHECK(c.cached() == 2);
    CHECK(lines_of(dir.path / "c.jsonl") == 2);
    CHECK(RunCache(dir.path / "c.jsonl", "x").lookup(RunCache::key(0, 2, 0, theta, {}), 1) == std::vector<double>{2.0});
    CHECK_THROWS_WITH(c.import(dir.path / "missing.jsonl"), Catch::Contains("missing.jsonl"));
    CHECK_THROWS_WITH(RunCache(dir.path, "x"), Catch::Contains("cannot read the simulation cache"));  // a folder
}

namespace {
struct Threads {  // OpenMP threads for one test case, one again after it (as ctest runs the suite)
    explicit Threads(int n) { omp_set_num_threads(n); }
    ~Threads() { omp_set_num_threads(1); }
};
}  // namespace

TEST_CASE("the diagnosis model gives the same outputs from its simulation cache as from simulations", "[run_cache][diagnose]") {
    const Threads threads(2);
    TempDir dir("run_cache_model");
    const LabSetup lab = small_lab();
    const double cov = 0.4;
    MeasuredSet meas;  // a short compression curve and the cutting work
    meas.name = "compression and cut";
    meas.specimen.diameter_m = lab.specimen.diameter;
    MeasuredCurve comp;
    comp.test = "compression";
    comp.x_unit = "1";
    for (int k = 1; k <= 6; ++k) comp.x.push_back(0.05 * k), comp.y.push_back(100.0 * k);
    meas.compression = comp;
    meas.cutting_work = MeasuredScalar{"cutting", "cutting_work", "J", 1.0, 0.1, 6};
    const OutputRows rows = output_rows(meas);
    REQUIRE(rows.size() == 7);
    std::vector<double> theta;
    for (double s : {60e6, 40e6, 20e6}) theta.push_back(std::log(s));
    const std::vector<ModelPoint> points{{theta, {}}, {theta, {{"compliance", 2e-6}}}};
    const std::vector<std::uint64_t> seeds{4, 9};
    const ParameterSpace space = CalibrationOptions{}.space;
    const std::size_t tasks = points.size() * seeds.size() * (1 + 2);  // compression + two cutting specimens

    const std::vector<Eigen::MatrixXd> plain = lab_model(lab, meas, rows, cov, space, 2).run(points, seeds);
    auto first = std::make_shared<RunCache>(dir.path / "runs.jsonl", "fp");
    const std::vector<Eigen::MatrixXd> made = lab_model(lab, meas, rows, cov, space, 2, first).run(points, seeds);
    CHECK(first->written() == tasks);
    CHECK(first->hits() == 0);
    auto second = std::make_shared<RunCache>(dir.path / "runs.jsonl", "fp");
    const std::vector<Eigen::MatrixXd> replayed = lab_model(lab, meas, rows, cov, space, 2, second).run(points, seeds);
    CHECK(second->hits() == tasks);
    CHECK(second->written() == 0);
    REQUIRE(plain.size() == 2);
    for (std::size_t p = 0; p < points.size(); ++p) {
        INFO("point " << p);
        CHECK((made[p].array() == plain[p].array()).all());  // bitwise: the cache changes nothing
        CHECK((replayed[p].array() == plain[p].array()).all());
        CHECK(plain[p].col(0) != plain[p].col(1));  // two seeds: different specimens
    }
    CHECK(plain[0] != plain[1]);  // the compliance acts on the compression curve
    // a seed the cache does not hold runs; the cached ones are reused beside it
    const std::vector<Eigen::MatrixXd> mixed = lab_model(lab, meas, rows, cov, space, 2, second).run({points[0]}, {9, 11});
    CHECK(second->written() == 3);
    CHECK(second->runs() == 3);
    CHECK(second->hits() == tasks + 3);
    const Eigen::MatrixXd direct = lab_model(lab, meas, rows, cov, space, 2).run({points[0]}, {9, 11})[0];
    CHECK((mixed[0].array() == direct.array()).all());
    CHECK((mixed[0].col(0).array() == plain[0].col(1).array()).all());
}
