// calibrate / study / convergence: the NLopt recalibration of the mean bond strengths per CoV.
//
// Output of `calibrate --out DIR` (schema apps/schemas/calibration-results.schema.json):
//   DIR/history.jsonl     every evaluation, one JSON line each, fsynced as it is made (--resume reads it;
//                         --replay FILE starts it with FILE's evaluations made with the same inputs)
//   DIR/results.json      summary: inputs, seeds, version, best parameters, per-test errors, NLopt code,
//                         evaluation count, wall time, full history (written atomically at the end)
//   DIR/best_<test>.csv   measured curve and the best fit's seed-mean and per-seed curves on its grid
//   DIR/best_cutting.csv  per-seed cutting work of the best fit
//   DIR/vtk/<test>/       VTK series of the best fit, first seed
#include "apps/commands.h"
#include "apps/config.h"
#include "apps/run_output.h"
#include "calib/cov_study.h"
#include "calib/convergence.h"
#include "core/atomic_file.h"
#include "core/csv_table.h"

#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>

namespace fs = std::filesystem;
using nlohmann::json;

namespace stalk::app {

std::atomic<bool> g_stop_requested{false};

LabSetup program_lab(const StudyConfig& cfg) {
    LabSetup lab = lab_setup(cfg);
    lab.run.cancel = &g_stop_requested;
    return lab;
}

json read_calibration_results(const std::string& from, fs::path& file) {
    file = fs::is_directory(from) ? fs::path(from) / "results.json" : fs::path(from);
    std::ifstream in(file);
    if (!in) throw UsageError("--from " + from + ": cannot read " + file.string() + " (a calibration results folder or its results.json)");
    json r;
    try {
        r = json::parse(in);
    } catch (const json::exception& e) {
        throw UsageError(file.string() + ": not valid JSON (" + e.what() + ")");
    }
    if (r.value("schema_version", "") != "stalk-calibration-results/1")
        throw UsageError(file.string() + ": /schema_version must be \"stalk-calibration-results/1\"");
    return r;
}

/// What an evaluation at a given theta depends on, for the history's fingerprint (EvaluationLog): the
/// configuration less what only steers the search (algorithms, budgets, tolerances, NLopt seed, the CoV
/// list), the diagnosis section, the measurements' path and the configured strengths and CoVs (theta and
/// `cov` replace them), plus the measured data themselves and the CoV. A resumed run whose fixed settings
/// or data changed then runs its evaluations again instead of replaying stale ones.
json evaluation_inputs(const StudyConfig& cfg, const MeasuredSet& meas, double cov) {
    json j = to_json(cfg);
    for (const char* k : {"covs", "global_algorithm", "global_evaluations", "local_algorithm", "local_evaluations",
                          "xtol_rel", "ftol_rel", "nlopt_seed"})
        j["calibration"].erase(k);
    for (const char* k : {"mean_compressive_Pa", "mean_tensile_Pa", "mean_shear_Pa", "cov_compressive", "cov_tensile", "cov_shear"})
        j["material"]["strength"].erase(k);
    j.erase("diagnosis");
    j.erase("measurements");
    auto curve = [](const std::optional<MeasuredCurve>& c) {
        return c ? json{{"x", c->x}, {"x_unit", c->x_unit}, {"y", c->y}, {"y_sd", c->y_sd}, {"branch", c->branch}} : json(nullptr);
    };
    j["data"] = {{"diameter_m", meas.specimen.diameter_m}, {"length_m", meas.specimen.length_m},
                 {"mass_kg", meas.specimen.mass_kg}, {"n_specimens", meas.specimen.n_specimens},
                 {"bending", curve(meas.bending)}, {"compression", curve(meas.compression)},
                 {"cutting", meas.cutting_work ? json{{"mean", meas.cutting_work->mean}, {"sd", meas.cutting_work->sd},
                                                      {"n", meas.cutting_work->n_specimens}}
                                               : json(nullptr)}};
    j["cov"] = cov;
    return j;
}

std::size_t replay_into(EvaluationLog& log, const std::string& file) {
    const std::size_t stale0 = log.stale(), unverified0 = log.unverified();
    const std::size_t n = log.import(file);
    std::fprintf(stderr, "replay: %zu evaluations of %s copied into %s", n, file.c_str(), log.path().c_str());
    if (log.stale() > stale0) std::fprintf(stderr, "; %zu made with another configuration, data or CoV left out", log.stale() - stale0);
    if (log.unverified() > unverified0)
        std::fprintf(stderr, "; %zu without an inputs fingerprint copied unchecked", log.unverified() - unverified0);
    std::fprintf(stderr, "\n");
    return n;
}

namespace {

constexpr const char* kSchemaVersion = "stalk-calibration-results/1";

MeasuredSet measured_for(const CalibrateArgs& a, const StudyConfig& cfg) {
    return load_measured_set(a.measurements.empty() ? fs::path(cfg.measurements) : fs::path(a.measurements));
}

std::string hms(double s) {
    char b[32];
    const int t = static_cast<int>(s + 0.5);
    std::snprintf(b, sizeof b, "%dm%02ds", t / 60, t % 60);
    return b;
}

/// One progress line per evaluation.
auto progress_printer(bool quiet, double cov, int budget) {
    const auto t0 = std::chrono::steady_clock::now();
    return [quiet, cov, budget, t0](const Evaluation& e, const Evaluation& best, int count) {
        if (quiet) return;
        const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        const double left = count > 0 ? el / count * std::max(0, budget - count) : 0.0;
        std::fprintf(stderr, "[CoV %.2f eval %3d/%d%s] J %-9.4g best %-9.4g | bend %.3f comp %.3f cut %.3f | %s elapsed, <= %s left%s\n",
                     cov, count, budget, e.from_cache ? " cached" : "", e.objective, best.objective, e.bending.error,
                     e.compression.error, e.cutting.error, hms(el).c_str(), hms(left).c_str(),
                     e.status == "ok" ? "" : (" | " + e.status).c_str());
        std::fflush(stderr);
    };
}

json outcome_summary(const TestOutcome& t) {
    if (!t.enabled) return nullptr;
    return {{"error", t.error},       {"nrmse", t.curve.nrmse},    {"peak_rel", t.curve.peak},
            {"x_at_peak_rel", t.curve.x_at_peak}, {"area_rel", t.curve.area}, {"drops", t.curve.drops},
            {"tv_ratio", t.curve.tv_ratio}, {"work_mean_J", t.work_mean}, {"work_sd_J", t.work_sd}};
}

json results_json(const CalibrationResult& r, const StudyConfig& cfg, const MeasuredSet& meas, double cov,
                  const CalibrateArgs& a, const LabSetup& aligned) {
    json hist = json::array();
    for (const Evaluation& e : r.history) hist.push_back(to_json(e));
    const Evaluation& b = r.best;
    const json best = parameters_json(cfg.calibration.space, b.params);
    return {{"schema_version", kSchemaVersion},
            {"program_version", STALK_VERSION},
            {"command", a.command},
            {"cov", cov},
            {"inputs", {{"config", to_json(cfg)},
                        {"config_file", a.config},
                        {"measurements", {{"name", meas.name}, {"path", a.measurements.empty() ? cfg.measurements : a.measurements}}},
                        {"aligned_protocols", {{"bending_end_displacement_m", aligned.bending.end_displacement},
                                               {"bending_unload", aligned.bending.unload},
                                               {"compression_end_deflection", aligned.compression.end_deflection},
                                               {"compression_unload", aligned.compression.unload}}}}},
            {"seeds", cfg.calibration.objective.seeds},
            {"nlopt_seed", cfg.calibration.optimiser.nlopt_seed},
            {"best", {{"parameters", best}, {"objective", b.objective}, {"status", b.status},
                      {"bending", outcome_summary(b.bending)}, {"compression", outcome_summary(b.compression)},
                      {"cutting", outcome_summary(b.cutting)}}},
            // the search's start (since session 20): the configured values, clamped into the bounds (which clamped)
            {"start", {{"parameters", r.start.size() == cfg.calibration.space.size() ? parameters_json(cfg.calibration.space, r.start) : json(nullptr)},
                       {"clamped", r.start_clamped}}},
            {"nlopt", {{"code", r.nlopt_code}, {"message", r.nlopt_message},
                       {"global_algorithm", cfg.calibration.optimiser.global_algorithm},
                       {"local_algorithm", cfg.calibration.optimiser.local_algorithm}}},
            {"interrupted", r.interrupted},
            {"evaluations", r.evaluations},
            {"replayed", r.replayed},
            {"wall_seconds", r.wall_seconds},
            {"history", hist}};
}

/// Best-fit curves (measured grid, seed mean and per-seed) and VTK series of the first seed.
void write_best_fit(const fs::path& dir, const LabSetup& lab, const MeasuredSet& meas, const MaterialSpec& mat,
                    const std::vector<std::uint64_t>& seeds) {
    const ModelRuns runs = run_model(lab, mat, seeds, meas.bending.has_value(), meas.compression.has_value(),
                                     meas.cutting_work.has_value());
    auto curve_csv = [&](const std::string& test, const std::vector<TestRun>& rs, const MeasuredCurve& m) {
        CsvTable t;
        t.columns = {m.x_unit == "1" ? "x [1]" : "x [m]", "branch", "measured_force [N]", "sim_mean_force [N]"};
        for (std::uint64_t s : seeds) t.columns.push_back("sim_seed_" + std::to_string(s) + " [N]");
        Curve grid;
        grid.x = m.x;
        grid.branch = m.branch;
        if (test == "compression" && m.x_unit == "m")
            for (double& x : grid.x) x /= lab.specimen.diameter;
        std::vector<std::vector<double>> per;
        for (const TestRun& r : rs) per.push_back(resample(to_curve(r), grid));
        for (std::size_t k = 0; k < m.x.size(); ++k) {
            std::vector<double> row{m.x[k], m.branch.empty() ? 0.0 : double(m.branch[k]), m.y[k], 0.0};
            for (const auto& p : per) row.push_back(p[k]), row[3] += p[k] / per.size();
            t.add_row(row);
        }
        write_csv(dir / ("best_" + test + ".csv"), t, {"best fit of the calibration: " + test});
    };
    if (meas.bending && !runs.bending.empty()) curve_csv("bending", runs.bending, *meas.bending);
    if (meas.compression && !runs.compression.empty()) curve_csv("compression", runs.compression, *meas.compression);
    if (meas.cutting_work && !runs.cutting.empty()) {
        CsvTable t;
        t.columns = {"seed", "cutting_work [J]", "impact_speed [m/s]"};
        for (std::size_t k = 0; k < runs.cutting.size(); ++k)
            t.add_row({double(seeds[k]), runs.cutting[k].cutting_work, runs.cutting[k].impact_speed});
        write_csv(dir / "best_cutting.csv", t,
                  {"measured cutting work " + std::to_string(meas.cutting_work->mean) + " +- " +
                   std::to_string(meas.cutting_work->sd) + " J"});
    }
    // VTK of the first seed, into vtk.tmp then renamed
    const fs::path tmp = dir / "vtk.tmp";
    fs::remove_all(tmp);
    RunOptions opt = lab.run;
    opt.vtk_frames = 30;
    if (meas.bending) opt.vtk_dir = tmp / "bending", run_bending(lab.specimen, mat, lab.bending, seeds[0], opt);
    if (meas.compression) opt.vtk_dir = tmp / "compression", run_compression(lab.specimen, mat, lab.compression, seeds[0], opt);
    if (meas.cutting_work) opt.vtk_dir = tmp / "cutting", run_cutting(lab.specimen, mat, lab.cutting, seeds[0], opt);
    fs::remove_all(dir / "vtk");
    fs::rename(tmp, dir / "vtk");
}

CalibrationResult calibrate_into(const fs::path& dir, const StudyConfig& cfg, const MeasuredSet& meas, double cov,
                                 const CalibrateArgs& a) {
    fs::create_directories(dir);
    LabSetup lab = program_lab(cfg);
    CalibrationOptions o = cfg.calibration;
    o.cov = cov;
    o.stop = &g_stop_requested;
    const int budget = (o.optimiser.global_algorithm.empty() ? 0 : o.optimiser.global_evaluations) +
                       (o.optimiser.local_algorithm.empty() ? 0 : o.optimiser.local_evaluations);
    o.progress = progress_printer(a.quiet, cov, budget);
    std::error_code same_ec;  // (false, not an error, when the folder has no history yet)
    if (!a.replay.empty() && fs::equivalent(a.replay, dir / "history.jsonl", same_ec))
        throw UsageError("--replay " + a.replay + ": this is the results folder's own history (" +
                         (dir / "history.jsonl").string() + "); use --resume to continue from it");
    EvaluationLog log(dir / "history.jsonl", a.resume, fingerprint(evaluation_inputs(cfg, meas, cov)));
    if (!a.replay.empty()) replay_into(log, a.replay);
    if (a.resume) {  // the two warnings also when quiet
        if (!a.quiet) std::fprintf(stderr, "resuming: %zu evaluations in %s\n", log.cached(), log.path().c_str());
        if (log.stale() > 0)
            std::fprintf(stderr, "resuming: %zu evaluations in %s were made with another configuration, data or CoV: "
                                 "not replayed (they are run again)\n", log.stale(), log.path().c_str());
        if (log.unverified() > 0)
            std::fprintf(stderr, "resuming: %zu evaluations in %s carry no inputs fingerprint (a history from before "
                                 "session 20): replayed unchecked\n", log.unverified(), log.path().c_str());
    }
    const CalibrationResult r = calibrate(lab, meas, o, &log);
    for (std::size_t k = 0; k < r.start_clamped.size(); ++k)  // also when quiet: the search did not start where configured
        std::fprintf(stderr, "note: the configured start of %s lies outside /calibration's bounds: the search started at the bound\n",
                     r.start_clamped[k].c_str());
    LabSetup aligned = lab;
    align_protocols(aligned, meas);
    const json j = results_json(r, cfg, meas, cov, a, aligned);
    write_file_atomically(dir / "results.json", [&](std::ostream& os) { os << j.dump(2) << '\n'; });
    if (!r.interrupted) {
        try {
            write_best_fit(dir, aligned, meas, r.best_material, o.objective.seeds);
        } catch (const Cancelled&) {  // results.json and history.jsonl are complete; --resume writes the rest
            std::error_code ec;
            fs::remove_all(dir / "vtk.tmp", ec);
            std::fprintf(stderr, "\ninterrupted while writing the best-fit curves: rerun with --resume to write them\n");
            throw;
        }
    }
    return r;
}

void print_result(const CalibrationResult& r, double cov, const fs::path& dir, const ParameterSpace& space) {
    const Evaluation& b = r.best;
    std::string more;  // the fitted modulus and softening, when fitted
    char buf[64];
    if (const int k = space.modulus_index(); k >= 0 && static_cast<std::size_t>(k) < b.params.size())
        std::snprintf(buf, sizeof buf, ", E %.4g MPa", b.params[static_cast<std::size_t>(k)] / 1e6), more += buf;
    if (const int k = space.softening_index(); k >= 0 && static_cast<std::size_t>(k) < b.params.size())
        std::snprintf(buf, sizeof buf, ", softening %.4g", b.params[static_cast<std::size_t>(k)]), more += buf;
    std::printf("CoV %.2f: S_C %.4g MPa, S_T %.4g MPa, S_S %.4g MPa%s, J %.4g (bending %.4f, compression %.4f, cutting %.3f sd,"
                " W %.3g J); NLopt %s; %d evaluations (+%d replayed) in %s%s -> %s\n",
                cov, b.params[0] / 1e6, b.params[1] / 1e6, b.params[2] / 1e6, more.c_str(), b.objective, b.bending.error,
                b.compression.error, b.cutting.error, b.cutting.work_mean, r.nlopt_message.c_str(), r.evaluations,
                r.replayed, hms(r.wall_seconds).c_str(), r.interrupted ? " (INTERRUPTED: rerun with --resume)" : "",
                dir.c_str());
}

}  // namespace

int cmd_calibrate(const CalibrateArgs& a) {
    if (a.threads > 0) omp_set_num_threads(a.threads);
    const StudyConfig cfg = load_config(a.config);
    const auto& st = cfg.material.strength;
    if (!a.cov && !(st.cov_compressive == st.cov_tensile && st.cov_tensile == st.cov_shear))
        throw std::invalid_argument((a.config.empty() ? std::string("the default configuration") : a.config) + ": /material/strength/cov_compressive, cov_tensile and cov_shear " +
                                    "differ (" + std::to_string(st.cov_compressive) + ", " + std::to_string(st.cov_tensile) +
                                    ", " + std::to_string(st.cov_shear) + "); calibrate fits one CoV for all three: give --cov");
    const double cov = a.cov.value_or(st.cov_tensile);
    if (!(cov >= 0 && cov <= 1)) throw std::invalid_argument("--cov must be in [0, 1] (got " + std::to_string(cov) + ")");
    const MeasuredSet meas = measured_for(a, cfg);
    const CalibrationResult r = calibrate_into(a.out, cfg, meas, cov, a);
    print_result(r, cov, a.out, cfg.calibration.space);
    return r.interrupted ? 130 : 0;
}

int cmd_study(const CalibrateArgs& a) {
    if (a.threads > 0) omp_set_num_threads(a.threads);
    const StudyConfig cfg = load_config(a.config);
    const MeasuredSet meas = measured_for(a, cfg);
    std::vector<double> covs = cfg.covs;
    if (a.cov) {
        if (!(*a.cov >= 0 && *a.cov <= 1)) throw std::invalid_argument("--cov must be in [0, 1] (got " + std::to_string(*a.cov) + ")");
        covs = {*a.cov};
    }
    fs::create_directories(a.out);
    StudyResult s;
    s.space = cfg.calibration.space;
    const auto t0 = std::chrono::steady_clock::now();
    auto write_tables = [&]() {
        rank_study(s);
        s.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        json rows = json::array();
        for (const StudyRow& r : s.rows)
            rows.push_back({{"cov", r.cov}, {"results", (fs::path(a.out) / ("cov_" + std::to_string(r.cov).substr(0, 4)) / "results.json").string()},
                            {"S_C_Pa", r.calibration.best.params[0]}, {"S_T_Pa", r.calibration.best.params[1]},
                            {"S_S_Pa", r.calibration.best.params[2]},
                            {"parameters", parameters_json(cfg.calibration.space, r.calibration.best.params)},
                            {"objective", r.calibration.best.objective},
                            {"bending", outcome_summary(r.calibration.best.bending)},
                            {"compression", outcome_summary(r.calibration.best.compression)},
                            {"cutting", outcome_summary(r.calibration.best.cutting)},
                            {"cutting_within_sd", r.cutting_within_sd}, {"evaluations", r.calibration.evaluations},
                            {"nlopt_message", r.calibration.nlopt_message}, {"interrupted", r.calibration.interrupted}});
        const json j = {{"schema_version", "stalk-study/1"}, {"program_version", STALK_VERSION}, {"command", a.command},
                        {"config", to_json(cfg)}, {"rows", rows},
                        {"best_cov", {{"bending", s.best_cov_bending}, {"compression", s.best_cov_compression},
                                      {"cutting", s.best_cov_cutting}, {"overall", s.best_cov_overall}}},
                        {"measured_cutting_work", meas.cutting_work ? json{{"mean_J", meas.cutting_work->mean}, {"sd_J", meas.cutting_work->sd}, {"n", meas.cutting_work->n_specimens}} : json(nullptr)},
                        {"wall_seconds", s.wall_seconds}};
        write_file_atomically(fs::path(a.out) / "study.json", [&](std::ostream& os) { os << j.dump(2) << '\n'; });
        write_file_atomically(fs::path(a.out) / "study.md", [&](std::ostream& os) { os << study_markdown(s, meas); });
    };
    for (double cov : covs) {
        const fs::path dir = fs::path(a.out) / ("cov_" + std::to_string(cov).substr(0, 4));
        StudyRow row;
        row.cov = cov;
        row.calibration = calibrate_into(dir, cfg, meas, cov, a);
        if (meas.cutting_work && row.calibration.best.cutting.enabled)
            row.cutting_within_sd = std::abs(row.calibration.best.cutting.work_mean - meas.cutting_work->mean) <= meas.cutting_work->sd;
        print_result(row.calibration, cov, dir, cfg.calibration.space);
        s.rows.push_back(row);
        write_tables();
        if (row.calibration.interrupted) return 130;
    }
    std::cout << study_markdown(s, meas);
    return 0;
}

int cmd_convergence(const CalibrateArgs& a) {
    if (a.threads > 0) omp_set_num_threads(a.threads);
    const StudyConfig cfg = load_config(a.config);
    const LabSetup lab = program_lab(cfg);
    MaterialSpec mat = cfg.material;
    if (a.cov) mat.strength.cov_compressive = mat.strength.cov_tensile = mat.strength.cov_shear = *a.cov;
    // default seeds: the calibration's; at CoV 0 every seed is the same specimen, so one is enough
    const bool deterministic = mat.strength.cov_compressive == 0 && mat.strength.cov_tensile == 0 && mat.strength.cov_shear == 0;
    const std::vector<std::uint64_t> seeds =
        !a.seeds.empty() ? a.seeds : deterministic ? std::vector<std::uint64_t>{cfg.seed} : cfg.calibration.objective.seeds;
    auto wants = [&](const char* t) { return a.tests.empty() || std::find(a.tests.begin(), a.tests.end(), t) != a.tests.end(); };
    const bool created = !a.out.empty() && !fs::exists(a.out);
    if (!a.out.empty()) fs::create_directories(a.out);  // fail before the runs, not after them
    if (!a.quiet)
        std::fprintf(stderr, "convergence: each test at its speed and at half of it (cutting: half the time step), %zu seed(s), CoV %g...\n",
                     seeds.size(), mat.strength.cov_tensile);
    std::vector<ConvergenceRow> rows;
    try {
        rows = speed_convergence(lab, mat, seeds, wants("bending"), wants("compression"), wants("cutting"));
    } catch (const Cancelled&) {  // leave no empty folder behind that this run made
        std::error_code ec;
        if (created && fs::is_empty(a.out, ec)) fs::remove(a.out, ec);
        throw;
    }
    const std::string md = convergence_markdown(rows);
    if (!a.out.empty()) {
        json j;
        j["command"] = a.command;
        j["config"] = to_json(cfg);
        j["cov"] = {mat.strength.cov_compressive, mat.strength.cov_tensile, mat.strength.cov_shear};
        j["seeds"] = seeds;
        j["rows"] = json::array();
        for (const ConvergenceRow& r : rows)
            j["rows"].push_back({{"test", r.test}, {"setting", r.parameter}, {"halved", r.parameter_half}, {"seeds", r.seeds},
                                 {"change_single", r.change_single}, {"change_mean", r.change_mean},
                                 {"change_prepeak", r.change_prepeak}, {"change_peak", r.change_peak}, {"scatter", r.scatter}, {"se", r.se},
                                 {"peak_or_work", r.peak}, {"peak_or_work_halved", r.peak_half},
                                 {"kinetic_ratio", r.kinetic_ratio}, {"kinetic_ratio_halved", r.kinetic_ratio_half},
                                 {"kinetic_ratio_to_peak", r.kinetic_prepeak}, {"kinetic_ratio_to_peak_halved", r.kinetic_prepeak_half},
                                 {"seconds", r.seconds}, {"seconds_halved", r.seconds_half}});
        write_file_atomically(fs::path(a.out) / "convergence.json", [&](std::ostream& os) { os << j.dump(2) << '\n'; });
        write_file_atomically(fs::path(a.out) / "convergence.md", [&](std::ostream& os) { os << md; });
    }
    std::cout << md;
    return 0;
}

}  // namespace stalk::app
