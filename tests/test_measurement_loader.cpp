// Measured-data loader, writer and reference-curve generator.
#include <catch2/catch.hpp>

#include <cmath>
#include <fstream>
#include <random>
#include <string>

#include "calib/measured_data.h"
#include "calib/diagnose.h"
#include "calib/measured_reference.h"
#include "calib/synthetic.h"
#include "temp_dir.h"

#ifndef STALK_TEST_DATA_DIR
#error "STALK_TEST_DATA_DIR must be defined (CMake sets it to <source>/tests/data)"
#endif

namespace fs = std::filesystem;
using Catch::Matchers::Contains;
using namespace stalk;

namespace {

fs::path fixture(const std::string& name) { return fs::path(STALK_TEST_DATA_DIR) / "measurements" / name; }

fs::path bundled_set() { return fs::path(STALK_TEST_DATA_DIR "/../../measurements/cornstalk"); }

void write_text(const fs::path& p, const std::string& text) {
    std::ofstream(p, std::ios::binary) << text;
}

/// Loading `file` must throw InputError at `line` whose message names the
/// file, the line and contains `rule_word`.
void require_csv_error(const fs::path& file, int line, const std::string& rule_word,
                       const CurveFormat& fmt = CurveFormat::for_test("bending")) {
    INFO("file " << file.string());
    try {
        (void)load_curve_csv(file, fmt);
        FAIL("expected an InputError");
    } catch (const InputError& e) {
        const std::string what = e.what();
        INFO("what(): " << what);
        CHECK_THAT(what, Contains(file.filename().string()));
        CHECK(e.file == file.string());
        CHECK(e.line == line);
        if (line > 0) CHECK_THAT(what, Contains(file.string() + ":" + std::to_string(line) + ":"));
        CHECK_THAT(what, Contains(rule_word));
        CHECK_THAT(e.rule, Contains(rule_word));
    }
}

void require_set_error(const fs::path& dir, const std::string& field, const std::string& rule_word) {
    try {
        (void)load_measured_set(dir);
        FAIL("expected an InputError for " << dir.string());
    } catch (const InputError& e) {
        const std::string what = e.what();
        INFO("what(): " << what);
        CHECK_THAT(what, Contains("set.json"));
        CHECK(e.field == field);
        if (!field.empty()) CHECK_THAT(what, Contains("set.json: " + field + ": "));
        CHECK_THAT(e.rule, Contains(rule_word));
    }
}

bool rel_close(double a, double b, double tol = 1e-12) {
    return std::abs(a - b) <= tol * std::max({std::abs(a), std::abs(b), 1e-300});
}

void require_same_curve(const MeasuredCurve& a, const MeasuredCurve& b) {
    REQUIRE(a.x.size() == b.x.size());
    REQUIRE(a.y_sd.size() == b.y_sd.size());
    REQUIRE(a.branch == b.branch);
    CHECK(a.x_quantity == b.x_quantity);
    CHECK(a.y_quantity == b.y_quantity);
    CHECK(a.x_unit == b.x_unit);
    for (std::size_t i = 0; i < a.x.size(); ++i) {
        INFO("point " << i);
        REQUIRE(rel_close(a.x[i], b.x[i]));
        REQUIRE(rel_close(a.y[i], b.y[i]));
        if (!a.y_sd.empty()) REQUIRE(rel_close(a.y_sd[i], b.y_sd[i]));
    }
}

}  // namespace

TEST_CASE("InputError formats file:line: field: rule", "[measurement]") {
    const InputError a("tests/data/x.csv", 7, "column 'force [N]'", "value 'abc' is not a number");
    CHECK(std::string(a.what()) == "tests/data/x.csv:7: column 'force [N]': value 'abc' is not a number");
    const InputError b("set.json", 0, "/tests/bending/file", "missing");
    CHECK(std::string(b.what()) == "set.json: /tests/bending/file: missing");
    CHECK(b.line == 0);
    CHECK(b.field == "/tests/bending/file");
    CHECK(b.rule == "missing");
}

