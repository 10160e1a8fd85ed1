// A measured curve given as single-specimen files: their mean, spread, count and correlation length
// (calib/measured_specimens.h), the set.json entry that names them, and make-synthetic's writer.
#include <catch2/catch.hpp>

#include <gsl/gsl_randist.h>
#include <gsl/gsl_rng.h>

#include <cmath>
#include <fstream>
#include <memory>
#include <numeric>
#include <string>

#include "calib/diagnose.h"
#include "calib/measured_data.h"
#include "calib/measured_specimens.h"
#include "calib/synthetic.h"
#include "temp_dir.h"

namespace fs = std::filesystem;
using Catch::Matchers::Contains;
using namespace stalk;

namespace {

MeasuredCurve curve(const std::string& test, std::vector<double> x, std::vector<double> y, std::vector<int> branch = {}) {
    MeasuredCurve c;
    c.test = test;
    c.x_quantity = test == "bending" ? "displacement" : "deflection";
    c.y_quantity = "force";
    c.x_unit = test == "bending" ? "m" : "1";
    c.x = std::move(x);
    c.y = std::move(y);
    c.branch = std::move(branch);
    return c;
}

// y = a x on [x0, x1] in steps h (x1 included)
MeasuredCurve line(double a, double x0, double x1, double h) {
    std::vector<double> x, y;
    for (double v = x0; v <= x1 + 1e-12; v += h) x.push_back(v), y.push_back(a * v);
    return curve("bending", x, y);
}

double sample_sd(const std::vector<double>& v) {
    const double m = std::accumulate(v.begin(), v.end(), 0.0) / static_cast<double>(v.size());
    double s = 0;
    for (double e : v) s += (e - m) * (e - m);
    return std::sqrt(s / static_cast<double>(v.size() - 1));
}

int error_index(const std::vector<MeasuredCurve>& specs, double step, const std::string& word) {
    try {
        (void)mean_of_specimens(specs, step);
    } catch (const SpecimenError& e) {
        INFO(e.what());
        CHECK_THAT(e.rule, Contains(word));
        return e.index;
    }
    FAIL("expected a SpecimenError containing '" << word << "'");
    return -2;
}

using Rng = std::unique_ptr<gsl_rng, void (*)(gsl_rng*)>;
Rng make_rng(unsigned long seed) {
    Rng r(gsl_rng_alloc(gsl_rng_mt19937), gsl_rng_free);
    gsl_rng_set(r.get(), seed);
    return r;
}

// `n` specimens 100 + 7 e(x) on [0, (points - 1) h], e an Ornstein-Uhlenbeck field of correlation exp(-d / ell)
std::vector<MeasuredCurve> ou_specimens(gsl_rng* rng, int n, std::size_t points, double h, double ell) {
    const double rho = std::exp(-h / ell);
    std::vector<MeasuredCurve> out;
    for (int k = 0; k < n; ++k) {
        std::vector<double> x(points), y(points);
        double e = gsl_ran_gaussian(rng, 1.0);
        for (std::size_t j = 0; j < points; ++j) {
            if (j > 0) e = rho * e + std::sqrt(1 - rho * rho) * gsl_ran_gaussian(rng, 1.0);
            x[j] = h * static_cast<double>(j);
            y[j] = 100 + 7 * e;
        }
        out.push_back(curve("bending", x, y));
    }
    return out;
}

void write_text(const fs::path& p, const std::string& text) { std::ofstream(p, std::ios::binary) << text; }

const char* kSetHead = R"({"name": "spec", "specimen": {"diameter": {"value": 18.2, "unit": "mm"},
  "length": {"value": 123.9, "unit": "mm"}, "mass": {"value": 32.9, "unit": "g"},
  "moisture": {"value": 50, "unit": "%"}, "n_specimens": 10}, "provenance": "test", "tests": )";

}  // namespace

