// HDF5 storage of ensemble results: exact round trip, atomic replacement, errors naming the file,
// and (when h5dump is installed) a layout that standard tools list.
#include "uq/ensemble_compare.h"
#include "uq/h5_store.h"

#include <catch2/catch.hpp>

#include "tests/temp_dir.h"
#include <gsl/gsl_randist.h>
#include <gsl/gsl_rng.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <memory>
#include <sstream>

using namespace stalk;
namespace fs = std::filesystem;

namespace {
/// A complete result built from random curves (no DEM): bending with a loading and an unloading
/// branch, compression, and cutting scalars only; values of every magnitude so that any loss of
/// precision in the file would show.
EnsembleResult synthetic_result() {
    std::unique_ptr<gsl_rng, decltype(&gsl_rng_free)> r(gsl_rng_alloc(gsl_rng_mt19937), &gsl_rng_free);
    gsl_rng_set(r.get(), 99);
    EnsembleResult res;
    res.options.members = 5;
    res.options.base_seed = 0xFFFFFFFFFFFFFFF0ULL;  // needs all 64 bits
    res.options.bootstrap = 300;
    res.options.quantiles = {0.1, 0.5, 0.9};
    res.seeds = member_seeds(res.options);
    res.mpi_ranks = 3;
    auto make_band = [&](const std::string& test, std::size_t m, bool unload) {
        std::vector<double> grid;
        std::vector<int> branch;
        for (std::size_t j = 0; j < m; ++j) {
            const bool back = unload && j >= m / 2;
            grid.push_back(back ? 1e-3 * double(m - j) / 3.0 : 1e-3 * double(j) / 3.0);
            branch.push_back(back ? 1 : 0);
        }
        std::vector<std::vector<double>> curves(5, std::vector<double>(m));
        for (auto& c : curves)
            for (std::size_t j = 0; j < m; ++j) c[j] = 1e3 * gsl_ran_gaussian(r.get(), 1.0) + 1e-7 * j;
        TestEnsemble t;
        t.test = test;
        t.enabled = t.has_band = true;
        t.grid_source = test == "bending" ? "member0" : "measured";
        t.band = compute_band(grid, branch, curves, band_options(res.options, test));
        t.band.test = test;
        std::vector<double> v(5);
        for (double& x : v) x = gsl_rng_uniform(r.get()) / 3.0;
        t.scalars.push_back(scalar_stats("peak_force", "N", v, 0.95));
        t.scalars.push_back(scalar_stats("broken_bonds", "1", {1, 2, 3, 4, 50}, 0.95));
        return t;
    };
    res.bending = make_band("bending", 41, true);
    res.compression = make_band("compression", 7, false);
    res.cutting.test = "cutting";
    res.cutting.enabled = true;
    res.cutting.scalars.push_back(scalar_stats("x_at_peak", "s", {1e-5, 2e-5, 3.5e-5, 1e-5, 4e-5}, 0.95));
    res.cutting.scalars.push_back(scalar_stats("cutting_work", "J", {20.1, 25.3, 18.7, 30.2, 22.2}, 0.95));
    return res;
}

}  // namespace

