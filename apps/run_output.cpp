#include "apps/run_output.h"

#include "core/atomic_file.h"
#include "core/csv_table.h"

#include <omp.h>
#include <unistd.h>

#include <cstdio>
#include <map>
#include <sstream>

namespace stalk::app {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

fs::path normalise(const fs::path& p) {
    fs::path a = fs::absolute(p).lexically_normal();
    if (!a.has_filename()) a = a.parent_path();  // "out/" -> "out"
    return a;
}

std::string fmt(const char* f, double v) {
    char buf[64];
    std::snprintf(buf, sizeof buf, f, v);
    return buf;
}

const BreakMode kModes[] = {BreakMode::Compression, BreakMode::Tension, BreakMode::Shear, BreakMode::Initial};

std::map<std::string, std::size_t> breaks_by_mode(const TestRun& r) {
    std::map<std::string, std::size_t> n;
    for (BreakMode m : kModes) n[to_string(m)] = 0;
    for (const BreakEvent& b : r.breaks) ++n[to_string(b.mode)];
    return n;
}

}  // namespace

std::vector<std::pair<std::string, double>> energy_terms(const EnergyAccount& e) {
    return {{"work_in", e.work_in()},
            {"work_tools", e.work_tools},
            {"work_external", e.work_external},
            {"work_constraints", e.work_constraints},
            {"stored", e.stored()},
            {"kinetic", e.kinetic},
            {"bond_strain", e.bond_strain},
            {"contact_elastic", e.contact_elastic},
            {"gravity_potential", e.gravity_potential},
            {"initial", e.initial},
            {"dissipated", e.dissipated()},
            {"local_damping", e.local_damping},
            {"viscous_damping", e.viscous_damping},
            {"bond_damping", e.bond_damping},
            {"contact_damping", e.contact_damping},
            {"friction", e.friction},
            {"rolling_friction", e.rolling_friction},
            {"broken_bonds", e.broken_bonds},
            {"balance_error", e.balance_error()},
            {"relative_balance_error", e.relative_balance_error()}};
}

namespace {

json energy_json(const EnergyAccount& e) {
    json j = {{"unit", "J"}};
    for (const auto& [k, v] : energy_terms(e)) j[k] = v;
    return j;
}

/// Scale and unit used to print an abscissa value of the test.
struct XDisplay {
    double scale;
    const char* unit;
};
XDisplay x_display(const std::string& test) {
    if (test == "bending") return {1e3, "mm"};
    if (test == "compression") return {100, "% of D"};
    return {1e3, "ms"};
}

}  // namespace

// ---------------------------------------------------------------------------------------------

ResultsDir::ResultsDir(const fs::path& target) : target_(normalise(target)) {
    std::error_code ec;
    const std::string shown = target.string();
    if (fs::exists(target_, ec)) {
        if (!fs::is_directory(target_, ec)) throw UsageError("--out " + shown + ": exists and is not a directory");
        if (!fs::is_empty(target_, ec) && !fs::exists(target_ / "run.json", ec))
            throw UsageError("--out " + shown +
                             ": exists and is not a stalk results folder (no run.json); refusing to replace it");
    }
    fs::create_directories(target_.parent_path(), ec);
    if (ec) throw UsageError("--out " + shown + ": cannot create " + target_.parent_path().string() + " (" + ec.message() + ")");
    tmp_ = target_.parent_path() / (target_.filename().string() + ".tmp." + std::to_string(::getpid()));
    fs::remove_all(tmp_, ec);
    if (!fs::create_directory(tmp_, ec) || ec)
        throw UsageError("--out " + shown + ": cannot create " + tmp_.string() + " (" + ec.message() + ")");
}

ResultsDir::~ResultsDir() {
    if (committed_) return;
    std::error_code ec;
    fs::remove_all(tmp_, ec);
}

void ResultsDir::commit() {
    if (fs::exists(target_)) {
        const fs::path old = target_.parent_path() / (target_.filename().string() + ".old." + std::to_string(::getpid()));
        fs::remove_all(old);
        fs::rename(target_, old);
        try {
            fs::rename(tmp_, target_);
        } catch (...) {
            std::error_code ec;
            fs::rename(old, target_, ec);  // put the previous results back
            throw;
        }
        fs::remove_all(old);
    } else {
        fs::rename(tmp_, target_);
    }
    committed_ = true;
}