TEST_CASE("the mean of specimen curves: common grid, mean, sample sd, count", "[measurement][specimens]") {
    // three lines y = a x on different ranges and spacings: linear interpolation is exact for them, so the
    // mean is mean(a) x and the sd sd(a) x on the overlap [0.5, 4] mm, to round-off
    const std::vector<MeasuredCurve> specs{line(1e5, 0.0, 4e-3, 1e-4), line(1.2e5, 5e-4, 5e-3, 3e-4), line(0.7e5, 2e-4, 4.3e-3, 7e-5)};
    const double a_mean = (1e5 + 1.2e5 + 0.7e5) / 3, a_sd = sample_sd({1e5, 1.2e5, 0.7e5});
    const MeasuredCurve m = mean_of_specimens(specs, 0.25e-3, 0);  // pointwise sd
    // the overlap: the largest first abscissa (0.5 mm) to the smallest last one (the first line's 4 mm)
    REQUIRE(m.x.size() == 15);  // 0.5, 0.75, ..., 4.0 mm
    CHECK(m.x.front() == Approx(5e-4).epsilon(1e-12));
    CHECK(m.x.back() == Approx(4e-3).epsilon(1e-12));
    CHECK(m.branch.empty());
    CHECK(m.n_specimens == 3);
    CHECK(m.specimens.size() == 3);
    for (std::size_t i = 0; i < m.x.size(); ++i) {
        CHECK(m.y[i] == Approx(a_mean * m.x[i]).epsilon(1e-10));
        CHECK(m.y_sd[i] == Approx(a_sd * m.x[i]).epsilon(1e-10));
    }
    // deviations (a_k - mean a) x are perfectly correlated at every distance: the length is the longest
    // distance and flagged as a lower bound
    CHECK(m.sd_correlation_length == Approx(3.5e-3).epsilon(1e-9));
    CHECK_FALSE(m.metadata["specimens"]["sd_correlation_length_estimate"]["reached"].get<bool>());
    CHECK(m.metadata["specimens"]["count"] == 3);
    // pooled over 2 points either side: y_sd^2 = a_sd^2 times the mean of x^2 over the window, cut at the ends
    const MeasuredCurve p = mean_of_specimens(specs, 0.25e-3);
    REQUIRE(p.x.size() == m.x.size());
    for (std::size_t i = 0; i < p.x.size(); ++i) {
        double s2 = 0;
        int used = 0;
        for (std::size_t j = i >= 2 ? i - 2 : 0; j <= std::min(p.x.size() - 1, i + 2); ++j) s2 += m.x[j] * m.x[j], ++used;
        CHECK(p.y_sd[i] == Approx(a_sd * std::sqrt(s2 / used)).epsilon(1e-10));
        CHECK(p.metadata["specimens"]["sd_pointwise"][i].get<double>() == Approx(m.y_sd[i]).epsilon(1e-12));
        CHECK(p.y[i] == m.y[i]);
    }
    CHECK(p.sd_correlation_length == m.sd_correlation_length);  // from the pointwise sds either way
    // the default step is the overlap / 200
    const MeasuredCurve d = mean_of_specimens(specs);
    CHECK(d.x.size() == 201);
    CHECK(d.x[1] - d.x[0] == Approx(3.5e-3 / 200).epsilon(1e-9));
    CHECK(d.metadata["specimens"]["grid_step"].get<double>() == Approx(3.5e-3 / 200).epsilon(1e-12));
}