TEST_CASE("an ensemble result survives an HDF5 round trip bitwise", "[h5]") {
    const testing::TempDir tmp("h5_roundtrip");
    const fs::path& dir = tmp.path;
    const fs::path file = dir / "ensemble.h5";
    EnsembleResult res = synthetic_result();
    res.bending.band.sim_mean_crit = std::numeric_limits<double>::infinity();  // an unbounded band is stored too
    const std::string inputs = R"({"lab":{"span":0.03},"note":"µ ünïcode"})";
    write_ensemble_h5(file, res, inputs);

    const StoredEnsemble s = read_ensemble_h5(file);
    CHECK(first_difference(res, s.result) == "");  // every double compared by its bytes
    CHECK(s.result.mpi_ranks == 3);
    CHECK(s.inputs_json == inputs);
    CHECK(s.schema_version == kEnsembleSchemaVersion);
    CHECK(s.program_version == STALK_VERSION);
    CHECK(s.result.seeds.front() == res.seeds.front());
    CHECK_FALSE(s.result.bending.band.branch.empty());
    CHECK(s.result.bending.band.branch.back() == 1);
    CHECK(s.result.cutting.enabled);
    CHECK_FALSE(s.result.cutting.has_band);
    CHECK(s.result.cutting.scalars.at(0).name == "x_at_peak");  // order kept, not alphabetical
    CHECK(s.result.cutting.scalars.at(1).name == "cutting_work");

    // a disabled test writes no group and reads back disabled
    res.compression = TestEnsemble{};
    res.compression.test = "compression";
    write_ensemble_h5(file, res, inputs);  // replaces the existing file
    const StoredEnsemble s2 = read_ensemble_h5(file);
    CHECK_FALSE(s2.result.compression.enabled);
    CHECK(first_difference(res, s2.result) == "");
    std::size_t files = 0;
    for ([[maybe_unused]] const auto& e : fs::directory_iterator(dir)) ++files;
    CHECK(files == 1);  // no temporary left behind
}

TEST_CASE("HDF5 errors name the file and leave no partial output", "[h5]") {
    const testing::TempDir tmp("h5_errors");
    const fs::path& dir = tmp.path;
    const fs::path missing_dir = dir / "no" / "such" / "dir" / "e.h5";
    CHECK_THROWS_WITH(write_ensemble_h5(missing_dir, synthetic_result(), "{}"), Catch::Contains(missing_dir.string()));
    CHECK_THROWS_WITH(read_ensemble_h5(dir / "absent.h5"), Catch::Contains("absent.h5"));
    // not an HDF5 file
    std::ofstream(dir / "text.h5") << "hello\n";
    CHECK_THROWS_WITH(read_ensemble_h5(dir / "text.h5"), Catch::Contains("text.h5"));
    // an existing good file is unchanged when a write fails half-way (ragged curves)
    const fs::path good = dir / "good.h5";
    const EnsembleResult res = synthetic_result();
    write_ensemble_h5(good, res, "{}");
    EnsembleResult bad = res;
    bad.bending.band.curves[2].pop_back();
    CHECK_THROWS_WITH(write_ensemble_h5(good, bad, "{}"), Catch::Contains("ragged"));
    CHECK(first_difference(res, read_ensemble_h5(good).result) == "");
    std::size_t files = 0;
    for ([[maybe_unused]] const auto& e : fs::directory_iterator(dir)) ++files;
    CHECK(files == 2);  // text.h5 and good.h5: the failed writes left no temporary
}

TEST_CASE("h5dump lists the documented groups and datasets", "[h5]") {
    // h5dump (Debian package hdf5-tools) is in scripts/packages.txt, which the set-up installs: missing, it
    // fails the test instead of passing it unchecked
    INFO("h5dump not installed (Debian package hdf5-tools; scripts/setup.sh installs it)");
    REQUIRE(std::system("command -v h5dump > /dev/null 2>&1") == 0);
    const testing::TempDir tmp("h5_dump");
    const fs::path& dir = tmp.path;
    write_ensemble_h5(dir / "e.h5", synthetic_result(), "{}");
    const std::string cmd = "h5dump -n 1 " + (dir / "e.h5").string() + " > " + (dir / "list.txt").string() + " 2>&1";
    REQUIRE(std::system(cmd.c_str()) == 0);
    std::ifstream in(dir / "list.txt");
    std::stringstream ss;
    ss << in.rdbuf();
    const std::string out = ss.str();
    INFO(out);
    for (const char* obj : {"/bending", "/compression", "/cutting", "/seeds", "/bending/curves", "/bending/quantiles",
                            "/bending/sim_pred_hi", "/bending/scalars/peak_force", "/cutting/scalars/cutting_work"})
        CHECK(out.find(obj) != std::string::npos);
    CHECK(out.find("program_version") != std::string::npos);  // -n 1 also lists attributes
}
