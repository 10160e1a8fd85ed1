#include "calib/synthetic.h"

#include "calib/effects.h"
#include "calib/measured_specimens.h"
#include "core/atomic_file.h"

#include <gsl/gsl_randist.h>
#include <gsl/gsl_rng.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>

namespace stalk {

void validate(const SyntheticSpec& s) {
    auto bad = [](const std::string& f, const std::string& rule) { throw std::invalid_argument("synthetic." + f + " must " + rule); };
    if (s.params.size() < 3 || s.params.size() > 4) bad("params", "hold S_C, S_T, S_S [, E]");
    for (double p : s.params)
        if (!(p > 0 && std::isfinite(p))) bad("params", "be > 0 and finite");
    if (!(s.cov >= 0 && s.cov <= 1)) bad("cov", "lie in [0, 1]");
    if (s.seeds.size() < 2) bad("seeds", "hold at least 2 specimen seeds (the spread needs them)");
    if (!(s.noise >= 0 && s.noise < 1)) bad("noise", "lie in [0, 1)");
    if (!(s.bending_travel > 0 && s.bending_dx > 0 && s.bending_dx < s.bending_travel)) bad("bending_dx", "lie in (0, bending_travel)");
    if (!(s.compression_deflection > 0 && s.compression_deflection <= 0.9 && s.compression_dx > 0 &&
          s.compression_dx < s.compression_deflection))
        bad("compression_dx", "lie in (0, compression_deflection) with compression_deflection in (0, 0.9]");
    if (!(s.bending || s.compression || s.cutting)) bad("tests", "enable at least one test");
    for (const auto& [name, g] : s.effects) (void)effect_info(name);
}

MeasuredSet make_synthetic_set(const LabSetup& lab_in, const SyntheticSpec& s) {
    validate(s);
    LabSetup lab = lab_in;
    for (const auto& [name, g] : s.effects) apply_effect(lab, name, g);
    lab.bending.end_displacement = s.bending_travel;  // recorded travel (a seating toe included)
    lab.bending.unload = false;
    lab.compression.end_deflection = s.compression_deflection;
    lab.compression.unload = false;
    const ModelRuns runs = run_model(lab, material_at(lab, s.params, s.cov), s.seeds, s.bending, s.compression, s.cutting);
    if (!runs.failure.empty()) throw std::runtime_error("synthetic data: " + runs.failure);
    gsl_rng* rng = gsl_rng_alloc(gsl_rng_mt19937);
    gsl_rng_set(rng, static_cast<unsigned long>(s.noise_seed));
    const double nd = static_cast<double>(s.seeds.size());
    MeasuredSet m;
    m.name = s.name;
    m.specimen.diameter_m = lab.specimen.diameter;
    m.specimen.length_m = lab.specimen.length;
    m.specimen.mass_kg = lab.specimen.mass;
    m.specimen.moisture_fraction = lab.specimen.moisture;
    m.specimen.n_specimens = static_cast<int>(s.seeds.size());
    auto make = [&](const std::vector<TestRun>& rs, const std::string& test, double x_end, double dx) {
        MeasuredCurve c;
        c.test = test;
        c.x_quantity = test == "bending" ? "displacement" : "deflection";
        c.y_quantity = "force";
        c.x_unit = test == "compression" ? "1" : "m";
        Curve grid;
        const int n = static_cast<int>(std::floor(x_end / dx + 1e-9));
        for (int k = 1; k <= n; ++k) grid.x.push_back(k * dx);
        grid.force.assign(grid.x.size(), 0.0);
        std::vector<std::vector<double>> per;
        for (const TestRun& r : rs) per.push_back(resample(to_curve(r), grid));
        std::vector<double> mean(grid.x.size(), 0.0), sd(grid.x.size(), 0.0);
        for (std::size_t k = 0; k < grid.x.size(); ++k) {
            for (const auto& p : per) mean[k] += p[k] / nd;
            for (const auto& p : per) sd[k] += (p[k] - mean[k]) * (p[k] - mean[k]) / (nd - 1);
        }
        double peak = 0;
        for (double v : mean) peak = std::max(peak, std::abs(v));
        const double se = s.noise * peak;
        const std::vector<std::string> comments{
            "SYNTHETIC data made by the stalk toolkit (make-synthetic), not laboratory data",
            s.specimen_curves ? "force = one simulated specimen plus its measurement noise"
                              : "force = mean over " + std::to_string(s.seeds.size()) +
                                    " simulated specimens plus measurement noise; force_sd = spread across specimens"};
        if (s.specimen_curves) {
            std::vector<MeasuredCurve> specs;
            for (std::size_t j = 0; j < per.size(); ++j) {
                MeasuredCurve sp = c;
                sp.x = grid.x;
                for (std::size_t k = 0; k < grid.x.size(); ++k)
                    sp.y.push_back(per[j][k] + (se > 0 ? gsl_ran_gaussian(rng, std::sqrt(nd) * se) : 0.0));
                sp.metadata["comments"] = comments;
                specs.push_back(std::move(sp));
            }
            MeasuredCurve mc = mean_of_specimens(specs, dx);
            mc.metadata["comments"] = nlohmann::json::array(
                {comments[0], "force = mean of the " + std::to_string(specs.size()) + " specimen curves; force_sd = their spread"});
            return mc;
        }
        for (std::size_t k = 0; k < grid.x.size(); ++k) {
            c.x.push_back(grid.x[k]);
            c.y.push_back(mean[k] + (se > 0 ? gsl_ran_gaussian(rng, se) : 0.0));
            c.y_sd.push_back(std::sqrt(sd[k] + nd * se * se));
        }
        c.metadata["comments"] = comments;
        return c;
    };
    if (s.bending) m.bending = make(runs.bending, "bending", s.bending_travel, s.bending_dx);
    if (s.compression) m.compression = make(runs.compression, "compression", s.compression_deflection, s.compression_dx);
    if (s.cutting) {
        double w = 0, v = 0;
        for (const TestRun& r : runs.cutting) w += r.cutting_work / nd;
        for (const TestRun& r : runs.cutting) v += (r.cutting_work - w) * (r.cutting_work - w) / (nd - 1);
        const double se = s.noise * std::abs(w);
        m.cutting_work = MeasuredScalar{"cutting", "cutting_work", "J", w + (se > 0 ? gsl_ran_gaussian(rng, se) : 0.0),
                                        std::sqrt(v + nd * se * se), static_cast<int>(s.seeds.size())};
    }
    gsl_rng_free(rng);
    return m;
}

nlohmann::json synthetic_truth(const SyntheticSpec& s) {
    nlohmann::json eff = nlohmann::json::array();
    for (const auto& [name, g] : s.effects) eff.push_back({{"effect", name}, {"gamma", g}, {"unit", effect_info(name).unit}});
    return {{"params_Pa", s.params},
            {"cov", s.cov},
            {"hidden_effects", eff},
            {"specimen_seeds", s.seeds},
            {"noise_fraction", s.noise},
            {"noise_seed", s.noise_seed},
            {"bending_travel_m", s.bending_travel},
            {"bending_dx_m", s.bending_dx},
            {"compression_deflection", s.compression_deflection},
            {"compression_dx", s.compression_dx},
            {"specimen_curves", s.specimen_curves}};
}

void write_measured_set(const std::filesystem::path& dir, const MeasuredSet& m, const std::string& description,
                        const std::string& provenance) {
    std::filesystem::create_directories(dir);
    nlohmann::json tests = nlohmann::json::object();
    for (const auto& [name, c] : {std::pair{"bending", &m.bending}, std::pair{"compression", &m.compression}}) {
        if (!*c) continue;
        const MeasuredCurve& mc = **c;
        const std::string test = name, xq = test == "bending" ? "displacement" : "deflection";
        nlohmann::json entry;
        double estimate = -1;  // the length the loader estimates from the specimen files itself
        if (mc.specimens.empty()) {
            write_curve_csv(dir / (test + ".csv"), mc);
            entry = {{"file", test + ".csv"}, {"columns", {xq, "force", "force_sd"}}, {"reconstruction", true}};
        } else {
            // one file per specimen, and the grid their mean was taken on
            std::filesystem::create_directories(dir / "specimens");
            nlohmann::json files = nlohmann::json::array();
            for (std::size_t k = 0; k < mc.specimens.size(); ++k) {
                char rel[64];
                std::snprintf(rel, sizeof rel, "specimens/%s_%02zu.csv", test.c_str(), k + 1);
                write_curve_csv(dir / rel, mc.specimens[k]);
                files.push_back(rel);
            }
            entry = {{"specimens", files}, {"columns", {xq, "force"}}, {"reconstruction", true}};
            // (mean_of_specimens records both; a curve assembled otherwise may lack them)
            const nlohmann::json& meta = mc.metadata;
            const nlohmann::json* spec = meta.is_object() && meta.contains("specimens") ? &meta.at("specimens") : nullptr;
            if (spec && spec->contains("grid_step"))
                entry["grid_step"] = {{"value", spec->at("grid_step")}, {"unit", mc.x_unit}};
            if (spec && spec->contains("sd_window")) entry["sd_window"] = spec->at("sd_window");
            const nlohmann::json::json_pointer est("/sd_correlation_length_estimate/value");
            if (spec && spec->contains(est) && spec->at(est).is_number()) estimate = spec->at(est).get<double>();
        }
        // a stated correlation of the scatter, in the abscissa's SI unit (m or 1), unless the files give it
        if (mc.sd_correlation_length > 0 && mc.sd_correlation_length != estimate)
            entry["sd_correlation_length"] = {{"value", mc.sd_correlation_length}, {"unit", mc.x_unit}};
        tests[test] = entry;
    }
    if (m.cutting_work)
        tests["cutting"] = {{"quantity", "cutting_work"}, {"mean", m.cutting_work->mean}, {"sd", m.cutting_work->sd},
                            {"unit", "J"}, {"n_specimens", m.cutting_work->n_specimens}, {"reconstruction", true}};
    const nlohmann::json j = {
        {"format", "stalk-measured-set/1"},
        {"name", m.name},
        {"description", description},
        {"specimen", {{"diameter", {{"value", m.specimen.diameter_m * 1e3}, {"unit", "mm"}}},
                      {"length", {{"value", m.specimen.length_m * 1e3}, {"unit", "mm"}}},
                      {"mass", {{"value", m.specimen.mass_kg * 1e3}, {"unit", "g"}}},
                      {"moisture", {{"value", m.specimen.moisture_fraction * 100}, {"unit", "%"}}},
                      {"n_specimens", m.specimen.n_specimens}}},
        {"tests", tests},
        {"provenance", {{"all", provenance}}}};
    write_file_atomically(dir / "set.json", [&](std::ostream& os) { os << j.dump(2) << '\n'; });
}

}  // namespace stalk
