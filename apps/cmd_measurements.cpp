// stalk measurements: load a measured set, check it, and say what it holds (per test: rows, range,
// specimens, scatter, its correlation along the curve and what the rows are worth as independent
// evidence), before a calibration or diagnosis spends half an hour on it.
#include "apps/commands.h"
#include "calib/diagnose.h"
#include "calib/measured_data.h"
#include "calib/measured_specimens.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>

namespace stalk::app {

namespace {

using nlohmann::json;

// the correlation matrix exp(-|dx| / l) of a curve's rows within each branch (identity for l = 0)
Eigen::MatrixXd curve_correlation(const MeasuredCurve& c) {
    const Eigen::Index m = static_cast<Eigen::Index>(c.x.size());
    Eigen::MatrixXd R = Eigen::MatrixXd::Identity(m, m);
    if (!(c.sd_correlation_length > 0)) return R;
    for (Eigen::Index i = 0; i < m; ++i)
        for (Eigen::Index j = i + 1; j < m; ++j) {
            const std::size_t a = static_cast<std::size_t>(i), b = static_cast<std::size_t>(j);
            if (!c.branch.empty() && c.branch[a] != c.branch[b]) continue;
            R(i, j) = R(j, i) = std::exp(-std::abs(c.x[b] - c.x[a]) / c.sd_correlation_length);
        }
    return R;
}

json describe(const MeasuredCurve& c, int n_set) {
    const std::size_t m = c.x.size();
    double peak = 0, sd_lo = INFINITY, sd_hi = 0;
    for (double y : c.y) peak = std::max(peak, std::abs(y));
    for (std::size_t i = 0; i < c.y_sd.size(); ++i)
        if (std::abs(c.y[i]) > 0.05 * peak) {  // the sd relative to the force where the force is not near zero
            sd_lo = std::min(sd_lo, c.y_sd[i] / std::abs(c.y[i]));
            sd_hi = std::max(sd_hi, c.y_sd[i] / std::abs(c.y[i]));
        }
    std::size_t unloading = 0;
    for (int b : c.branch) unloading += b == 1;
    json j = {{"rows", m},
              {"loading_rows", m - unloading},
              {"unloading_rows", unloading},
              {"x_unit", c.x_unit},
              {"x_min", *std::min_element(c.x.begin(), c.x.end())},
              {"x_max", *std::max_element(c.x.begin(), c.x.end())},
              {"peak_force_N", peak},
              {"n_specimens", c.n_specimens > 0 ? c.n_specimens : n_set},
              {"n_specimens_from", c.n_specimens > 0 ? "specimen files" : "/specimen/n_specimens"},
              {"has_sd", !c.y_sd.empty()},
              {"sd_correlation_length", c.sd_correlation_length},
              {"effective_rows", effective_rows(curve_correlation(c))}};
    if (!c.y_sd.empty() && sd_hi > 0) j["sd_relative"] = {{"min", sd_lo}, {"max", sd_hi}};
    if (c.metadata.contains("specimens")) {
        const json& s = c.metadata["specimens"];
        const bool stated = states_correlation_length(c);
        j["specimens"] = {{"files", s["files"]}, {"grid_step", s["grid_step"]},
                          {"sd_correlation_length_estimate", s["sd_correlation_length_estimate"]},
                          {"length_used", stated ? "stated in set.json"
                                                 : "estimated from the specimen files; diagnose estimates the length of the part "
                                                   "the model's seed scatter leaves from them"}};
    } else {
        j["length_used"] = c.sd_correlation_length > 0 ? "stated in set.json" : "none (independent rows)";
    }
    return j;
}

}  // namespace

std::string length_text(double l, const std::string& unit) {
    char b[64];
    if (unit == "m") std::snprintf(b, sizeof b, "%.3g mm", l * 1e3);
    else std::snprintf(b, sizeof b, "%.3g %% of D", l * 100);
    return b;
}

int cmd_measurements(const MeasurementsArgs& a) {
    const MeasuredSet s = load_measured_set(a.in);
    json out = {{"set", s.name}, {"folder", a.in},
                {"specimen", {{"diameter_m", s.specimen.diameter_m}, {"length_m", s.specimen.length_m},
                              {"mass_kg", s.specimen.mass_kg}, {"moisture_fraction", s.specimen.moisture_fraction},
                              {"n_specimens", s.specimen.n_specimens}}},
                {"tests", json::object()}};
    for (const auto& [name, c] : {std::pair{"bending", &s.bending}, std::pair{"compression", &s.compression}})
        if (*c) out["tests"][name] = describe(**c, s.specimen.n_specimens);
    if (s.cutting_work)
        out["tests"]["cutting"] = {{"quantity", s.cutting_work->quantity}, {"mean_J", s.cutting_work->mean},
                                   {"sd_J", s.cutting_work->sd}, {"n_specimens", s.cutting_work->n_specimens}};
    if (a.quiet) return 0;
    if (a.json) {
        std::cout << out.dump(2) << '\n';
        return 0;
    }
    std::printf("measured set '%s' (%s): D %.4g mm, L %.4g mm, m %.4g g, %d specimens\n", s.name.c_str(), a.in.c_str(),
                s.specimen.diameter_m * 1e3, s.specimen.length_m * 1e3, s.specimen.mass_kg * 1e3, s.specimen.n_specimens);
    for (const auto& [name, t] : out["tests"].items()) {
        if (name == "cutting") {
            std::printf("  cutting      work %.4g +- %.3g J (n = %d)\n", t["mean_J"].get<double>(), t["sd_J"].get<double>(),
                        t["n_specimens"].get<int>());
            continue;
        }
        const std::string unit = t["x_unit"];
        const double scale = unit == "m" ? 1e3 : 100;
        std::printf("  %-12s %zu rows (%zu unloading) over %.4g-%.4g %s, peak %.4g N, n = %d (%s)\n", name.c_str(),
                    t["rows"].get<std::size_t>(), t["unloading_rows"].get<std::size_t>(), t["x_min"].get<double>() * scale,
                    t["x_max"].get<double>() * scale, unit == "m" ? "mm" : "% of D", t["peak_force_N"].get<double>(),
                    t["n_specimens"].get<int>(), t["n_specimens_from"].get<std::string>().c_str());
        if (t.contains("sd_relative"))
            std::printf("               sd %.3g-%.3g %% of the force (where it exceeds 5 %% of the peak)\n",
                        t["sd_relative"]["min"].get<double>() * 100, t["sd_relative"]["max"].get<double>() * 100);
        else if (!t["has_sd"].get<bool>())
            std::printf("               no sd column: the residual loop can only use its noise floor\n");
        const double l = t["sd_correlation_length"];
        const std::string used = t.contains("specimens") ? t["specimens"]["length_used"] : t["length_used"];
        std::printf("               scatter correlation length %s (%s): with this scatter alone the rows are worth %.1f independent ones\n",
                    l > 0 ? length_text(l, unit).c_str() : "0", used.c_str(), t["effective_rows"].get<double>());
        if (t.contains("specimens")) {
            const json& e = t["specimens"]["sd_correlation_length_estimate"];
            if (e["value"].is_number())
                std::printf("               from %zu specimen files on a %s grid: estimate %s%s, %ld point pairs\n",
                            t["specimens"]["files"].size(), length_text(t["specimens"]["grid_step"].get<double>(), unit).c_str(),
                            length_text(e["value"].get<double>(), unit).c_str(),
                            e["reached"].get<bool>() ? "" : " (a lower bound: the correlation never fell to 1/e)",
                            e["pairs"].get<long>());
        }
    }
    return 0;
}

}  // namespace stalk::app