TEST_CASE("bad curve files give their specific error", "[measurement]") {
    SECTION("not a number") {
        const fs::path f = fixture("bad_not_number.csv");
        require_csv_error(f, 5, "is not a number");
        try {
            (void)load_curve_csv(f, CurveFormat::for_test("bending"));
        } catch (const InputError& e) {
            CHECK(std::string(e.what()) == f.string() + ":5: column 'force [N]': value 'abc' is not a number");
        }
    }
    SECTION("missing required column") {
        require_csv_error(fixture("bad_missing_column.csv"), 2, "missing required column");
        CurveFormat fmt = CurveFormat::for_test("bending");
        fmt.required_columns = {"force_sd"};
        require_csv_error(fixture("bad_nan.csv"), 1, "missing required column", fmt);
    }
    SECTION("unknown unit") { require_csv_error(fixture("bad_unknown_unit.csv"), 2, "unknown unit 'inch'"); }
    SECTION("NaN and inf") {
        require_csv_error(fixture("bad_nan.csv"), 3, "not finite");
        require_csv_error(fixture("bad_inf.csv"), 4, "not finite");
    }
    SECTION("non-monotonic loading branch") {
        require_csv_error(fixture("bad_nonmonotonic.csv"), 6, "not strictly increasing");
        CurveFormat lax = CurveFormat::for_test("bending");
        lax.require_monotonic_loading = false;
        CHECK(load_curve_csv(fixture("bad_nonmonotonic.csv"), lax).x.size() == 4);
    }
    SECTION("empty file and header only") {
        require_csv_error(fixture("bad_empty.csv"), 0, "empty file");
        require_csv_error(fixture("bad_header_only.csv"), 2, "no data rows");
    }
    SECTION("wrong number of fields") { require_csv_error(fixture("bad_field_count.csv"), 4, "expected 2 fields, found 3"); }
    SECTION("negative sd") { require_csv_error(fixture("bad_negative_sd.csv"), 4, "negative"); }
    SECTION("branch order") {
        require_csv_error(fixture("bad_branch_order.csv"), 5, "branch order", CurveFormat::for_test("compression"));
    }
}

TEST_CASE("header and unit variants", "[measurement]") {
    const testing::TempDir tmp("meas_variants");
    const fs::path& d = tmp.path;
    auto load = [&](const std::string& text, const std::string& test = "bending") {
        write_text(d / "v.csv", text);
        return load_curve_csv(d / "v.csv", CurveFormat::for_test(test));
    };
    auto err = [&](const std::string& text, int line, const std::string& word, const std::string& test = "bending") {
        write_text(d / "v.csv", text);
        require_csv_error(d / "v.csv", line, word, CurveFormat::for_test(test));
    };
    SECTION("underscore units, cm and mN") {
        const auto c = load("position_cm,load_mN,sd_load_mN\n1,2000,100\n2,3000,100\n");
        CHECK(c.x == std::vector<double>{0.01, 0.02});
        CHECK(c.y == std::vector<double>{2.0, 3.0});
        CHECK(c.y_sd == std::vector<double>{0.1, 0.1});
        CHECK(c.x_quantity == "position");
    }
    SECTION("micrometres, quoted headers") {
        const auto c = load("\"x [um]\",\"force [N]\"\n500,1\n1500,2\n");
        CHECK(rel_close(c.x[1], 1.5e-3));
        CHECK(load("x [\xC2\xB5m],force [N]\n1,1\n2,2\n").x[1] == 2e-6);
    }
    SECTION("deflection in % only for compression") {
        CHECK(load("deflection [%],force [N]\n0,0\n35,250\n", "compression").x[1] == 0.35);
        CHECK(load("deflection [%],force [N]\n0,0\n35,250\n", "compression").x_unit == "1");
        CHECK(load("deflection [mm],force [N]\n0,0\n6.37,250\n", "compression").x_unit == "m");
        err("deflection [%],force [N]\n0,0\n35,250\n", 1, "not allowed for x", "bending");
    }
    SECTION("units and names that are refused") {
        err("displacement_inch,force [N]\n0,0\n", 1, "unknown unit 'inch'");
        err("displacement [mm],force [MN]\n0,0\n", 1, "unknown unit 'MN'");
        err("displacement [mm],force [J]\n0,0\n", 1, "not a force unit");
        err("displacement [mm],force\n0,0\n", 1, "missing unit");
        err("displacement [mm],force [N],load [N]\n0,0,0\n", 1, "duplicate y column");
        err("displacement [mm],force [N],temperature [degC]\n0,0,20\n", 1, "unknown unit 'degC'");
        err("displacement [mm],force [N]\n0,0\n1,1e999\n", 3, "out of range");
        err("# only comments\n\n# nothing else\n", 0, "empty file");
        err("displacement [mm],force [N]\n0,0\n1\n", 3, "expected 2 fields, found 1");
        err("displacement [mm],force [N]\n0,0\n1, \n", 3, "empty value");
    }
    SECTION("comma separator keeps '.' decimals; commas there are separators") {
        err("displacement [mm],force [N]\n0,0\n1,5,3\n", 3, "expected 2 fields");
    }
    SECTION("ignored columns and energy/time units are accepted") {
        const auto c = load("time [min],work [mJ],displacement [mm],force [kN]\n0,0,0,0\n1,5,1,0.1\n");
        CHECK(c.y[1] == 100.0);
        CHECK(c.y_sd.empty());
        CHECK(c.metadata["columns"].size() == 4);
        const auto p = load("anvil displacement [mm],plate force [kN],position_y [mm],deflection_sd [mm]\n0,0,0,0\n1,0.2,5,0\n");
        CHECK(p.x_quantity == "anvil_displacement");
        CHECK(p.y_quantity == "plate_force");
        CHECK(p.y == std::vector<double>{0.0, 200.0});
        CHECK(p.y_sd.empty());
    }
}