TEST_CASE("the mean of specimen curves with loading and unloading branches", "[measurement][specimens]") {
    // loading y = a x up to the turning deflection, unloading y = b (x - x_r) down to the residual x_r
    auto spec = [](double a, double top, double step, double xr) {
        std::vector<double> x, y;
        std::vector<int> br;
        for (double v = 0; v <= top + 1e-12; v += step) x.push_back(v), y.push_back(a * v), br.push_back(0);
        const double b = a * top / (top - xr);
        for (double v = top; v >= xr - 1e-12; v -= step / 2) x.push_back(v), y.push_back(b * (v - xr)), br.push_back(1);
        return curve("compression", x, y, br);
    };
    const std::vector<MeasuredCurve> specs{spec(1000, 0.5, 0.01, 0.40), spec(1500, 0.52, 0.013, 0.442)};
    const MeasuredCurve m = mean_of_specimens(specs, 0.01, 0);
    // loading over [0, 0.5] (51 points), unloading from the smaller turning point 0.5 down towards the
    // larger last point 0.442 in steps of 0.01 (0.5 ... 0.45: 6 points)
    REQUIRE(m.x.size() == 57);
    REQUIRE(m.branch.size() == 57);
    CHECK(m.branch[50] == 0);
    CHECK(m.branch[51] == 1);
    CHECK(m.x[51] == Approx(0.5));
    CHECK(m.x.back() == Approx(0.45));
    for (std::size_t i = 52; i < m.x.size(); ++i) CHECK(m.x[i] < m.x[i - 1]);  // unloading: decreasing
    for (std::size_t i = 0; i < m.x.size(); ++i) {
        const double x = m.x[i];
        const double y1 = m.branch[i] == 0 ? 1000 * x : 1000 * 0.5 / 0.1 * (x - 0.40);
        const double y2 = m.branch[i] == 0 ? 1500 * x : 1500 * 0.52 / (0.52 - 0.442) * (x - 0.442);
        CHECK(m.y[i] == Approx((y1 + y2) / 2).margin(1e-9));
        CHECK(m.y_sd[i] == Approx(std::abs(y1 - y2) / std::sqrt(2.0)).margin(1e-9));
    }
    validate_curve(m);
    // the pooling window stays within a branch: the first unloading point pools only unloading points
    const MeasuredCurve p = mean_of_specimens(specs, 0.01, 1);
    const auto& pw = p.metadata["specimens"]["sd_pointwise"];
    const double v51 = pw[51].get<double>(), v52 = pw[52].get<double>(), v50 = pw[50].get<double>(), v49 = pw[49].get<double>();
    CHECK(p.y_sd[51] == Approx(std::sqrt((v51 * v51 + v52 * v52) / 2)).epsilon(1e-12));
    CHECK(p.y_sd[50] == Approx(std::sqrt((v49 * v49 + v50 * v50) / 2)).epsilon(1e-12));
}

TEST_CASE("pooling the specimens' variance along the curve steadies the sd", "[measurement][specimens]") {
    // six specimens of white scatter, sd 7 at every point: the pointwise sample sd of 6 values scatters by
    // sqrt(1 - c4(6)^2) = 0.308 of itself; the variance pooled over 5 points is a chi2 of 25 degrees of
    // freedom over 25, whose root scatters by about 1/sqrt(50) = 0.141. Measured over 301 points, each
    // figure is known to about 10 % (the pooled values overlap over 5 points): bands of +-20 %.
    const auto rng = make_rng(8);
    const MeasuredCurve m = mean_of_specimens(ou_specimens(rng.get(), 6, 301, 1e-4, 1e-9), 1e-4);
    auto rel_scatter = [](const std::vector<double>& v) {
        const double mean = std::accumulate(v.begin(), v.end(), 0.0) / static_cast<double>(v.size());
        return sample_sd(v) / mean;
    };
    const std::vector<double> pointwise = m.metadata["specimens"]["sd_pointwise"].get<std::vector<double>>();
    CHECK(m.metadata["specimens"]["sd_window"] == 2);
    CHECK(rel_scatter(pointwise) == Approx(0.308).epsilon(0.2));
    CHECK(rel_scatter(m.y_sd) == Approx(0.141).epsilon(0.2));
    CHECK_THROWS_AS(mean_of_specimens(ou_specimens(rng.get(), 3, 10, 1e-4, 1e-9), 0, -1), SpecimenError);
}