// ---------------------------------------------------------------------------------------------

std::string curve_x_column(const std::string& test) {
    if (test == "bending") return "displacement [m]";
    if (test == "compression") return "deflection [1]";
    return "knife_time [s]";
}

json run_json(const TestRun& r, const StudyConfig& cfg, const RunProvenance& prov, std::size_t vtk_frames) {
    const SpecimenInfo& s = r.specimen;
    const StrengthDrawReport& d = s.strengths;
    json j;
    j["program"] = {{"name", "stalk"}, {"version", STALK_VERSION}};
    j["command"] = prov.command;
    j["config_file"] = prov.config_file;
    j["test"] = r.test;
    j["seed"] = r.seed;
    j["config"] = to_json(cfg);
    j["specimen"] = {{"particles", s.particles},
                     {"sections", s.sections},
                     {"ring_bonds", s.ring_bonds},
                     {"axial_bonds", s.axial_bonds},
                     {"diagonal_bonds", s.diagonal_bonds},
                     {"bonds", s.ring_bonds + s.axial_bonds + s.diagonal_bonds},
                     {"sphere_radius_m", s.sphere_radius},
                     {"ring_radius_m", s.ring_radius},
                     {"density_kg_per_m3", s.density},
                     {"model_length_m", s.model_length},
                     {"strength_seed", s.seed},
                     {"strength_draws",
                      {{"bonds", d.bonds},
                       {"nonpositive_compressive", d.nonpositive_compressive},
                       {"nonpositive_tensile", d.nonpositive_tensile},
                       {"nonpositive_shear", d.nonpositive_shear},
                       {"broken_from_start", d.broken_from_start},
                       {"resampled", d.resampled},
                       {"clipped", d.clipped}}}};
    const std::string xcol = curve_x_column(r.test);
    j["results"] = {{"peak_force_N", r.peak_force},
                    {"peak_x", r.peak_x},
                    {"peak_x_column", xcol},
                    {"max_kinetic_ratio", r.max_kinetic_ratio},
                    {"curve_samples", r.curve.size()}};
    if (r.test == "cutting") {
        j["results"]["cutting_work_J"] = r.cutting_work;
        j["results"]["impact_speed_m_per_s"] = r.impact_speed;
    }
    j["energy"] = energy_json(r.energy);
    const Qualitative& q = r.qualitative;
    j["qualitative"] = {{"ovalisation_max", q.ovalisation_max},
                        {"ovalisation_end", q.ovalisation_end},
                        {"residual_deflection", q.residual_deflection},
                        {"residual_deflection_unit", r.test == "compression" ? "1 (fraction of D)" : "m"},
                        {"springback", q.springback},
                        {"cut_spread_m", q.cut_spread},
                        {"cut_within_d", q.cut_within_d}};
    json modes = json::object();
    for (const auto& [m, n] : breaks_by_mode(r)) modes[m] = n;
    j["breaks"] = {{"count", r.breaks.size()}, {"by_mode", modes}, {"file", "breaks.csv"}};
    j["run"] = {{"steps", r.steps},
                {"dt_s", r.dt},
                {"simulated_time_s", static_cast<double>(r.steps) * r.dt},
                {"wall_seconds", r.wall_seconds},
                {"threads", omp_get_max_threads()}};
    j["files"] = {{"curve", "curve.csv"}, {"breaks", "breaks.csv"}};
    if (vtk_frames > 0) {
        j["files"]["vtk_particles"] = "vtk/particles.pvd";
        j["files"]["vtk_bonds"] = "vtk/bonds.pvd";
    }
    return j;
}