TEST_CASE("real-format export loads with SI values", "[measurement]") {
    const MeasuredCurve c = load_curve_csv(fixture("real_export.csv"), CurveFormat::for_test("bending"));
    REQUIRE(c.x.size() == 4);
    const std::vector<double> x{0.0, 0.25e-3, 0.50e-3, 0.75e-3}, y{0.0, 12.5, 25.0, 37.1}, sd{0.0, 1.0, 2.1, 3.0};
    for (std::size_t i = 0; i < 4; ++i) {
        CHECK(rel_close(c.x[i], x[i], 1e-14));
        CHECK(rel_close(c.y[i], y[i], 1e-14));
        CHECK(rel_close(c.y_sd[i], sd[i], 1e-14));
    }
    CHECK(c.branch.empty());
    CHECK(c.test == "bending");
    CHECK(c.x_quantity == "displacement");
    CHECK(c.x_unit == "m");
    CHECK(c.y_quantity == "force");
    CHECK(c.source_file == fixture("real_export.csv").string());
    CHECK(c.metadata["separator"] == ";");
    REQUIRE(c.metadata["comments"].size() == 2);
    CHECK_THAT(c.metadata["comments"][0].get<std::string>(), Contains("testXpert"));

    const MeasuredCurve t = load_curve_csv(fixture("tab_compression.csv"), CurveFormat::for_test("compression"));
    CHECK(t.x == std::vector<double>{0.0, 0.105, 0.35, 0.30});
    CHECK(t.y == std::vector<double>{0.0, 250.0, 270.5, 100.0});
    CHECK(t.branch == std::vector<int>{0, 0, 0, 1});
    CHECK(t.x_unit == "1");
}

