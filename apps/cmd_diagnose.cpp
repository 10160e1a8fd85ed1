// diagnose: the residual loop (calib/diagnose.h) on a calibration, or end to end; make-synthetic:
// measured sets from the model with hidden effects (calib/synthetic.h).
//
// Output of `diagnose --out DIR`:
//   DIR/diagnosis.json          inputs, residual statistics before/after, every candidate's score,
//                               p-value and rank per round, the chosen effects with their fitted size
//                               and uncertainty, per-test errors before and after with jackknife errors
//   DIR/residual_<test>.csv     per measured point: measured, sigma, model before/after with standard
//                               errors, residual before/after (bending, compression)
//   DIR/plots/*.png|svg|dat     residual against the abscissa with its +-2 sigma band; before/after
//                               overlays on the measured curve
//   DIR/run.json                provenance (marks DIR as a stalk results folder)
//   DIR/calibration_history.jsonl   end to end (--cov): the calibration's evaluations
//   DIR.calibration_history.jsonl   beside DIR, only when an end-to-end run stops: the calibration
//                               evaluations made so far, for a rerun with --replay
//   DIR/diagnosis_runs.jsonl    the diagnosis's simulations (calib/run_cache.h): the same command run again,
//                               or another with --runs, reuses them
//   DIR.diagnosis_runs.jsonl    beside DIR while the diagnosis runs (moved into DIR at the end): what a
//                               stopped run kept; the same command run again reuses it
#include "apps/commands.h"
#include "apps/config.h"
#include "apps/report.h"
#include "apps/run_output.h"
#include "calib/diagnose.h"
#include "calib/run_cache.h"
#include "calib/synthetic.h"
#include "core/atomic_file.h"
#include "core/bond_kernel.h"
#include "core/csv_table.h"

#include <omp.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <memory>
#include <sstream>

namespace fs = std::filesystem;
using nlohmann::json;