void write_run_outputs(const fs::path& dir, const TestRun& r, const StudyConfig& cfg, const RunProvenance& prov,
                       std::size_t vtk_frames) {
    CsvTable curve;
    curve.columns = {curve_x_column(r.test), "force [N]", "branch", "time [s]", "kinetic_ratio [1]",
                     "broken_bonds [1]"};
    for (const CurveSample& c : r.curve)
        curve.add_row({c.x, c.force + 0.0 /* no "-0" */, static_cast<double>(c.branch), c.time, c.kinetic_ratio,
                       static_cast<double>(c.broken)});
    std::vector<std::string> comments = {
        "stalk " STALK_VERSION ": simulated " + r.test + " test, seed " + std::to_string(r.seed) +
            " (configuration: run.json)",
    };
    if (r.test == "bending")
        comments.push_back("displacement = anvil travel [m]; force = anvil force [N], pushing the anvil up");
    else if (r.test == "compression")
        comments.push_back("deflection = plate travel / diameter [1]; force = upper plate force [N]");
    else
        comments.push_back("knife_time = time since the start of the cut [s]; force = knife force against its motion [N]");
    comments.push_back(
        "branch 0 loading, 1 unloading; kinetic_ratio = kinetic / elastic energy; broken_bonds incl. those broken "
        "from the start");
    write_csv(dir / "curve.csv", curve, comments);

    write_file_atomically(dir / "breaks.csv", [&](std::ostream& os) {
        os << "# stalk " STALK_VERSION ": bond failures of the simulated " << r.test << " test, in time order\n"
           << "# x, y, z = bond mid-point at failure; mode = compression | tension | shear | initial (strength <= 0)\n"
           << "time [s],bond,i,j,x [m],y [m],z [m],mode,stress_ratio [1]\n";
        char buf[256];
        for (const BreakEvent& b : r.breaks) {
            std::snprintf(buf, sizeof buf, "%.10g,%u,%u,%u,%.10g,%.10g,%.10g,%s,%.10g\n", b.time, b.bond, b.i, b.j,
                          b.position.x(), b.position.y(), b.position.z(), to_string(b.mode).c_str(), b.stress_ratio);
            os << buf;
        }
    });

    const json j = run_json(r, cfg, prov, vtk_frames);
    write_file_atomically(dir / "run.json", [&](std::ostream& os) { os << j.dump(2) << '\n'; });
}

std::string run_summary(const TestRun& r, const fs::path& out) {
    const XDisplay xd = x_display(r.test);
    const SpecimenInfo& s = r.specimen;
    std::ostringstream os;
    os << "stalk simulate " << r.test << " (seed " << r.seed << "): " << s.particles << " particles, "
       << (s.ring_bonds + s.axial_bonds + s.diagonal_bonds) << " bonds (" << s.strengths.broken_from_start
       << " broken from the start)\n";
    os << "  peak force          " << fmt("%.4g", r.peak_force) << " N at " << fmt("%.4g", r.peak_x * xd.scale) << ' '
       << xd.unit << '\n';
    if (r.test == "cutting")
        os << "  cutting work        " << fmt("%.4g", r.cutting_work) << " J (impact speed "
           << fmt("%.3g", r.impact_speed) << " m/s)\n";
    const auto modes = breaks_by_mode(r);
    os << "  bonds broken        " << r.breaks.size() << " (compression " << modes.at("compression") << ", tension "
       << modes.at("tension") << ", shear " << modes.at("shear") << ", initial " << modes.at("initial") << ")\n";
    os << "  max kinetic ratio   " << fmt("%.3g", r.max_kinetic_ratio) << " (kinetic / elastic, loading, F > 5 % of peak)\n";
    os << "  energy balance      relative error " << fmt("%.2e", r.energy.relative_balance_error()) << " (work in "
       << fmt("%.4g", r.energy.work_in()) << " J, dissipated " << fmt("%.4g", r.energy.dissipated()) << " J)\n";
    os << "  steps               " << r.steps << " x dt " << fmt("%.3g", r.dt) << " s = "
       << fmt("%.4g", static_cast<double>(r.steps) * r.dt) << " s simulated\n";
    os << "  wall time           " << fmt("%.1f", r.wall_seconds) << " s\n";
    os << "  results             " << out.string() << '\n';
    return os.str();
}

}  // namespace stalk::app
