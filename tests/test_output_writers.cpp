// Tests for atomic file output, CSV time series and VTK (.vtp/.pvd) writers.
#include "core/atomic_file.h"
#include "core/csv_table.h"
#include "core/vtk_writer.h"

#include <catch2/catch.hpp>

#include "tests/temp_dir.h"

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>
#include <unistd.h>
#include <vector>

namespace fs = std::filesystem;
using namespace stalk;

namespace {

using testing::TempDir;

/// Value of attribute `name` in the first tag (at or after `from`) that has it.
std::string attribute(const std::string& xml, const std::string& name, std::size_t from = 0) {
    const std::string key = " " + name + "=\"";
    const auto p = xml.find(key, from);
    if (p == std::string::npos) return "<missing>";
    const auto b = p + key.size();
    return xml.substr(b, xml.find('"', b) - b);
}

/// Numbers inside the DataArray named `name`.
std::vector<double> data_array(const std::string& xml, const std::string& name) {
    const auto p = xml.find("Name=\"" + name + "\"");
    if (p == std::string::npos) return {};
    const auto b = xml.find('>', p) + 1;
    std::istringstream in(xml.substr(b, xml.find("</DataArray>", b) - b));
    std::vector<double> out;
    for (double v; in >> v;) out.push_back(v);
    return out;
}

/// Minimal well-formedness: tags nest and match, one root element named `root`.
bool well_formed(const std::string& xml, const std::string& root) {
    std::vector<std::string> stack;
    int roots = 0;
    for (std::size_t p = xml.find('<'); p != std::string::npos; p = xml.find('<', p + 1)) {
        const auto e = xml.find('>', p);
        if (e == std::string::npos) return false;
        std::string tag = xml.substr(p + 1, e - p - 1);
        if (tag.empty() || tag[0] == '?' || tag[0] == '!') continue;
        const bool closing = tag[0] == '/';
        const bool self_closing = tag.back() == '/';
        const std::string name = tag.substr(closing ? 1 : 0, tag.find_first_of(" \n\t/", 1) - (closing ? 1 : 0));
        if (closing) {
            if (stack.empty() || stack.back() != name) return false;
            stack.pop_back();
        } else {
            if (stack.empty() && (++roots > 1 || name != root)) return false;
            if (!self_closing) stack.push_back(name);
        }
    }
    return roots == 1 && stack.empty() && xml.find("</" + root + ">") != std::string::npos;
}

ParticleState three_particles() {
    ParticleState s;
    s.add_sphere(Vec3(0.125, -1.5, 2.75), 0.01, 2500.0, 7);
    s.add_sphere(Vec3(1.0 / 3.0, 0.0, -4e-5), 0.02, 2500.0, 8);
    s.add_sphere(Vec3(-2.5, 3.25, 1e3), 0.03, 2500.0, 9);
    s.v[1] = Vec3(1.0, -2.0, 0.5);
    s.w[2] = Vec3(0.0, 0.0, 10.0);
    return s;
}

}  // namespace

TEST_CASE("atomic write replaces the file and leaves no temporary", "[output]") {
    TempDir dir("atomic");
    const fs::path f = dir.path / "data.txt";
    write_file_atomically(f, [](std::ostream& o) { o << "old content\n"; });
    CHECK(read_file(f) == "old content\n");
    write_file_atomically(f, [](std::ostream&) {});
    CHECK(read_file(f).empty());
    CHECK(dir.count() == 1);
}

TEST_CASE("atomic write keeps the old file when the writer throws", "[output]") {
    TempDir dir("atomic_throw");
    const fs::path f = dir.path / "data.txt";
    write_file_atomically(f, [](std::ostream& o) { o << "old content\n"; });
    const auto throwing = [](std::ostream& o) { o << "partial"; throw std::logic_error("boom"); };
    CHECK_THROWS_WITH(write_file_atomically(f, throwing), Catch::Contains(f.string()) && Catch::Contains("boom"));
    CHECK(read_file(f) == "old content\n");
    CHECK(dir.count() == 1);  // no temp file left
}