namespace stalk::app {

namespace {


void write_residual_csv(const fs::path& file, const Diagnosis& d, const std::string& test) {
    CsvTable t;
    t.columns = {test == "compression" ? "deflection [1]" : "displacement [m]", "branch", "measured [N]", "sigma [N]",
                 "before_mean [N]", "before_se [N]", "after_mean [N]", "after_se [N]", "residual_before [N]",
                 "residual_after [N]"};
    for (std::size_t i : d.rows.rows_of(test))
        t.add_row({d.rows.x[i], double(d.rows.branch[i]), d.rows.measured[i], std::sqrt(d.sigma(i, i)), d.initial.mean[i],
                   d.initial.mean_se[i], d.final.mean[i], d.final.mean_se[i], d.initial.residual[i], d.final.residual[i]});
    write_csv(file, t, {"stalk diagnose: " + test + " residual = measured - model seed mean, before and after the found effects"});
}

std::vector<Plot> diagnosis_plots(const Diagnosis& d, const fs::path& plots) {
    std::vector<Plot> list;
    // The last round's refit when it was refused: shown as "tried" so the plot says what the top
    // candidate would have done (no effect found otherwise leaves "after" equal to "before").
    const DiagnosisRound* tried = nullptr;
    if (!d.rounds.empty() && !d.rounds.back().chosen.empty() && !d.rounds.back().confirmed) tried = &d.rounds.back();
    const bool changed = !d.found.empty();
    for (const std::string test : {"bending", "compression"}) {
        const std::vector<std::size_t> idx = d.rows.rows_of(test);
        if (idx.empty()) continue;
        const bool frac = test == "compression";
        std::vector<std::vector<double>> rows;
        for (std::size_t i : idx) {
            const double s = std::sqrt(d.sigma(i, i));
            rows.push_back({d.rows.x[i] * (frac ? 100.0 : 1e3), d.rows.measured[i], d.initial.mean[i], d.final.mean[i],
                            d.initial.residual[i], d.final.residual[i], -2 * s, 2 * s,
                            d.initial.mean[i] - 1.96 * d.initial.mean_se[i], d.initial.mean[i] + 1.96 * d.initial.mean_se[i],
                            d.final.mean[i] - 1.96 * d.final.mean_se[i], d.final.mean[i] + 1.96 * d.final.mean_se[i],
                            d.calibrated.mean[i], tried ? tried->after.mean[i] : d.final.mean[i], d.calibrated.residual[i],
                            tried ? tried->after.residual[i] : d.final.residual[i]});
        }
        const fs::path dat = plots / ("diagnosis_" + test + ".dat");
        std::ofstream out(dat);
        out << "# x measured before after residual_before residual_after band_lo band_hi before_lo before_hi after_lo after_hi"
               " calibrated tried residual_calibrated residual_tried\n";
        out.precision(10);
        for (const auto& r : rows) {
            for (std::size_t k = 0; k < r.size(); ++k) out << (k ? " " : "") << r[k];
            out << "\n";
        }
        out.close();
        const std::string f = "'" + dat.string() + "'";
        const std::string xl = frac ? "deflection [% of D]" : "anvil displacement [mm]";
        std::ostringstream r;
        r << "set xlabel '" << xl << "'\nset ylabel 'measured - model [N]'\n";
        const std::string tried_title = tried ? "with " + tried->chosen + " (refused)" : "";
        r << "plot " << f << " u 1:7:8 w filledcurves lc rgb '#dddddd' t '+-2 sigma (seed + measurement noise)', "
          << f << " u 1:15 w l lw 1 dt 2 lc rgb '#666666' t 'calibrated model', "
          << f << " u 1:5 w lp pt 7 ps 0.5 lc rgb '#aa0000' t 'base model (before)', ";
        if (changed) r << f << " u 1:6 w lp pt 5 ps 0.5 lc rgb '#0000aa' t 'after (" << d.conclusion.substr(7) << ")', ";
        if (tried) r << f << " u 1:16 w l lw 1 lc rgb '#008800' t '" << tried_title << "', ";
        r << "0 w l lc rgb 'black' t ''";
        list.push_back({"diagnosis_residual_" + test, test + ": residual against the abscissa with its band", r.str()});
        std::ostringstream o;
        o << "set xlabel '" << xl << "'\nset ylabel 'force [N]'\nset key left top\n";
        o << "plot " << f << " u 1:9:10 w filledcurves lc rgb '#f0c8c8' t 'base model: 95 % of the seed mean', ";
        if (changed) o << f << " u 1:11:12 w filledcurves lc rgb '#c8c8f0' t 'after: 95 % of the seed mean', ";
        o << f << " u 1:13 w l lw 1 dt 2 lc rgb '#666666' t 'calibrated model', " << f
          << " u 1:3 w l lw 2 lc rgb '#aa0000' t 'base model (before)', ";
        if (changed) o << f << " u 1:4 w l lw 2 lc rgb '#0000aa' t 'after (" << d.conclusion.substr(7) << ")', ";
        if (tried) o << f << " u 1:14 w l lw 1 lc rgb '#008800' t '" << tried_title << "', ";
        o << f << " u 1:2 w p pt 7 ps 0.5 lc rgb 'black' t 'measured'";
        list.push_back({"diagnosis_overlay_" + test, test + ": model before and after against the measured curve", o.str()});
    }
    return list;
}

void print_summary(const Diagnosis& d) {
    std::printf("%-12s %22s %22s %22s\n", "test", "calibrated model", "error before", "error after");
    for (std::size_t t = 0; t < d.initial.errors.size(); ++t) {
        const TestError& c = d.calibrated.errors[t];
        const TestError& b = d.initial.errors[t];
        const TestError& a = d.final.errors[t];
        std::printf("%-12s %13.4g +- %-6.2g %13.4g +- %-6.2g %13.4g +- %-6.2g\n", b.test.c_str(), c.error, c.error_se, b.error,
                    b.error_se, a.error, a.error_se);
    }
    if (d.options.polish && d.polish_accepted)
        std::printf("(error before: the base model, the strengths refitted on chi2 (/diagnosis/polish))\n");
    else if (d.options.polish)
        std::printf("(the polish was refused: it raised the geometric mean of the errors %.4g -> %.4g, more than %.3g x; "
                    "error before = the calibrated model)\n",
                    d.calibrated.geometric_error("", &d.polished), d.polished.geometric_error("", &d.calibrated), d.options.polish_tolerance);
    for (std::size_t k = 0; k < d.rounds.size(); ++k)
        if (!d.rounds[k].chosen_look_alikes.empty())
            std::printf("round %d%s: %s\n", d.rounds[k].round, d.rounds[k].attempt > 1 ? (", attempt " + std::to_string(d.rounds[k].attempt)).c_str() : "",
                        look_alike_note(d.rounds[k].chosen, d.rounds[k].chosen_look_alikes).c_str());
    if (!d.rounds.empty()) {  // what the last round could not have seen at any physical size
        std::string blind;
        for (const CandidateScore& c : d.rounds.back().candidates)
            if (!detectable_in_bounds(c)) {
                const EffectInfo& e = effect_info(c.effect);
                std::ostringstream one;
                one.precision(3);
                if (std::isfinite(c.detection_limit))
                    one << c.effect << " (detectable from " << c.detection_limit << " " << e.unit << ", bounds " << e.lower << " .. " << e.upper << ")";
                else
                    one << c.effect << " (absorbed by the fitted parameters)";
                blind += (blind.empty() ? "" : ", ") + one.str();
            }
        if (!blind.empty()) std::printf("not detectable inside its physical bounds with these data: %s\n", blind.c_str());
        std::string rough;  // whose detection limit rests on a sensitivity that is mostly seed noise
        for (const CandidateScore& c : d.rounds.back().candidates)
            if (!c.resolved()) {
                std::ostringstream one;
                one.precision(2);
                one << c.effect << " (resolution " << c.resolution << ")";
                rough += (rough.empty() ? "" : ", ") + one.str();
            }
        if (!rough.empty())
            std::printf("sensitivity not resolved above the seed noise at the screening step (its detection limit is "
                        "unreliable, the effect may need more seeds or a larger step to be seen): %s\n", rough.c_str());
    }
    std::printf("%s (%d model points, %.0f s)\n", d.conclusion.c_str(), d.evaluations, d.wall_seconds);
}

/// The calibration evaluations of an end-to-end run that stopped, appended to `kept` (lines already
/// there are not repeated; lines of other inputs there stay). Never throws: it runs while an exception
/// unwinds, and says on stderr what it kept or why it could not.
void keep_history(const fs::path& history, const fs::path& kept, const std::string& inputs) noexcept {
    try {
        std::error_code ec;
        const auto size = fs::file_size(history, ec);
        if (ec || size == 0) return;
        EvaluationLog saved(kept, true, inputs);  // refuses an unreadable file, ends a cut last line
        const std::size_t before = saved.cached();
        const std::size_t added = saved.import(history);
        std::fprintf(stderr, "diagnose: %zu calibration evaluations kept in %s (%zu new); the same command with --replay %s "
                             "reuses them\n", before + added, kept.c_str(), added, kept.c_str());
    } catch (const std::exception& e) {
        std::fprintf(stderr, "diagnose: could not keep the calibration evaluations in %s: %s\n", kept.c_str(), e.what());
    }
}

}  // namespace

int cmd_diagnose(const DiagnoseArgs& a) {
    if (a.threads > 0) omp_set_num_threads(a.threads);
    StudyConfig cfg;
    std::vector<double> params;
    double cov = 0;
    std::string source, meas_path;
    json calibration = nullptr;
    if (!a.from.empty() && !a.replay.empty())
        throw UsageError("--replay " + a.replay + " goes with an end-to-end run (--cov without --from): with --from " + a.from +
                         " no calibration is run");
    if (!a.from.empty()) {
        fs::path file;
        const json r = read_calibration_results(a.from, file);
        cfg = a.config.empty() ? config_from_json(r.at("inputs").at("config"), file.string() + " /inputs/config") : load_config(a.config);
        // the parameters the configuration fits (/calibration/fit_modulus, fit_softening), by name
        params = parameters_from_json(r.at("best").at("parameters"), cfg.calibration.space, file.string() + ": /best/parameters");
        cov = r.at("cov").get<double>();
        if (a.cov && std::abs(*a.cov - cov) > 1e-12)
            throw UsageError("--cov " + std::to_string(*a.cov) + " differs from the calibration's CoV " + std::to_string(cov) + " in " + file.string());
        meas_path = r.at("inputs").at("measurements").at("path").get<std::string>();
        source = file.string();
    } else {
        if (!a.cov) throw UsageError("diagnose needs --from <calibration results> or --cov X (end to end: calibrate first)");
        cfg = load_config(a.config);
        cov = *a.cov;
        meas_path = cfg.measurements;
        source = "end to end";
    }
    if (!a.measurements.empty()) meas_path = a.measurements;
    const MeasuredSet meas = load_measured_set(meas_path);
    ResultsDir out(a.out);
    LabSetup lab = program_lab(cfg);
    // An end-to-end run that stops after calibration evaluations (a signal, an error, a blow-up) keeps them
    // beside the folder, merged into what an earlier stop kept there, so that a rerun with --replay does not
    // calibrate again; what the temporary folder held is otherwise removed with it.
    const auto beside = [&](const std::string& suffix) { return out.target().parent_path() / (out.target().filename().string() + suffix); };
    const fs::path kept = beside(".calibration_history.jsonl");
    const fs::path history = out.tmp() / "calibration_history.jsonl";
    std::string history_inputs;
    std::size_t replay_stale = 0;
    std::uintmax_t replayed_size = 0;  // of the replayed file, to remove a kept file only if nothing was added since
    const fs::path runs_beside = beside(".diagnosis_runs.jsonl");
    std::shared_ptr<RunCache> runs;
    try {
        if (a.from.empty()) {  // calibrate first
            CalibrationOptions o = cfg.calibration;
            o.cov = cov;
            o.stop = &g_stop_requested;
            if (!a.quiet) std::fprintf(stderr, "diagnose: calibrating at CoV %.2f first...\n", cov);
            // with the inputs' fingerprint, as calibrate writes it: calibrate --replay (or --resume, copied in
            // as history.jsonl) and diagnose --replay can replay this history
            history_inputs = fingerprint(evaluation_inputs(cfg, meas, cov));
            EvaluationLog log(history, false, history_inputs);
            if (!a.replay.empty()) {
                replay_into(log, a.replay);
                replay_stale = log.stale();
                std::error_code size_ec;
                replayed_size = fs::file_size(a.replay, size_ec);
            }
            const CalibrationResult r = calibrate(lab, meas, o, &log);
            if (r.interrupted) throw Cancelled{};  // the folder is removed; its evaluations are kept beside it
            params = r.best.params;
            calibration = {{"parameters_Pa", params}, {"parameters", parameters_json(o.space, params)},
                           {"objective", r.best.objective}, {"evaluations", r.evaluations}, {"replayed", r.replayed},
                           {"nlopt", r.nlopt_message}, {"history", "calibration_history.jsonl"}};
        }
        align_protocols(lab, meas);
        // the rows the calibration fitted: the same window (calibration.compression_max_deflection)
        const MeasuredSet fit = fit_window(meas, cfg.calibration.objective);
        const OutputRows rows = output_rows(fit);
        // the diagnosis's simulations, appended beside the folder as they end: a run that stops keeps them, the
        // same command run again reuses them (and those of a complete run into the same folder, and --runs
        // another folder's); a complete run links them into its folder. The fingerprint: what a simulation
        // depends on besides its point, seed and test, the program's version and the engine's kernel variant
        // (the variants agree to about 1e-12, not bitwise) included.
        const json runs_inputs = {{"diagnosis_runs", evaluation_inputs(cfg, meas, cov)}, {"program_version", STALK_VERSION},
                                  {"bond_kernel", to_string(bond_kernel_isa())}};
        runs = std::make_shared<RunCache>(runs_beside, fingerprint(runs_inputs));
        if (runs->cached() > 0 && !a.quiet)
            std::fprintf(stderr, "diagnose: %zu simulations found in %s (a stopped run's): they are not run again\n", runs->cached(),
                         runs_beside.c_str());
        std::vector<fs::path> sources;
        std::error_code own_ec;
        if (fs::exists(out.target() / "diagnosis_runs.jsonl", own_ec)) sources.push_back(out.target() / "diagnosis_runs.jsonl");
        for (const std::string& f : a.runs) sources.emplace_back(f);
        for (const fs::path& f : sources) {
            std::size_t n = 0;
            try {
                n = runs->import(f);
            } catch (const RunCacheError& e) {
                throw UsageError(std::string(f == out.target() / "diagnosis_runs.jsonl" ? "--out " + a.out + ": " : "--runs: ") + e.what());
            }
            if (!a.quiet) std::fprintf(stderr, "diagnose: %zu simulations of %s are not run again\n", n, f.c_str());
        }
        if (runs->stale() > 0 && !a.quiet)
            std::fprintf(stderr, "diagnose: %zu simulations made with other inputs (configuration, data, CoV, program version or "
                                 "kernel) are not used\n", runs->stale());
        if (runs->skipped() > 0)
            std::fprintf(stderr, "diagnose: %zu lines that are not simulations (cut by a crash?) were skipped\n", runs->skipped());
        const std::size_t runs0 = runs->runs(), hits0 = runs->hits();
        const DiagnosisModel model = lab_model(lab, fit, rows, cov, cfg.calibration.space, cfg.diagnosis.cutting_seeds, runs);
        std::vector<double> theta0;
        for (double p : params) theta0.push_back(std::log(p));
        try {  // the calibrated point must be one the configuration's model takes (its count and bounds)
            check_start(model, theta0);
        } catch (const std::invalid_argument& e) {
            throw UsageError(source + ": /best/parameters: " + e.what());
        }
        const auto say = [&](const std::string& s) {
            if (!a.quiet) std::fprintf(stderr, "%s\n", s.c_str());
        };
        const Diagnosis d = diagnose(model, rows, theta0, cfg.diagnosis, say);
        json j = to_json(d);
        j["schema_version"] = "stalk-diagnosis/1";
        // the simulations into the folder: a second name for the file (it stays beside the folder until the
        // folder is in place), or a copy where a link cannot be made
        std::error_code link_ec;
        const bool have_runs = fs::exists(runs_beside, link_ec);
        if (have_runs) {
            fs::create_hard_link(runs_beside, out.tmp() / "diagnosis_runs.jsonl", link_ec);
            if (link_ec) {
                link_ec.clear();
                fs::copy_file(runs_beside, out.tmp() / "diagnosis_runs.jsonl", link_ec);
            }
        }
        const bool linked = have_runs && !link_ec;
        j["simulations"] = {{"run", runs->runs() - runs0}, {"reused", runs->hits() - hits0},
                            {"file", linked ? json("diagnosis_runs.jsonl") : json(nullptr)}};
        j["program_version"] = STALK_VERSION;
        j["command"] = a.command;
        j["inputs"] = {{"source", source}, {"cov", cov}, {"parameters_Pa", params},
                       {"parameters", parameters_json(cfg.calibration.space, params)}, {"config", to_json(cfg)},
                       {"measurements", {{"name", meas.name}, {"path", meas_path}}}, {"calibration", calibration}};
        write_file_atomically(out.tmp() / "diagnosis.json", [&](std::ostream& os) { os << j.dump(2) << '\n'; });
        for (const char* t : {"bending", "compression"})
            if (rows.has(t)) write_residual_csv(out.tmp() / (std::string("residual_") + t + ".csv"), d, t);
        const json run = {{"program", {{"name", "stalk"}, {"version", STALK_VERSION}}}, {"command", a.command}, {"kind", "diagnosis"}};
        write_file_atomically(out.tmp() / "run.json", [&](std::ostream& os) { os << run.dump(2) << '\n'; });
        const fs::path plots = out.tmp() / "plots";
        fs::create_directories(plots);
        for (const Plot& p : diagnosis_plots(d, plots)) render_plot(plots, p);
        out.commit();
        {  // the folder holds the simulations now (a later diagnose --runs DIR/diagnosis_runs.jsonl reuses them)
            std::error_code ec;
            if (linked) fs::remove(runs_beside, ec);
            if (have_runs && (!linked || ec))
                std::fprintf(stderr, "diagnose: the simulations stay in %s (%s)\n", runs_beside.c_str(),
                             (!linked ? link_ec : ec).message().c_str());
            if (!a.quiet) std::fprintf(stderr, "diagnose: %zu simulations run, %zu reused\n", runs->runs() - runs0, runs->hits() - hits0);
        }
        // a kept history this run replayed in full lives on in the folder's calibration_history.jsonl
        std::error_code ec;
        if (!a.replay.empty() && replay_stale == 0 && fs::equivalent(a.replay, kept, ec) &&
            fs::file_size(kept, ec) == replayed_size && !ec) {
            fs::remove(kept, ec);
            if (!ec && !a.quiet) std::fprintf(stderr, "diagnose: removed %s (its evaluations are in %s)\n", kept.c_str(),
                                              (out.target() / "calibration_history.jsonl").c_str());
        }
        if (!a.quiet) print_summary(d);
    } catch (...) {
        if (a.from.empty()) keep_history(history, kept, history_inputs);
        if (runs && runs->cached() > 0)
            std::fprintf(stderr, "diagnose: %zu diagnosis simulations kept in %s (%zu run by this command); the same command "
                                 "reuses them\n", runs->cached(), runs_beside.c_str(), runs->written());
        throw;
    }
    std::printf("wrote %s\n", (fs::path(a.out) / "diagnosis.json").c_str());
    return 0;
}

int cmd_make_synthetic(const SyntheticArgs& a) {
    if (a.threads > 0) omp_set_num_threads(a.threads);
    const StudyConfig cfg = load_config(a.config);
    SyntheticSpec s;
    s.params = {cfg.material.strength.mean_compressive, cfg.material.strength.mean_tensile, cfg.material.strength.mean_shear};
    s.cov = a.cov ? *a.cov : cfg.material.strength.cov_tensile;
    for (const std::string& e : a.effects) {
        const auto eq = e.find('=');
        if (eq == std::string::npos) throw UsageError("--effect " + e + ": must be NAME=VALUE, e.g. compliance=5e-6");
        double v = 0;
        try {
            std::size_t used = 0;
            v = std::stod(e.substr(eq + 1), &used);
            if (used != e.size() - eq - 1) throw std::invalid_argument("trailing characters");
        } catch (const std::exception&) {
            throw UsageError("--effect " + e + ": the value after '=' must be a number");
        }
        s.effects.emplace_back(e.substr(0, eq), v);
    }
    s.seeds.clear();
    for (int k = 0; k < a.specimens; ++k) s.seeds.push_back(a.first_seed + static_cast<std::uint64_t>(k));
    s.noise = a.noise;
    s.noise_seed = a.noise_seed;
    s.bending_travel = a.bending_travel;
    s.compression_deflection = a.compression_deflection;
    s.specimen_curves = a.specimen_curves;
    s.name = fs::path(a.out).filename().string();
    validate(s);
    // the output's rules before the simulations, so that a bad --out or --truth costs nothing
    if (fs::exists(a.out) && (!fs::is_directory(a.out) || (!fs::is_empty(a.out) && !fs::exists(fs::path(a.out) / "set.json"))))
        throw UsageError("--out " + a.out + ": exists and is not a measured set (no set.json); refusing to replace it");
    // (fs::absolute of an empty path throws: without --truth there is nothing to check)
    const fs::path rel = a.truth_out.empty() ? fs::path()
                                             : fs::absolute(a.truth_out).lexically_normal().lexically_relative(fs::absolute(a.out).lexically_normal());
    if (!rel.empty() && *rel.begin() != "..")
        throw UsageError("--truth " + a.truth_out + ": must not lie inside the data folder " + a.out + " (the data must not say what is in them)");
    if (!a.quiet) std::fprintf(stderr, "make-synthetic: %d specimens x 3 tests...\n", a.specimens);
    const MeasuredSet m = make_synthetic_set(program_lab(cfg), s);
    const fs::path tmp = fs::path(a.out).string() + ".tmp";
    fs::remove_all(tmp);
    write_measured_set(tmp, m, "SYNTHETIC measured set made by the stalk toolkit; not laboratory data.",
                       "stalk make-synthetic: the model at the configuration's strengths, " + std::to_string(a.specimens) +
                           " simulated specimens, measurement noise added. What else went into it is recorded apart from the data.");
    fs::remove_all(a.out);
    fs::rename(tmp, a.out);
    if (!a.truth_out.empty()) {
        json t = synthetic_truth(s);
        t["command"] = a.command;
        t["program_version"] = STALK_VERSION;
        t["data"] = a.out;
        write_file_atomically(a.truth_out, [&](std::ostream& os) { os << t.dump(2) << '\n'; });
    }
    std::printf("wrote %s%s\n", a.out.c_str(), a.truth_out.empty() ? "" : (" (truth: " + a.truth_out + ")").c_str());
    return 0;
}

}  // namespace stalk::app