TEST_CASE("the specimens' correlation length recovers an Ornstein-Uhlenbeck scatter", "[measurement][specimens]") {
    // 40 specimens of an OU field, l = 1.5 mm on a 0.1 mm grid over 30 mm. The binned correlation at
    // d ~ l has a standard error of about (1 - rho^2)/sqrt(40) / sqrt(30 mm / 1.5 mm) ~ 0.03 around
    // rho = 1/e, i.e. ~8 % in l; measured over 100 such draws (session 21): l / 1.5 mm = 0.999 +- 0.065
    // (with 10 specimens 1.008 +- 0.171). The tolerance 25 % is about four sd. Three draws: 1.80, 1.42
    // and 1.69 mm.
    for (unsigned long seed : {11ul, 12ul, 13ul}) {
        const auto rng = make_rng(seed);
        const MeasuredCurve m = mean_of_specimens(ou_specimens(rng.get(), 40, 301, 1e-4, 1.5e-3), 1e-4);
        INFO("seed " << seed << ": l = " << m.sd_correlation_length);
        CHECK(m.metadata["specimens"]["sd_correlation_length_estimate"]["reached"].get<bool>());
        CHECK(m.sd_correlation_length == Approx(1.5e-3).epsilon(0.25));
        // the sd: 7 within its sampling error (sd / sqrt(2 (n - 1)) ~ 0.8 per point; the mean over the curve
        // ~ 0.8 / sqrt(20) ~ 0.18, tolerance three of those)
        CHECK(std::accumulate(m.y_sd.begin(), m.y_sd.end(), 0.0) / static_cast<double>(m.y_sd.size()) == Approx(7).margin(0.55));
    }
    // point-to-point independent scatter: the correlation falls below 1/e within the first step
    const auto rng = make_rng(5);
    std::vector<MeasuredCurve> white = ou_specimens(rng.get(), 40, 301, 1e-4, 1e-9);
    const MeasuredCurve w = mean_of_specimens(white, 1e-4);
    CHECK(w.sd_correlation_length < 1e-4);
}

TEST_CASE("bad specimen curves are refused with the specimen named", "[measurement][specimens]") {
    const MeasuredCurve a = line(1e5, 0, 4e-3, 1e-4), b = line(1.1e5, 0, 4e-3, 1e-4);
    CHECK(error_index({a}, 0, "at least 2 specimen curves") == -1);
    CHECK(error_index({a, line(1, 5e-3, 6e-3, 1e-4)}, 0, "loading ranges do not overlap") == -1);
    CHECK(error_index({a, b}, 4e-3, "not smaller than") == -1);
    CHECK(error_index({a, b}, -1, "must be >= 0") == -1);
    MeasuredCurve ratio = b;
    ratio.x_unit = "1";
    CHECK(error_index({a, ratio}, 0, "abscissa unit") == 1);
    MeasuredCurve other = b;
    other.test = "compression";
    CHECK(error_index({a, other}, 0, "differs from the first") == 1);
    MeasuredCurve back = b;
    back.x[10] = back.x[9];
    CHECK(error_index({a, b, back}, 0, "not strictly increasing at point 10") == 2);
    MeasuredCurve one = curve("bending", {0.0}, {1.0});
    CHECK(error_index({a, one}, 0, "fewer than 2 loading points") == 1);
    // an unloading branch in one specimen only
    MeasuredCurve ul = curve("compression", {0, 0.1, 0.2, 0.15, 0.1}, {0, 1, 2, 1, 0.5}, {0, 0, 0, 1, 1});
    MeasuredCurve l = curve("compression", {0, 0.1, 0.2}, {0, 1, 2}, {0, 0, 0});
    CHECK(error_index({ul, l}, 0, "has no unloading branch") == 1);
    MeasuredCurve ul2 = curve("compression", {0, 0.1, 0.2, 0.15, 0.16}, {0, 1, 2, 1, 1}, {0, 0, 0, 1, 1});
    CHECK(error_index({ul, ul2}, 0, "unloading abscissa not strictly decreasing at point 4") == 1);
}