TEST_CASE("atomic write and read report missing directories", "[output]") {
    TempDir dir("atomic_missing");
    const fs::path f = dir.path / "no_such_dir" / "x.txt";
    CHECK_THROWS_WITH(write_file_atomically(f, [](std::ostream& o) { o << "x"; }),
                      Catch::Contains(f.string()) && Catch::Contains("No such file or directory"));
    CHECK_THROWS_AS(read_file(f), std::runtime_error);
}

TEST_CASE("CSV round trip with comments", "[output]") {
    TempDir dir("csv");
    const fs::path f = dir.path / "series.csv";
    CsvTable t;
    t.columns = {"time [s]", "force [N]", "energy [J]"};
    t.add_row({0.0, 1.0 / 3.0, -2.5e10});
    t.add_row({1e-7, 1e-300, 123456789.123});
    t.add_row({2e-7, -0.0, 6.02214076e23});
    write_csv(f, t, {"run: test", "two\nlines"});

    const std::string text = read_file(f);
    CHECK(text.rfind("# run: test\n# two\n# lines\ntime [s],force [N],energy [J]\n", 0) == 0);

    const CsvTable r = read_csv(f);
    REQUIRE(r.columns == t.columns);
    REQUIRE(r.rows.size() == t.rows.size());
    for (std::size_t i = 0; i < t.rows.size(); ++i) {
        REQUIRE(r.rows[i].size() == t.rows[i].size());
        for (std::size_t k = 0; k < t.rows[i].size(); ++k)
            CHECK(std::abs(r.rows[i][k] - t.rows[i][k]) <= 1e-9 * std::abs(t.rows[i][k]));
    }
}

TEST_CASE("CSV rejects a row of the wrong length and writes nothing", "[output]") {
    TempDir dir("csv_bad");
    const fs::path f = dir.path / "bad.csv";
    CsvTable t;
    t.columns = {"time [s]", "x [m]"};
    t.add_row({0.0, 1.0});
    t.add_row({1.0});
    CHECK_THROWS_WITH(write_csv(f, t), Catch::Contains("row 1"));
    CHECK_FALSE(fs::exists(f));
    CHECK(dir.count() == 0);
}

TEST_CASE("particles and bonds vtp are well formed and carry the data", "[output]") {
    TempDir dir("vtp");
    const ParticleState s = three_particles();
    const fs::path pf = dir.path / "particles_0000.vtp";
    const fs::path bf = dir.path / "bonds_0000.vtp";
    write_particles_vtp(pf, s, {0.0, 0.5, 1.0});
    write_bonds_vtp(bf, s, {{0, 1, 0.25, 0, 2}, {1, 2, 1.5, 1, 3}});

    const std::string p = read_file(pf);
    REQUIRE(well_formed(p, "VTKFile"));
    CHECK(attribute(p, "type") == "PolyData");
    CHECK(attribute(p, "NumberOfPoints") == "3");
    CHECK(attribute(p, "NumberOfVerts") == "3");
    const std::vector<double> pts = data_array(p, "Points");
    REQUIRE(pts.size() == 9);
    for (std::size_t k = 0; k < 9; ++k) CHECK(pts[k] == Approx(s.x[k / 3][k % 3]).epsilon(1e-8));
    CHECK(p.find("0.125 -1.5 2.75") != std::string::npos);
    CHECK(data_array(p, "radius") == std::vector<double>{0.01, 0.02, 0.03});
    CHECK(data_array(p, "velocity") == std::vector<double>{0, 0, 0, 1, -2, 0.5, 0, 0, 0});
    CHECK(data_array(p, "angular_velocity").size() == 9);
    CHECK(data_array(p, "damage") == std::vector<double>{0.0, 0.5, 1.0});
    CHECK(data_array(p, "group") == std::vector<double>{7, 8, 9});
    CHECK(data_array(p, "connectivity") == std::vector<double>{0, 1, 2});
    CHECK(data_array(p, "offsets") == std::vector<double>{1, 2, 3});

    const std::string b = read_file(bf);
    REQUIRE(well_formed(b, "VTKFile"));
    CHECK(attribute(b, "NumberOfPoints") == "3");
    CHECK(attribute(b, "NumberOfLines") == "2");
    CHECK(data_array(b, "Points").size() == 9);
    CHECK(data_array(b, "connectivity") == std::vector<double>{0, 1, 1, 2});
    CHECK(data_array(b, "offsets") == std::vector<double>{2, 4});
    CHECK(data_array(b, "stress_ratio") == std::vector<double>{0.25, 1.5});
    CHECK(data_array(b, "state") == std::vector<double>{0, 1});
    CHECK(data_array(b, "mode") == std::vector<double>{2, 3});

    // Empty damage is written as zeros; wrong size is refused.
    write_particles_vtp(pf, s, {});
    CHECK(data_array(read_file(pf), "damage") == std::vector<double>{0, 0, 0});
    CHECK_THROWS_AS(write_particles_vtp(pf, s, {0.1}), std::runtime_error);
    CHECK_THROWS_WITH(write_bonds_vtp(bf, s, {{0, 3, 0.0, 0, 0}}), Catch::Contains("bond 0"));

    // Optional independent XML check with Python's standard library, if present.
    if (std::system("python3 -c 'import xml.etree.ElementTree' >/dev/null 2>&1") == 0) {
        const std::string cmd = "python3 -c \"import sys, xml.etree.ElementTree as E; "
                                "[E.parse(f) for f in sys.argv[1:]]\" '" + pf.string() + "' '" + bf.string() + "'";
        CHECK(std::system(cmd.c_str()) == 0);
    }
}