TEST_CASE("write_curve_csv round-trips exactly", "[measurement]") {
    const testing::TempDir tmp("meas_roundtrip");
    const fs::path& d = tmp.path;
    SECTION("awkward numbers") {
        MeasuredCurve c;
        c.test = "bending";
        c.x_quantity = "displacement";
        c.y_quantity = "force";
        std::mt19937_64 rng(42);
        std::uniform_real_distribution<double> u(0.0, 1.0);
        double x = 0.0;
        for (int i = 0; i < 200; ++i) {
            x += 1e-5 * (u(rng) + 1e-3) / 3.0;
            c.x.push_back(x);
            c.y.push_back(459.0 * u(rng) * std::acos(-1.0) + 1e-9);
            c.y_sd.push_back(0.12 * c.y.back() / 7.0);
        }
        c.metadata["comments"] = {"first line", "", "multi\nline"};
        write_curve_csv(d / "c.csv", c);
        CHECK_FALSE(fs::exists(d / "c.csv.tmp"));
        const MeasuredCurve r = load_curve_csv(d / "c.csv", CurveFormat::for_test("bending"));
        require_same_curve(c, r);
        CHECK(r.metadata["comments"] == nlohmann::json({"first line", "", "multi", "line"}));
    }
    SECTION("reference curves incl. branches, overwrite in place") {
        write_text(d / "c.csv", "stale\n");
        const MeasuredCurve c = make_reference_compression();
        write_curve_csv(d / "c.csv", c);
        const MeasuredCurve r = load_curve_csv(d / "c.csv", CurveFormat::for_test("compression"));
        require_same_curve(c, r);
        CHECK(r.metadata["comments"] == c.metadata["comments"]);
    }
    SECTION("inconsistent curves are refused") {
        MeasuredCurve c = make_reference_bending();
        c.y.pop_back();
        CHECK_THROWS_AS(write_curve_csv(d / "bad.csv", c), std::invalid_argument);
        c = make_reference_bending();
        c.x[5] = c.x[4];
        CHECK_THROWS_AS(write_curve_csv(d / "bad.csv", c), std::invalid_argument);
        CHECK_FALSE(fs::exists(d / "bad.csv"));
    }
}

TEST_CASE("measured set: bundled cornstalk and a copy", "[measurement]") {
    auto check_set = [](const MeasuredSet& s) {
        CHECK(s.name == "cornstalk");
        CHECK(rel_close(s.specimen.diameter_m, 18.2e-3));
        CHECK(rel_close(s.specimen.length_m, 123.9e-3));
        CHECK(rel_close(s.specimen.mass_kg, 32.9e-3));
        CHECK(rel_close(s.specimen.moisture_fraction, 0.5168));
        CHECK(s.specimen.n_specimens == 10);
        REQUIRE(s.cutting_work);
        CHECK(s.cutting_work->mean == 21.92);
        CHECK(s.cutting_work->sd == 6.8);
        CHECK(s.cutting_work->unit == "J");
        CHECK(s.cutting_work->n_specimens == 10);
        REQUIRE(s.bending);
        REQUIRE(s.compression);
        CHECK(s.bending->test == "bending");
        CHECK(s.compression->branch.size() == s.compression->x.size());
        CHECK(s.provenance.is_object());
        CHECK_THAT(s.bending->metadata["comments"][0].get<std::string>(), Contains("RECONSTRUCTION"));
    };
    const MeasuredSet real = load_measured_set(bundled_set());
    check_set(real);
    // Bundled CSVs are exactly what the generator's defaults produce.
    require_same_curve(*real.bending, make_reference_bending());
    require_same_curve(*real.compression, make_reference_compression());

    const testing::TempDir tmp("meas_set");
    const fs::path& d = tmp.path;
    for (const char* f : {"set.json", "bending.csv", "compression.csv"}) fs::copy_file(bundled_set() / f, d / f);
    check_set(load_measured_set(d));
    fs::remove(d / "compression.csv");
    require_set_error(d, "/tests/compression/file", "not found");
}