TEST_CASE("set.json curve entries given as specimen files", "[measurement][specimens]") {
    const testing::TempDir tmp("meas_specimens");
    const fs::path& d = tmp.path;
    fs::create_directories(d / "spec");
    // three bending specimens in mm and kN (the loader converts), y = a x
    const double a[3] = {100, 120, 80};  // kN/m = N/mm
    for (int k = 0; k < 3; ++k) {
        std::string text = "# specimen " + std::to_string(k + 1) + "\ndisplacement [mm];force [kN]\n";
        for (int i = 0; i <= 40 + 2 * k; ++i) {
            const double x_mm = 0.1 * i;
            char row[64];
            std::snprintf(row, sizeof row, "%.6f;%.9f\n", x_mm, a[k] * x_mm * 1e-3);
            text += row;
        }
        write_text(d / "spec" / ("b" + std::to_string(k + 1) + ".csv"), text);
    }
    write_text(d / "set.json", std::string(kSetHead) + R"({"bending": {"specimens": ["spec/b1.csv", "spec/b2.csv", "spec/b3.csv"],
        "grid_step": {"value": 0.2, "unit": "mm"}, "sd_window": 0, "columns": ["displacement", "force"]}}})");
    const MeasuredSet s = load_measured_set(d);
    REQUIRE(s.bending);
    const MeasuredCurve& c = *s.bending;
    REQUIRE(c.x.size() == 21);  // 0 to 4 mm in 0.2 mm: the first specimen is the shortest
    CHECK(c.n_specimens == 3);
    for (std::size_t i = 0; i < c.x.size(); ++i) {
        CHECK(c.y[i] == Approx(100e3 * c.x[i]).margin(1e-6));                           // N, x in m
        CHECK(c.y_sd[i] == Approx(sample_sd({100, 120, 80}) * 1e3 * c.x[i]).margin(1e-6));
    }
    CHECK(c.metadata["specimens"]["files"].size() == 3);
    // the residual loop's rows count the curve's own 3 specimens, not the set's 10
    const OutputRows rows = output_rows(s);
    for (std::size_t i : rows.rows_of("bending")) REQUIRE(rows.n_measured[i] == 3.0);
    // and the specimens' own values at each row, from which the noise model estimates the excess's
    // correlation (no stated length: the rows' own length is 0, the loader's estimate is not used)
    REQUIRE(rows.specimen_values.size() == rows.size());
    for (std::size_t i : rows.rows_of("bending")) {
        REQUIRE(rows.sd_correlation_length[i] == 0.0);
        REQUIRE(rows.specimen_values[i].size() == 3);
        for (int k = 0; k < 3; ++k) CHECK(rows.specimen_values[i][static_cast<std::size_t>(k)] == Approx(a[k] * 1e3 * rows.x[i]).margin(1e-6));
    }
    // a stated length replaces the estimate
    write_text(d / "set.json", std::string(kSetHead) + R"({"bending": {"specimens": ["spec/b1.csv", "spec/b2.csv", "spec/b3.csv"],
        "sd_correlation_length": {"value": 2, "unit": "mm"}}}})");
    CHECK(load_measured_set(d).bending->sd_correlation_length == Approx(2e-3).epsilon(1e-12));
    const OutputRows stated = output_rows(load_measured_set(d));
    for (std::size_t i : stated.rows_of("bending")) {
        REQUIRE(stated.sd_correlation_length[i] == Approx(2e-3).epsilon(1e-12));
        REQUIRE(stated.specimen_values[i].empty());
    }

    auto require_error = [&](const std::string& tests, const std::string& field, const std::string& word) {
        write_text(d / "set.json", std::string(kSetHead) + tests + "}");
        try {
            (void)load_measured_set(d);
            FAIL("expected an InputError for " << tests);
        } catch (const InputError& e) {
            INFO(e.what());
            CHECK(e.file == (d / "set.json").string());
            CHECK(e.field == field);
            CHECK_THAT(e.rule, Contains(word));
        }
    };
    require_error(R"({"bending": {"specimens": ["spec/b1.csv"]}})", "/tests/bending/specimens", "at least 2");
    require_error(R"({"bending": {"specimens": "spec/b1.csv"}})", "/tests/bending/specimens", "must be an array");
    require_error(R"({"bending": {"specimens": ["spec/b1.csv", "spec/none.csv"]}})", "/tests/bending/specimens/1", "not found");
    require_error(R"({"bending": {"specimens": ["spec/b1.csv", 3]}})", "/tests/bending/specimens/1", "non-empty string");
    require_error(R"({"bending": {"specimens": ["spec/b1.csv", "spec/b2.csv"], "file": "spec/b1.csv"}})", "/tests/bending",
                  "not both");
    require_error(R"({"bending": {"file": "spec/b1.csv", "grid_step": {"value": 1, "unit": "mm"}}})", "/tests/bending/grid_step",
                  "only for a curve given as");
    require_error(R"({"bending": {"file": "spec/b1.csv", "sd_window": 1}})", "/tests/bending/sd_window", "only for a curve given as");
    require_error(R"({"bending": {"specimens": ["spec/b1.csv", "spec/b2.csv"], "sd_window": -1}})", "/tests/bending/sd_window",
                  "must be an integer >= 0");
    require_error(R"({"bending": {"specimens": ["spec/b1.csv", "spec/b2.csv"], "sd_window": 1.5}})", "/tests/bending/sd_window",
                  "must be an integer >= 0");
    require_error(R"({"bending": {"specimens": ["spec/b1.csv", "spec/b2.csv"], "grid_step": {"value": 0, "unit": "mm"}}})",
                  "/tests/bending/grid_step/value", "must be > 0");
    require_error(R"({"bending": {"specimens": ["spec/b1.csv", "spec/b2.csv"], "grid_step": {"value": 1, "unit": "%"}}})",
                  "/tests/bending/grid_step/unit", "is not a length unit");
    require_error(R"({"bending": {"specimens": ["spec/b1.csv", "spec/b2.csv"], "grid_step": {"value": 9, "unit": "mm"}}})",
                  "/tests/bending/specimens", "not smaller than");
    // a specimen file that goes back: the curve reader's own error, naming that file and line
    write_text(d / "spec" / "bad.csv", "displacement [mm],force [N]\n0,0\n1,10\n0.5,5\n");
    write_text(d / "set.json", std::string(kSetHead) + R"({"bending": {"specimens": ["spec/b1.csv", "spec/bad.csv"]}}})");
    try {
        (void)load_measured_set(d);
        FAIL("expected an InputError for spec/bad.csv");
    } catch (const InputError& e) {
        INFO(e.what());
        CHECK(e.file == (d / "spec" / "bad.csv").string());
        CHECK(e.line == 4);
        CHECK(e.field == "column 'displacement [mm]'");
        CHECK_THAT(e.rule, Contains("not strictly increasing"));
    }
}