TEST_CASE("non-finite positions are refused and nothing is written", "[output]") {
    TempDir dir("vtp_nan");
    ParticleState s = three_particles();
    s.x[1].y() = std::numeric_limits<double>::quiet_NaN();
    const fs::path pf = dir.path / "p.vtp";
    CHECK_THROWS_WITH(write_particles_vtp(pf, s, {}), Catch::Contains("particle 1"));
    CHECK_THROWS_WITH(write_bonds_vtp(dir.path / "b.vtp", s, {}), Catch::Contains("particle 1"));
    s.x[1].y() = 0.0;
    s.v[2].x() = std::numeric_limits<double>::infinity();
    CHECK_THROWS_WITH(write_particles_vtp(pf, s, {}), Catch::Contains("particle 2"));
    CHECK(dir.count() == 0);
}

TEST_CASE("pvd series lists entries in order and is valid after each add", "[output]") {
    TempDir dir("pvd");
    const fs::path pvd = dir.path / "particles.pvd";
    PvdSeries series(pvd);
    series.add(0.0, "vtp/particles_0000.vtp");
    REQUIRE(well_formed(read_file(pvd), "VTKFile"));
    series.add(1.5e-4, "vtp/particles_0001.vtp");
    series.add(3e-4, "vtp/bonds_0001.vtp", 1);

    const std::string x = read_file(pvd);
    REQUIRE(well_formed(x, "VTKFile"));
    CHECK(attribute(x, "type") == "Collection");
    const std::vector<std::string> files = {"vtp/particles_0000.vtp", "vtp/particles_0001.vtp", "vtp/bonds_0001.vtp"};
    const std::vector<double> times = {0.0, 1.5e-4, 3e-4};
    std::size_t pos = 0;
    for (std::size_t k = 0; k < files.size(); ++k) {
        pos = x.find("<DataSet", pos);
        REQUIRE(pos != std::string::npos);
        CHECK(std::stod(attribute(x, "timestep", pos)) == Approx(times[k]));
        CHECK(attribute(x, "file", pos) == files[k]);
        CHECK(attribute(x, "part", pos) == (k == 2 ? "1" : "0"));
        ++pos;
    }
    CHECK(x.find("<DataSet", pos) == std::string::npos);
    CHECK(series.entries().size() == 3);
    CHECK_THROWS_AS(series.add(std::nan(""), "x.vtp"), std::runtime_error);
    CHECK(dir.count() == 1);
}