TEST_CASE("a curve's sd correlation length: read in the abscissa's unit, checked, written back", "[measurement]") {
    const MeasuredSet real = load_measured_set(bundled_set());
    CHECK(rel_close(real.bending->sd_correlation_length, 5e-3));       // {"value": 5, "unit": "mm"}
    CHECK(rel_close(real.compression->sd_correlation_length, 0.1));    // {"value": 10, "unit": "%"} of D
    // the residual loop's rows carry it, in the rows' abscissa (compression: fraction of D); the cut has none
    const OutputRows rows = output_rows(real);
    REQUIRE(rows.sd_correlation_length.size() == rows.size());
    for (std::size_t i = 0; i < rows.size(); ++i)
        REQUIRE(rows.sd_correlation_length[i] == (rows.test[i] == "bending" ? 5e-3 : rows.test[i] == "compression" ? 0.1 : 0.0));
    MeasuredSet over_metres = real;  // a compression curve over metres: its length in metres, the rows' in D
    for (double& x : over_metres.compression->x) x *= real.specimen.diameter_m;
    over_metres.compression->x_unit = "m";
    over_metres.compression->sd_correlation_length = 1.82e-3;
    const OutputRows rows_m = output_rows(over_metres);
    for (std::size_t i : rows_m.rows_of("compression")) REQUIRE(rows_m.sd_correlation_length[i] == Approx(0.1).epsilon(1e-12));

    const testing::TempDir tmp("meas_corr");
    const fs::path& d = tmp.path;
    for (const char* f : {"bending.csv", "compression.csv"}) fs::copy_file(bundled_set() / f, d / f);
    nlohmann::json base;
    std::ifstream(bundled_set() / "set.json") >> base;
    auto write_with = [&](const std::string& test, const nlohmann::json& length) {
        nlohmann::json j = base;
        if (length.is_null()) j["tests"][test].erase("sd_correlation_length");
        else j["tests"][test]["sd_correlation_length"] = length;
        std::ofstream(d / "set.json") << j.dump(2);
    };
    write_with("bending", nullptr);  // absent: independent points
    CHECK(load_measured_set(d).bending->sd_correlation_length == 0.0);
    write_with("bending", {{"value", 0.4}, {"unit", "cm"}});
    CHECK(rel_close(load_measured_set(d).bending->sd_correlation_length, 4e-3));
    write_with("bending", {{"value", -1}, {"unit", "mm"}});
    require_set_error(d, "/tests/bending/sd_correlation_length/value", "must be >= 0");
    write_with("bending", {{"value", 5}, {"unit", "%"}});  // a ratio for a curve over metres
    require_set_error(d, "/tests/bending/sd_correlation_length/unit", "is not a length unit");
    write_with("compression", {{"value", 2}, {"unit", "mm"}});  // a length for a curve over fractions of D
    require_set_error(d, "/tests/compression/sd_correlation_length/unit", "is not a dimensionless ratio unit");
    write_with("compression", 0.1);
    require_set_error(d, "/tests/compression/sd_correlation_length", "must be an object");

    // write_measured_set keeps it, in the abscissa's SI unit
    const fs::path out = d / "copy";
    write_measured_set(out, real, "copy", "test");
    const MeasuredSet back = load_measured_set(out);
    CHECK(rel_close(back.bending->sd_correlation_length, 5e-3));
    CHECK(rel_close(back.compression->sd_correlation_length, 0.1));
}

TEST_CASE("bad set.json files", "[measurement]") {
    require_set_error(fixture("bad_set_missing_file"), "/tests/bending/file", "missing");
    require_set_error(fixture("bad_set_unit"), "/specimen/diameter/unit", "unknown unit 'inch'");
    require_set_error(fixture("bad_set_missing_csv"), "/tests/bending/file", "not found");
    require_set_error(fixture("bad_set_syntax"), "", "invalid JSON");
    try {
        (void)load_measured_set(fixture("bad_set_syntax"));
    } catch (const InputError& e) {
        CHECK(e.line == 4);
    }
    require_set_error(fixture("no_such_dir"), "", "cannot open");
}