TEST_CASE("a set with specimen curves is written as specimen files and reads back the same", "[measurement][specimens]") {
    const auto rng = make_rng(3);
    MeasuredSet m;
    m.name = "spec";
    m.specimen = {18.2e-3, 0.1239, 0.0329, 0.5, 10};
    m.bending = mean_of_specimens(ou_specimens(rng.get(), 6, 61, 1e-4, 1e-3), 2e-4);
    const testing::TempDir tmp("meas_specimens_write");
    write_measured_set(tmp.path / "set", m, "test", "test");
    CHECK(fs::exists(tmp.path / "set" / "specimens" / "bending_06.csv"));
    CHECK_FALSE(fs::exists(tmp.path / "set" / "bending.csv"));
    nlohmann::json j;
    std::ifstream(tmp.path / "set" / "set.json") >> j;
    CHECK(j["tests"]["bending"]["specimens"].size() == 6);
    CHECK_FALSE(j["tests"]["bending"].contains("sd_correlation_length"));  // estimated from the files again
    const MeasuredSet back = load_measured_set(tmp.path / "set");
    REQUIRE(back.bending->x.size() == m.bending->x.size());
    for (std::size_t i = 0; i < m.bending->x.size(); ++i) {
        REQUIRE(back.bending->x[i] == Approx(m.bending->x[i]).epsilon(1e-12));
        REQUIRE(back.bending->y[i] == Approx(m.bending->y[i]).epsilon(1e-12));
        REQUIRE(back.bending->y_sd[i] == Approx(m.bending->y_sd[i]).epsilon(1e-9));
    }
    CHECK(back.bending->n_specimens == 6);
    CHECK(back.bending->sd_correlation_length == Approx(m.bending->sd_correlation_length).epsilon(1e-9));
}
