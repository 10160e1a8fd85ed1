#include "apps/report.h"
#include "apps/run_output.h"

#include "core/atomic_file.h"
#include "core/bond_strength.h"
#include "calib/diagnose.h"
#include "calib/measured_data.h"
#include "core/csv_table.h"
#include "core/timoshenko_bond.h"
#include "uq/h5_store.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <optional>
#include <iostream>
#include <sstream>
#include <stdexcept>

namespace fs = std::filesystem;
using nlohmann::json;

namespace stalk::app {

void render_plot(const fs::path& dir, const Plot& plot) {
    const fs::path script = dir / (plot.name + ".gp");
    std::ostringstream gp;
    gp << "set datafile separator whitespace\nset key top left\nset grid\n";
    gp << "set title \"" << plot.title << "\"\n";
    for (const char* term : {"pngcairo size 900,600 enhanced font 'Sans,11'", "svg size 900,600 enhanced font 'Sans,11'"}) {
        const std::string ext = std::string(term).rfind("png", 0) == 0 ? ".png" : ".svg";
        gp << "set terminal " << term << "\nset output '" << (dir / (plot.name + ext)).string() << "'\n" << plot.script << "\nunset output\n";
    }
    write_file_atomically(script, [&](std::ostream& os) { os << gp.str(); });
    const std::string cmd = "gnuplot '" + script.string() + "' 2>&1";
    FILE* p = ::popen(cmd.c_str(), "r");
    if (!p) throw std::runtime_error("cannot run gnuplot (package gnuplot-nox)");
    std::string out;
    char buf[256];
    while (std::fgets(buf, sizeof buf, p)) out += buf;
    const int rc = ::pclose(p);
    if (rc != 0) throw std::runtime_error("gnuplot failed on " + script.string() + ": " + out);
}

namespace {

std::string fmt_g(double v) {
    std::ostringstream o;
    o.precision(3);
    o << v;
    return o.str();
}


/// A path in gnuplot's single quotes. (Built by append: `"'" + std::string&&` trips GCC 12's -Wrestrict
/// false positive, GCC bug 105329.)
std::string quoted(const fs::path& p) {
    std::string q = "'";
    q.append(p.string()).append("'");
    return q;
}

json read_json(const fs::path& f) {
    std::ifstream in(f);
    if (!in) throw std::runtime_error("cannot read " + f.string());
    return json::parse(in);
}

/// Write rows of numbers as a whitespace .dat file (the data the plot shows).
void write_dat(const fs::path& f, const std::vector<std::vector<double>>& rows, const std::string& header) {
    write_file_atomically(f, [&](std::ostream& os) {
        os << "# " << header << "\n";
        os.precision(10);
        for (const auto& r : rows) {
            for (std::size_t k = 0; k < r.size(); ++k) os << (k ? " " : "") << r[k];
            os << "\n";
        }
    });
}

/// Fit plot of a best_<test>.csv (x, branch, measured, sim mean, per-seed...).
bool fit_plot(const fs::path& results_dir, const fs::path& plots, const std::string& test, const std::string& tag,
              std::vector<Plot>& out) {
    const fs::path csv = results_dir / ("best_" + test + ".csv");
    if (!fs::exists(csv)) return false;
    const CsvTable t = read_csv(csv);
    std::vector<std::vector<double>> rows;
    const bool frac = t.columns[0].find("[1]") != std::string::npos;
    for (const auto& r : t.rows) {
        std::vector<double> row = r;
        row[0] *= frac ? 100.0 : 1e3;  // % of D or mm
        rows.push_back(row);
    }
    const std::string name = "fit_" + test + tag;
    write_dat(plots / (name + ".dat"), rows, "x(" + std::string(frac ? "%" : "mm") + ") branch measured sim_mean seeds...");
    std::ostringstream s;
    s << "set xlabel '" << (frac ? "deflection [% of D]" : "anvil displacement [mm]") << "'\nset ylabel 'force [N]'\n";
    s << "plot '" << (plots / (name + ".dat")).string() << "' u 1:3 w lp pt 7 ps 0.4 lc rgb 'black' t 'measured'";
    for (std::size_t k = 4; k < t.columns.size(); ++k)
        s << ", '' u 1:" << k + 1 << " w l lc rgb '#9999cc' t '" << (k == 4 ? "seeds" : "") << "'";
    s << ", '' u 1:4 w l lw 2 lc rgb '#cc2222' t 'simulated seed mean'";
    out.push_back({name, test + ": measured against calibrated model" + tag, s.str()});
    return true;
}

Plot convergence_plot(const json& results, const fs::path& plots, const std::string& tag) {
    std::vector<std::vector<double>> rows;
    double best = INFINITY;
    for (const json& e : results.at("history")) {
        const double j = e.at("objective").get<double>();
        best = std::min(best, j);
        rows.push_back({double(e.at("index").get<int>()) + 1, j, best});
    }
    const std::string name = "convergence" + tag;
    write_dat(plots / (name + ".dat"), rows, "evaluation objective best_so_far");
    std::ostringstream s;
    s << "set logscale y\nset xlabel 'evaluation'\nset ylabel 'objective J'\n";
    s << "plot '" << (plots / (name + ".dat")).string() << "' u 1:2 w p pt 7 ps 0.6 t 'J', '' u 1:3 w l lw 2 t 'best so far'";
    return {name, "calibration convergence" + tag, s.str()};
}

/// The seed paper's Figure 1: initial strength distributions for a 500 MPa mean at each CoV.
Plot strength_distribution_plot(const fs::path& plots) {
    const std::vector<double> covs{0.0, 0.2, 0.4, 0.6, 0.8, 1.0};
    const double lo = -1000e6, hi = 2000e6, w = 25e6;
    const int nb = static_cast<int>((hi - lo) / w);
    std::vector<std::vector<double>> rows(nb, std::vector<double>(covs.size() + 1, 0.0));
    for (int b = 0; b < nb; ++b) rows[b][0] = (lo + (b + 0.5) * w) / 1e6;
    const std::size_t n = 20000;
    for (std::size_t c = 0; c < covs.size(); ++c) {
        StrengthSpec s;
        s.mean_tensile = 500e6;
        s.cov_tensile = covs[c];
        for (const BondStrength& b : draw_bond_strengths(s, 1, n)) {
            const int k = static_cast<int>((b.tensile - lo) / w);
            if (k >= 0 && k < nb) rows[k][c + 1] += 1.0 / n;
        }
    }
    write_dat(plots / "strength_distributions.dat", rows, "strength_MPa fraction_per_25MPa_bin for CoV 0 0.2 0.4 0.6 0.8 1.0 (20000 bonds, seed 1)");
    std::ostringstream s;
    s << "set xlabel 'tensile strength [MPa]'\nset ylabel 'fraction of bonds per 25 MPa'\nset xrange [-500:1600]\nset yrange [0:0.35]\n";
    s << "plot ";
    for (std::size_t c = 0; c < covs.size(); ++c)
        s << (c ? ", " : "") << "'" << (plots / "strength_distributions.dat").string() << "' u 1:" << c + 2 << " w steps lw 2 t 'CoV " << covs[c] << "'";
    return {"strength_distributions", "initial bond strengths, mean 500 MPa (seed paper, Figure 1)", s.str()};
}

/// A `simulate` folder: the curve (loading and unloading branches, broken bonds), the kinetic / elastic
/// energy ratio along it (is the run quasi-static?), and the run's numbers: results, energy account,
/// breaks by mode, the qualitative measures.
void simulate_report(const fs::path& dir, const json& run, const fs::path& plots, std::ostringstream& md, std::vector<Plot>& out) {
    const std::string test = run.at("test").get<std::string>();
    // a curve.csv that read_csv refuses (its file and line in the message) is bad input: exit 2
    const CsvTable t = [&] {
        try {
            return read_csv(dir / "curve.csv");
        } catch (const std::runtime_error& e) {
            throw std::invalid_argument(std::string(e.what()) + " (not a curve.csv of stalk simulate)");
        }
    }();
    auto col = [&](const std::string& name) {
        for (std::size_t k = 0; k < t.columns.size(); ++k)
            if (t.columns[k] == name) return k;
        throw std::invalid_argument((dir / "curve.csv").string() + ": no column \"" + name + "\" (a curve.csv of stalk simulate has " +
                                 "x, force [N], branch, time [s], kinetic_ratio [1], broken_bonds [1])");
    };
    const std::size_t cf = col("force [N]"), cb = col("branch"), ck = col("kinetic_ratio [1]"), cn = col("broken_bonds [1]");
    // x as the plots show it: bending mm of anvil travel, compression % of D, cutting ms since the cut began
    const std::string xc = t.columns.at(0);
    const bool frac = xc == "deflection [1]", knife = xc == "knife_time [s]";
    const double xs = frac ? 100.0 : 1e3;
    const std::string xlabel = frac ? "deflection [% of D]" : knife ? "time since the cut began [ms]" : "anvil displacement [mm]";
    std::vector<std::vector<double>> rows;
    for (const auto& r : t.rows) rows.push_back({r[0] * xs, r[cf], r[cb], r[ck], r[cn]});
    const std::string name = "simulate_" + test;
    const fs::path dat = plots / (name + ".dat");
    write_dat(dat, rows, "x(" + std::string(frac ? "% of D" : knife ? "ms" : "mm") + ") force_N branch kinetic_ratio broken_bonds");
    const std::string f = quoted(dat);
    std::ostringstream s;
    s << "set key below\nset xlabel '" << xlabel << "'\nset ylabel 'force [N]'\nset y2label 'broken bonds'\nset y2tics\nset ytics nomirror\n";
    s << "plot " << f << " u 1:($3==0?$2:1/0) w l lw 2 lc rgb '#cc2222' t 'force, loading', " << f
      << " u 1:($3==1?$2:1/0) w l lw 2 lc rgb '#2222cc' t 'force, unloading', " << f
      << " u 1:5 axes x1y2 w l dt 2 lc rgb '#555555' t 'broken bonds (right axis)'";
    out.push_back({name, test + ": simulated curve", s.str()});
    std::ostringstream k;
    // where the elastic energy is near zero (before the tool touches, after the specimen has broken apart)
    // the ratio runs to 1e7-1e15: those samples lie above the plot's top (run.json's max_kinetic_ratio
    // counts only samples with the force above 5 % of its peak)
    k << "set key below\nset logscale y\nset format y '10^{%T}'\nset yrange [1e-6:1e3]\nset xlabel '" << xlabel << "'\nset ylabel 'kinetic / elastic energy'\n";
    k << "plot " << f << " u 1:($4>0?$4:1/0) w l lw 2 lc rgb '#cc2222' t 'kinetic / elastic', 1 w l dt 2 lc rgb 'black' t 'kinetic = elastic'";
    out.push_back({name + "_kinetic", test + ": kinetic against elastic energy (quasi-static when well below 1)", k.str()});

    // where the bonds broke, the rind unrolled: axial position (global x, the specimen axis) against the
    // angle around it, atan2(z, y) (90 degrees = the top, where the anvil, the upper plate and the knife come
    // from); the crack pattern the seed paper compares by eye (crushed section, vertical and horizontal
    // breaks in compression, a straight or an L-shaped cut)
    std::vector<std::string> modes;  // the names breaks.csv writes, in the plot's order 0-3
    for (BreakMode m : {BreakMode::Compression, BreakMode::Tension, BreakMode::Shear, BreakMode::Initial}) modes.push_back(to_string(m));
    std::vector<std::vector<double>> brk;
    {
        const fs::path bf = dir / "breaks.csv";
        std::ifstream in(bf);
        if (!in) throw std::runtime_error("cannot read " + bf.string());
        std::string line;
        bool header = false;
        int ln = 0;
        while (std::getline(in, line)) {
            ++ln;
            if (line.empty() || line[0] == '#') continue;
            if (!header) {  // time [s],bond,i,j,x [m],y [m],z [m],mode,stress_ratio [1]
                header = true;
                continue;
            }
            if (line.back() == '\r') line.pop_back();
            const std::vector<std::string> c = split_commas(line);
            const auto m = c.size() == 9 ? std::find(modes.begin(), modes.end(), c[7]) : modes.end();
            double x = 0, y = 0, z = 0, time = 0;
            bool numbers = m != modes.end();
            try {
                if (numbers) x = std::stod(c[4]), y = std::stod(c[5]), z = std::stod(c[6]), time = std::stod(c[0]);
            } catch (const std::logic_error&) {  // std::invalid_argument, std::out_of_range
                numbers = false;
            }
            if (!numbers)
                throw std::invalid_argument(bf.string() + ":" + std::to_string(ln) + ": expected 9 fields (time, bond, i, j, x, y, z as numbers, " +
                                         "mode one of compression, tension, shear, initial, stress ratio)");
            brk.push_back({x * 1e3, std::atan2(z, y) * 180.0 / M_PI, time * 1e3, double(m - modes.begin())});
        }
    }
    const fs::path bdat = plots / (name + "_breaks.dat");
    write_dat(bdat, brk, "x_mm angle_deg(atan2(z,y)) time_ms mode(0 compression, 1 tension, 2 shear, 3 initial)");
    std::ostringstream b;
    b << "set key below\nset xlabel 'axial position x [mm]'\nset ylabel 'angle around the axis [deg] (90 = top)'\n"
         "set yrange [-180:180]\nset ytics 45\n";
    const std::string bq = quoted(bdat);
    const char* colour[] = {"#cc2222", "#2222cc", "#22aa22", "#888888"};
    const char* point[] = {"7", "5", "9", "1"};
    b << "plot ";
    for (std::size_t m = 0; m < modes.size(); ++m)
        b << (m ? ", " : "") << bq << " u 1:($4==" << m << "?$2:1/0) w p pt " << point[m] << " ps 0.8 lc rgb '" << colour[m] << "' t '"
          << modes[m] << "'";
    if (brk.empty()) b << ", 0 w l lc rgb 'white' t 'no bond broke'";
    out.push_back({name + "_breaks", test + ": where the bonds broke (the rind unrolled)", b.str()});

    const json& res = run.at("results");
    const json& rr = run.at("run");
    md << "## Simulated " << test << " test, seed " << run.at("seed").get<std::uint64_t>() << "\n\n";
    md << "| quantity | value |\n|---|---|\n";
    md << "| peak force [N] | " << fmt_g(res.at("peak_force_N").get<double>()) << " |\n";
    md << "| at " << res.at("peak_x_column").get<std::string>() << " | " << fmt_g(res.at("peak_x").get<double>()) << " |\n";
    if (res.contains("cutting_work_J")) {
        md << "| cutting work [J] | " << fmt_g(res.at("cutting_work_J").get<double>()) << " |\n";
        md << "| impact speed [m/s] | " << fmt_g(res.at("impact_speed_m_per_s").get<double>()) << " |\n";
    }
    md << "| largest kinetic / elastic energy | " << fmt_g(res.at("max_kinetic_ratio").get<double>()) << " |\n";
    md << "| steps x time step | " << rr.at("steps").get<long long>() << " x " << fmt_g(rr.at("dt_s").get<double>()) << " s = "
       << fmt_g(rr.at("simulated_time_s").get<double>()) << " s |\n";
    md << "| wall time [s] (threads) | " << fmt_g(rr.at("wall_seconds").get<double>()) << " (" << rr.at("threads").get<int>() << ") |\n";
    const json& br = run.at("breaks");
    md << "| broken bonds | " << br.at("count").get<long long>();
    for (auto it = br.at("by_mode").begin(); it != br.at("by_mode").end(); ++it) md << (it == br.at("by_mode").begin() ? " (" : ", ") << it.key() << " " << it->get<long long>();
    md << (br.at("by_mode").empty() ? "" : ")") << " |\n";
    const json& q = run.at("qualitative");
    md << "| ovalisation of the loaded section, at the largest deformation / at the end | " << fmt_g(q.at("ovalisation_max").get<double>()) << " / "
       << fmt_g(q.at("ovalisation_end").get<double>()) << " |\n";
    md << "| residual deflection [" << q.at("residual_deflection_unit").get<std::string>() << "], springback | "
       << fmt_g(q.at("residual_deflection").get<double>()) << ", " << fmt_g(q.at("springback").get<double>()) << " |\n";
    if (test == "cutting")
        md << "| cut: RMS distance of the breaks from the knife plane [m], share within one sphere diameter | "
           << fmt_g(q.at("cut_spread_m").get<double>()) << ", " << fmt_g(q.at("cut_within_d").get<double>()) << " |\n";
    md << "\n";
    md << "Energy account [J] (work in = stored + dissipated + balance error):\n\n| term | J |\n|---|---|\n";
    // in the account's order (run.json's keys are sorted); a term an older run.json lacks is left out
    const json& e = run.at("energy");
    for (const auto& term : energy_terms(EnergyAccount{})) {
        const std::string& k = term.first;
        if (e.contains(k) && e.at(k).is_number()) md << "| " << k << " | " << fmt_g(e.at(k).get<double>()) << " |\n";
    }
    md << "\n";
}

/// A `convergence` folder: its table (convergence.md) as it stands.
void convergence_report(const fs::path& dir, std::ostringstream& md) {
    std::ifstream in(dir / "convergence.md");
    if (!in) throw std::runtime_error("cannot read " + (dir / "convergence.md").string());
    md << "## Convergence of the protocols (each press test at its speed and at half of it; the cut at its time step and half of it)\n\n"
       << std::string(std::istreambuf_iterator<char>(in), {}) << "\n";
}

std::string md_to_html(const std::string& md, const std::string& title) {
    std::istringstream in(md);
    std::ostringstream h;
    h << "<!DOCTYPE html><html><head><meta charset='utf-8'><title>" << title
      << "</title><style>body{font-family:sans-serif;max-width:1000px;margin:auto}table{border-collapse:collapse}"
         "td,th{border:1px solid #999;padding:2px 6px}img{max-width:100%}</style></head><body>\n";
    std::string line;
    bool table = false;
    while (std::getline(in, line)) {
        if (line.rfind("|", 0) == 0) {
            if (line.find("---") != std::string::npos) continue;
            if (!table) h << "<table>\n", table = true;
            h << "<tr>";
            std::istringstream cells(line.substr(1));
            std::string c;
            while (std::getline(cells, c, '|')) h << "<td>" << c << "</td>";
            h << "</tr>\n";
            continue;
        }
        if (table) h << "</table>\n", table = false;
        if (line.rfind("## ", 0) == 0) h << "<h2>" << line.substr(3) << "</h2>\n";
        else if (line.rfind("# ", 0) == 0) h << "<h1>" << line.substr(2) << "</h1>\n";
        else if (line.rfind("![", 0) == 0) {
            const auto a = line.find("]("), b = line.rfind(')');
            h << "<p><img src='" << line.substr(a + 2, b - a - 2) << "' alt='" << line.substr(2, a - 2) << "'></p>\n";
        } else if (!line.empty()) h << "<p>" << line << "</p>\n";
    }
    if (table) h << "</table>\n";
    h << "</body></html>\n";
    return h.str();
}

}  // namespace

int cmd_report(const ReportArgs& a) {
    const fs::path dir = a.in;
    if (!fs::is_directory(dir)) throw std::invalid_argument("report: --in " + a.in + " must be a results folder (it is not a directory)");
    const fs::path plots = dir / "plots";
    fs::create_directories(plots);
    std::vector<Plot> list;
    std::ostringstream md;
    md << "# stalk report: " << dir.string() << "\n\n";
    bool any = false;
    if (fs::exists(dir / "results.json")) {  // calibrate
        any = true;
        const json r = read_json(dir / "results.json");
        const std::string where = (dir / "results.json").string() + ": /best/parameters";
        const ParameterSpace layout = parameter_layout(r.at("best").at("parameters"), where);
        const std::vector<double> v = parameters_from_json(r.at("best").at("parameters"), layout, where);
        md << "## Calibration at CoV " << r.at("cov").get<double>() << "\n\n";
        // one column per fitted parameter: the strengths and E in MPa, the softening as it is
        std::ostringstream head, rule, row;
        const std::vector<std::string> symbols = layout.symbols();
        for (std::size_t k = 0; k < v.size(); ++k) {
            const bool pa = symbols[k] != "softening";
            head << symbols[k] << (pa ? " [MPa]" : " [-]") << " | ";
            rule << "---|";
            row << (pa ? v[k] / 1e6 : v[k]) << " | ";
        }
        md << "| " << head.str() << "objective J | NLopt | evaluations |\n|" << rule.str() << "---|---|---|\n";
        md << "| " << row.str();
        md << r.at("best").at("objective").get<double>() << " | "
           << r.at("nlopt").at("message").get<std::string>() << " | " << r.at("evaluations").get<int>() + r.at("replayed").get<int>() << " |\n\n";
        for (const char* t : {"bending", "compression"}) fit_plot(dir, plots, t, "", list);
        list.push_back(convergence_plot(r, plots, ""));
    }
    if (fs::exists(dir / "study.json")) {  // study
        any = true;
        const json s = read_json(dir / "study.json");
        std::ifstream tin(dir / "study.md");
        md << std::string(std::istreambuf_iterator<char>(tin), {}) << "\n";
        std::vector<std::vector<double>> rows;
        for (const json& r : s.at("rows")) {
            const json& c = r.at("cutting");
            const json& b = r.at("bending");
            const json& k = r.at("compression");
            rows.push_back({r.at("cov").get<double>(), c.is_null() ? NAN : c.at("work_mean_J").get<double>(),
                            c.is_null() ? NAN : c.at("work_sd_J").get<double>(), b.is_null() ? NAN : b.at("nrmse").get<double>(),
                            k.is_null() ? NAN : k.at("nrmse").get<double>()});
            char tag[32];
            std::snprintf(tag, sizeof tag, "_cov%.2f", r.at("cov").get<double>());
            const fs::path sub = fs::path(r.at("results").get<std::string>()).parent_path();
            for (const char* t : {"bending", "compression"}) fit_plot(sub, plots, t, tag, list);
        }
        write_dat(plots / "study.dat", rows, "cov cutting_work_mean_J cutting_work_sd_J bending_nrmse compression_nrmse");
        std::ostringstream sc;
        sc << "set xlabel 'CoV'\nset ylabel 'cutting work [J]'\nset xrange [-0.1:1.1]\n";
        sc << "plot '" << (plots / "study.dat").string() << "' u 1:2:3 w yerrorbars pt 7 t 'simulated (seed mean +- sd)'";
        if (s.contains("measured_cutting_work") && !s.at("measured_cutting_work").is_null()) {
            const double mw = s.at("measured_cutting_work").at("mean_J"), sw = s.at("measured_cutting_work").at("sd_J");
            sc << ", " << mw << " w l lw 2 lc rgb 'black' t 'measured mean', " << mw - sw << " w l dt 2 lc rgb 'black' t 'measured mean +- sd', "
               << mw + sw << " w l dt 2 lc rgb 'black' t ''";
        }
        list.push_back({"study_cutting_work", "cutting work per CoV (seed paper, Figure 13)", sc.str()});
        std::ostringstream se;
        se << "set xlabel 'CoV'\nset ylabel 'NRMSE [-]'\nset xrange [-0.1:1.1]\n";
        se << "plot '" << (plots / "study.dat").string() << "' u 1:4 w lp pt 7 t 'bending', '' u 1:5 w lp pt 5 t 'compression'";
        list.push_back({"study_errors", "curve errors per CoV after recalibration", se.str()});
    }
    if (fs::exists(dir / "ensemble.h5")) {  // ensemble
        any = true;
        const StoredEnsemble st = read_ensemble_h5(dir / "ensemble.h5");
        const json inputs = json::parse(st.inputs_json);
        std::optional<MeasuredSet> meas;
        if (inputs.contains("measurements_path")) meas = load_measured_set(inputs.at("measurements_path").get<std::string>());
        md << "## Seed ensemble: " << st.result.seeds.size() << " members, CoV " << inputs.at("cov").get<double>() << "\n\n";
        for (const TestEnsemble* t : st.result.enabled()) {
            md << "| " << t->test << " | mean | sd | CI of the mean |\n|---|---|---|---|\n";
            for (const ScalarStats& v : t->scalars)
                md << "| " << v.name << " [" << v.unit << "] | " << v.mean << " | " << v.sd << " | " << v.ci_lo << " .. " << v.ci_hi << " |\n";
            md << "\n";
            if (!t->has_band) continue;
            const CurveBand& b = t->band;
            const MeasuredCurve* mc = meas ? (t->test == "bending" ? (meas->bending ? &*meas->bending : nullptr)
                                                                   : (meas->compression ? &*meas->compression : nullptr))
                                           : nullptr;
            const bool frac = t->test == "compression";
            std::vector<std::vector<double>> rows;
            for (std::size_t k = 0; k < b.grid.size(); ++k)
                rows.push_back({b.grid[k] * (frac ? 100.0 : 1e3), b.mean[k], b.quantiles.front()[k], b.quantiles.back()[k],
                                b.mean_ci_lo[k], b.mean_ci_hi[k], b.sim_pred_lo[k], b.sim_pred_hi[k],
                                mc && mc->y.size() == b.grid.size() ? mc->y[k] : NAN});
            const std::string name = "band_" + t->test;
            write_dat(plots / (name + ".dat"), rows, "x mean q_lo q_hi mean_ci_lo mean_ci_hi pred_lo pred_hi measured");
            std::ostringstream sc;
            sc << "set xlabel '" << (frac ? "deflection [% of D]" : "anvil displacement [mm]") << "'\nset ylabel 'force [N]'\n";
            const std::string f = quoted(plots / (name + ".dat"));
            sc << "plot " << f << " u 1:7:8 w filledcurves lc rgb '#ddddff' t 'simultaneous prediction band', "
               << f << " u 1:3:4 w filledcurves lc rgb '#aaaaee' t 'pointwise " << b.levels.front() * 100 << "-" << b.levels.back() * 100 << " %', "
               << f << " u 1:5:6 w filledcurves lc rgb '#cc8888' t 'CI of the mean', "
               << f << " u 1:2 w l lw 2 lc rgb '#aa0000' t 'seed mean', "
               << f << " u 1:9 w lp pt 7 ps 0.4 lc rgb 'black' t 'measured'";
            list.push_back({name, t->test + ": seed ensemble bands against the measured curve", sc.str()});
        }
    }
    if (fs::exists(dir / "diagnosis.json")) {  // diagnose
        any = true;
        const json d = read_json(dir / "diagnosis.json");
        md << "## Diagnosis: " << d.at("conclusion").get<std::string>() << "\n\n";
        md << "| test | calibrated model | error before (base model) | error after |\n|---|---|---|---|\n";
        const json& eb = d.at("initial").at("errors");
        const json& ea = d.at("final").at("errors");
        const json& ec = d.contains("calibrated") ? d.at("calibrated").at("errors") : eb;
        auto cell = [](const json& e) {
            std::ostringstream c;
            c << e.at("error").get<double>() << " +- " << e.at("error_se").get<double>();
            return c.str();
        };
        for (auto it = eb.begin(); it != eb.end(); ++it)
            md << "| " << it.key() << " | " << cell(ec.at(it.key())) << " | " << cell(*it) << " | " << cell(ea.at(it.key())) << " |\n";
        md << "\n";
        if (d.contains("noise") && d.at("noise").contains("tests")) {  // since session 20
            md << "Evidence per test (rows, and what they are worth as independent rows under the noise covariance):";
            const char* sep = " ";
            for (auto it = d.at("noise").at("tests").begin(); it != d.at("noise").at("tests").end(); ++it) {
                md << sep << it.key() << " " << it->at("rows").get<int>() << " (" << fmt_g(it->at("effective_rows").get<double>()) << ")";
                sep = ", ";
            }
            md << ".\n\n";
        }
        int round = 0;
        for (const json& r : d.at("rounds")) {
            // an attempt after a refusal (diagnosis.fallback_candidates) shares its round's screening
            const int attempt = r.value("attempt", 1);
            round = attempt > 1 ? round : r.value("round", round + 1);
            if (attempt > 1) {
                md << "Round " << round << ", attempt " << attempt << " (the choice before was refused): chose "
                   << r.at("chosen").get<std::string>() << ", the next significant candidate of the table above\n\n";
            } else {
                md << "Round " << round << (r.at("chosen").get<std::string>().empty() ? ": nothing significant" : ": chose " + r.at("chosen").get<std::string>())
                   << (r.value("structure_driven", false) ? " (no score significant; the remainder was, p " + fmt_g(r.at("remainder_p").get<double>()) + ")" : std::string())
                   << "\n\n| rank | effect | score t | p | p family-wise | unabsorbed | detectable from | profile: best size, chi2 removed |\n|---|---|---|---|---|---|---|---|\n";
                for (const json& c : r.at("candidates")) {
                    md << "| " << c.at("rank").get<int>() << " | " << c.at("effect").get<std::string>() << " | " << c.at("score_t").get<double>()
                       << " | " << c.at("p").get<double>() << " | " << c.at("p_adjusted").get<double>() << " | " << c.at("unabsorbed").get<double>() << " | ";
                    if (c.contains("detection_limit") && c.at("detection_limit").is_number())
                        md << c.at("detection_limit").get<double>() << " " << c.at("unit").get<std::string>()
                           << (c.value("detectable_in_bounds", true) ? "" : " (beyond its bounds)")
                           << (c.value("sensitivity_resolved", true) ? "" : " (sensitivity unresolved)");
                    else
                        md << "-";
                    md << " | ";
                    if (c.contains("profile_gamma") && c.at("profile_gain").is_number())
                        md << c.at("profile_gamma").get<double>() << " " << c.at("unit").get<std::string>() << ", " << c.at("profile_gain").get<double>();
                    md << " |\n";
                }
                md << "\n";
            }
            if (r.contains("look_alikes") && !r.at("look_alikes").empty()) {
                std::vector<std::pair<std::string, double>> la;
                for (const json& a : r.at("look_alikes")) la.emplace_back(a.at("effect").get<std::string>(), a.at("correlation").get<double>());
                md << look_alike_note(r.at("chosen").get<std::string>(), la) << ".\n\n";
            }
            if (r.contains("delta_bic")) {
                const bool held = !r.contains("holdout") || r.at("holdout").at("passed").get<bool>();
                md << "Refit" << (r.value("split_start", false) ? " (the split start won: earlier effects halved, this one doubled)" : "")
                   << ": delta BIC " << r.at("delta_bic").get<double>()
                   << (r.value("reference", "before") == "base_refitted" ? " against the refitted point without it" : "")
                   << (r.at("confirmed").get<bool>()        ? " (confirmed)"
                       : !r.value("error_improved", true)
                           ? (!(r.contains("error_gain") && r.at("error_gain").is_number() && r.at("error_gain").get<double>() >= 0)
                                  ? " (not confirmed: the geometric mean of the errors of the tests it acts on rises)"
                                  : " (not confirmed: the geometric mean of the errors of the tests it acts on falls by less than min_error_gain x its standard error)")
                       : !(r.at("delta_bic").get<double>() < 0) ? " (not confirmed: BIC)"
                       : !held                                   ? " (not confirmed: the gain does not hold on the held-out seeds)"
                                                                : " (not confirmed: the fitted size is not resolved)");
                if (r.contains("holdout")) {
                    const json& h = r.at("holdout");
                    if (h.value("failed", false) || !h.at("delta_bic").is_number())
                        md << "; the held-out run failed";
                    else
                        md << "; on the held-out seeds chi2 " << h.at("chi2_reference").get<double>() << " -> "
                           << h.at("chi2_after").get<double>() << ", delta BIC " << h.at("delta_bic").get<double>();
                }
                md << "\n\n";
            }
        }
        for (const fs::path& png : {dir / "plots" / "diagnosis_residual_bending.png", dir / "plots" / "diagnosis_overlay_bending.png",
                                    dir / "plots" / "diagnosis_residual_compression.png", dir / "plots" / "diagnosis_overlay_compression.png"})
            if (fs::exists(png)) md << "![" << png.stem().string() << "](plots/" << png.filename().string() << ")\n\n";
    }
    if (fs::exists(dir / "curve.csv") && fs::exists(dir / "run.json")) {  // simulate
        const json run = read_json(dir / "run.json");
        if (run.contains("test")) {
            any = true;
            try {
                simulate_report(dir, run, plots, md, list);
            } catch (const json::exception& e) {  // a key of run.json missing or of the wrong type
                throw std::invalid_argument((dir / "run.json").string() + ": not a run.json of stalk simulate (" + e.what() + ")");
            }
        }
    }
    if (fs::exists(dir / "convergence.json")) {  // convergence
        any = true;
        convergence_report(dir, md);
    }
    if (!any)
        throw std::invalid_argument("report: " + a.in +
                                    " holds no results.json, study.json, ensemble.h5, diagnosis.json, convergence.json or "
                                    "curve.csv with run.json (simulate)");
    list.push_back(strength_distribution_plot(plots));
    for (const Plot& p : list) {
        render_plot(plots, p);
        md << "## " << p.title << "\n\n![" << p.title << "](plots/" << p.name << ".png)\n\n";
    }
    const std::string text = md.str();
    write_file_atomically(dir / "report.md", [&](std::ostream& os) { os << text; });
    write_file_atomically(dir / "report.html", [&](std::ostream& os) { os << md_to_html(text, "stalk report"); });
    if (!a.quiet) std::cout << "wrote " << (dir / "report.md").string() << ", " << (dir / "report.html").string() << " and "
                            << list.size() << " plots (PNG + SVG) in " << plots.string() << "\n";
    return 0;
}

}  // namespace stalk::app