TEST_CASE("reference bending curve shape", "[measurement][reference]") {
    const ReferenceBendingShape s;
    const MeasuredCurve c = make_reference_bending(s);
    REQUIRE_NOTHROW(validate_curve(c));
    const auto ip = std::max_element(c.y.begin(), c.y.end()) - c.y.begin();
    CHECK(std::abs(c.x[ip] - s.peak_displacement_m) <= 0.01 * s.peak_displacement_m);
    CHECK(std::abs(c.y[ip] - s.peak_force_N) <= 0.01 * s.peak_force_N);
    CHECK(c.x.back() == s.end_displacement_m);
    CHECK(c.y.back() == Approx(s.end_force_fraction * s.peak_force_N).epsilon(1e-12));
    CHECK(c.y[1] / c.x[1] == Approx(s.initial_stiffness_N_per_m).epsilon(1e-9));
    CHECK(c.y_sd[ip] == Approx(s.sd_fraction * s.peak_force_N));
    for (long i = 1; i < static_cast<long>(c.x.size()); ++i) {  // rise, then decline
        if (i <= ip) CHECK(c.y[i] > c.y[i - 1]);
        else CHECK(c.y[i] < c.y[i - 1]);
    }
    // C1 at the knots: one-sided difference quotients agree.
    const double dl = s.linear_fraction * s.peak_force_N / s.initial_stiffness_N_per_m, h = 1e-8;
    for (double k : {dl, s.peak_displacement_m}) {
        const double left = (reference_bending_force(s, k) - reference_bending_force(s, k - h)) / h;
        const double right = (reference_bending_force(s, k + h) - reference_bending_force(s, k)) / h;
        CHECK(std::abs(left - right) <= 1e-3 * s.initial_stiffness_N_per_m);
    }
    ReferenceBendingShape bad = s;
    bad.linear_fraction = 0.9;  // alpha outside [1.5, 3]
    CHECK_THROWS_AS(make_reference_bending(bad), std::invalid_argument);
}

TEST_CASE("reference compression curve shape", "[measurement][reference]") {
    const ReferenceCompressionShape s;
    const MeasuredCurve c = make_reference_compression(s);
    REQUIRE_NOTHROW(validate_curve(c));
    REQUIRE(c.branch.size() == c.x.size());
    double sum = 0;
    int n = 0;
    double prev = -1;
    for (std::size_t i = 0; i < c.x.size(); ++i) {
        if (c.branch[i] != 0) continue;
        if (c.x[i] >= 0.05 - 1e-12 && c.x[i] <= 0.35 + 1e-12) { sum += c.y[i]; ++n; }
        if (c.x[i] >= 0.35 - 1e-12 && c.x[i] <= 0.75 + 1e-12) {
            CHECK(c.y[i] > prev);
            prev = c.y[i];
        }
    }
    REQUIRE(n > 10);
    CHECK(std::abs(sum / n - s.plateau_force_N) <= 0.10 * s.plateau_force_N);
    CHECK(reference_compression_force(s, 0.75) == Approx(3.0 * s.plateau_force_N).epsilon(1e-12));
    // Exponential rise: the slope keeps growing; 35-55 % adds far less than 55-75 %.
    const double f35 = reference_compression_force(s, 0.35), f55 = reference_compression_force(s, 0.55);
    CHECK(f55 - f35 < 0.25 * (reference_compression_force(s, 0.75) - f55));
    // Unloading: x and force fall to zero force at e_m - springback.
    const auto first_unl = std::find(c.branch.begin(), c.branch.end(), 1) - c.branch.begin();
    REQUIRE(first_unl == s.n_loading);
    for (std::size_t i = first_unl; i < c.x.size(); ++i) {
        CHECK(c.x[i] < c.x[i - 1]);
        CHECK(c.y[i] < c.y[i - 1]);
    }
    CHECK(c.x.back() == Approx(s.max_deflection - s.springback));
    CHECK(c.y.back() == 0.0);
    const double h = 1e-8;  // C1 at the knots
    for (double k : {s.rise_end_deflection, s.plateau_end_deflection}) {
        const double left = (reference_compression_force(s, k) - reference_compression_force(s, k - h)) / h;
        const double right = (reference_compression_force(s, k + h) - reference_compression_force(s, k)) / h;
        CHECK(std::abs(left - right) <= 1e-2 * s.plateau_force_N);
    }
    ReferenceCompressionShape bad = s;
    bad.max_force_factor = 1.0;
    CHECK_THROWS_AS(make_reference_compression(bad), std::invalid_argument);
}
