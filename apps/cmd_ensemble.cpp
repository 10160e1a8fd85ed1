// ensemble: N seeds of each test at given parameters -> bands, scalar statistics, scatter test.
//
// Output of `ensemble --out DIR`:
//   DIR/ensemble.h5    curves [member x point], bands, scalars (layout in uq/h5_store.h)
//   DIR/ensemble.json  parameters and their source, member seeds, scalar statistics and the scatter test
//                      (is the seed scatter significant against the measured scatter; share of the
//                      measured curve inside the bands; band width against the number of seeds)
// The two files are written under staging names and renamed into place together at the end: an error or
// a crash while they are written leaves the previous pair. Under `mpirun -np K stalk ensemble ...` the
// members are split over the ranks; rank 0 writes.
#include "apps/commands.h"
#include "apps/config.h"
#include "calib/measured_specimens.h"
#include "core/atomic_file.h"
#include "uq/ensemble.h"
#include "uq/h5_store.h"
#include "uq/mpi_env.h"
#include "uq/scatter_test.h"

#include <omp.h>

#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>

#include <iostream>

namespace fs = std::filesystem;
using nlohmann::json;

namespace stalk::app {

namespace {

/// Two output files that belong together: written under "<name>.new.<pid>" and renamed into place by
/// commit(); the staging files are removed if commit() is not reached.
class StagedPair {
   public:
    StagedPair(fs::path first, fs::path second) : target_{std::move(first), std::move(second)} {
        for (int k = 0; k < 2; ++k) stage_[k] = target_[k].string() + ".new." + std::to_string(::getpid());
    }
    ~StagedPair() {
        std::error_code ec;
        for (const fs::path& p : stage_) fs::remove(p, ec);
    }
    StagedPair(const StagedPair&) = delete;
    StagedPair& operator=(const StagedPair&) = delete;
    const fs::path& first_stage() const { return stage_[0]; }
    const fs::path& second_stage() const { return stage_[1]; }
    void commit() {
        for (int k = 0; k < 2; ++k) {
            std::error_code ec;
            fs::rename(stage_[k], target_[k], ec);
            if (ec) throw std::runtime_error("cannot write " + target_[k].string() + ": rename from " + stage_[k].string() + ": " + ec.message());
        }
    }

   private:
    fs::path target_[2], stage_[2];
};

}  // namespace

int cmd_ensemble(const EnsembleArgs& a) {
    if (a.threads > 0) omp_set_num_threads(a.threads);
    // --from: a calibration's results; its recorded configuration is the default one (as in diagnose),
    // so that what it held fixed (a softening, a modulus, the specimen) is what the ensemble runs
    json cal;
    fs::path from_file;  // a calibration results folder or its results.json (as diagnose --from)
    if (!a.from.empty()) cal = read_calibration_results(a.from, from_file);
    const std::string from = from_file.string();
    const bool recorded = !a.from.empty() && a.config.empty() && cal.contains("inputs") && cal.at("inputs").contains("config");
    const StudyConfig cfg = recorded ? config_from_json(cal.at("inputs").at("config"), from + " /inputs/config") : load_config(a.config);
    fs::path meas_path = a.measurements.empty() ? fs::path(cfg.measurements) : fs::path(a.measurements);
    if (a.measurements.empty() && !a.from.empty() && cal.contains("inputs") && cal.at("inputs").contains("measurements") &&
        cal.at("inputs").at("measurements").contains("path"))
        meas_path = cal.at("inputs").at("measurements").at("path").get<std::string>();  // the calibration's (as in diagnose)
    const MeasuredSet meas = load_measured_set(meas_path);
    LabSetup lab = program_lab(cfg);
    align_protocols(lab, meas);
    // parameters: a calibration's best point, or the config's strengths
    std::vector<double> params{cfg.material.strength.mean_compressive, cfg.material.strength.mean_tensile,
                               cfg.material.strength.mean_shear};
    double cov = cfg.material.strength.cov_tensile;
    std::string source = a.config.empty() ? "defaults" : a.config;
    ParameterSpace layout;  // S_C, S_T, S_S: the config's own softening and modulus stand
    if (!a.from.empty()) {
        // whatever the calibration fitted (E_Pa, softening when present), by name
        const json& p = cal.at("best").at("parameters");
        layout = parameter_layout(p, from + ": /best/parameters");
        params = parameters_from_json(p, layout, from + ": /best/parameters");
        cov = cal.at("cov");
        source = from + (recorded ? " (and its configuration)" : "");
    }
    if (a.cov) cov = *a.cov;
    const MaterialSpec mat = material_at(lab, params, cov, layout);
    EnsembleOptions o;
    o.members = a.members;
    o.base_seed = a.base_seed;
    o.bending = meas.bending.has_value();
    o.compression = meas.compression.has_value();
    o.cutting = meas.cutting_work.has_value();
    validate(o);
    if (!a.quiet && mpi_rank() == 0)
        std::fprintf(stderr, "ensemble: %d members x %d tests at S_C/S_T/S_S = %.4g/%.4g/%.4g MPa, CoV %.2f (from %s) on %d rank(s)...\n",
                     o.members, int(o.bending) + int(o.compression) + int(o.cutting), params[0] / 1e6, params[1] / 1e6,
                     params[2] / 1e6, cov, source.c_str(), mpi_size());
    if (!a.quiet && mpi_rank() == 0 && layout.size() > 3)
        std::fprintf(stderr, "ensemble: and %s\n", parameters_json(layout, params).dump().c_str());
    if (!a.quiet && mpi_rank() == 0 && cov == 0)
        std::fprintf(stderr, "ensemble: note: at CoV 0 every seed draws the same strengths, so all members are one specimen "
                             "and the bands have no width (give --cov or --from a calibration at CoV > 0)\n");
    const auto t0 = std::chrono::steady_clock::now();
    const EnsembleResult r = run_ensemble(lab, mat, o, &meas);
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (mpi_rank() != 0) return 0;
    const ScatterReport sc = scatter_test(r, meas);
    fs::create_directories(a.out);
    json inputs = {{"config", to_json(cfg)}, {"parameters_Pa", params}, {"parameters", parameters_json(layout, params)},
                   {"cov", cov}, {"source", source},
                   {"measurements", meas.name},
                   {"measurements_path", meas_path.string()}, {"command", a.command}, {"program_version", STALK_VERSION}};
    // Both files are written in full (each fsync'ed) under staging names first and then renamed into
    // place one right after the other, so an error, a crash or a signal while they are written leaves
    // the previous pair as it was (and no staging file: StagedPair removes them).
    StagedPair staged(fs::path(a.out) / "ensemble.h5", fs::path(a.out) / "ensemble.json");
    write_ensemble_h5(staged.first_stage(), r, inputs.dump());
    json scalars = json::object();
    for (const TestEnsemble* t : r.enabled()) {
        json s = json::object();
        for (const ScalarStats& v : t->scalars)
            s[v.name] = {{"mean", v.mean}, {"sd", v.sd}, {"ci_lo", v.ci_lo}, {"ci_hi", v.ci_hi}};
        scalars[t->test] = s;
    }
    // how far along each curve the seed scatter stays correlated (1/e), to compare with a measured set's
    // sd_correlation_length; compression's grid is in fractions of D
    json corr = json::object();
    std::vector<std::pair<std::string, CorrelationLength>> lengths;
    for (const TestEnsemble* t : r.enabled()) {
        if (!t->has_band) continue;
        const CorrelationLength l = scatter_correlation_length(t->band);
        lengths.emplace_back(t->test, l);
        corr[t->test] = {{"value", std::isfinite(l.length) ? json(l.length) : json(nullptr)},
                         {"unit", t->test == "compression" ? "1" : "m"}, {"reached", l.reached}, {"pairs", l.pairs}};
    }
    const json j = {{"schema_version", "stalk-ensemble/1"}, {"inputs", inputs}, {"seeds", r.seeds},
                    {"members", o.members}, {"base_seed", o.base_seed}, {"mpi_ranks", r.mpi_ranks},
                    {"wall_seconds", seconds}, {"scalars", scalars}, {"scatter_test", to_json(sc)},
                    {"scatter_correlation_length", corr}};
    write_file_atomically(staged.second_stage(), [&](std::ostream& os) { os << j.dump(2) << '\n'; });
    staged.commit();
    std::printf("ensemble: %d members in %.1f s -> %s/ensemble.h5, ensemble.json\n", o.members, seconds, a.out.c_str());
    if (sc.has_cutting)
        std::printf("  cutting work %.3g +- %.3g J (model seed sd) against %.3g +- %.3g J measured: F = %.3g, p = %.3g -> %s\n",
                    r.cutting.scalar("cutting_work")->mean, sc.cutting.sd_model, meas.cutting_work->mean, sc.cutting.sd_measured,
                    sc.cutting.statistic, sc.cutting.p_value,
                    sc.cutting.significant(0.05) ? "the seed scatter differs significantly from the measured scatter"
                                                 : "no significant difference of scatter");
    for (const BandCoverage& c : sc.coverage)
        std::printf("  %s: %.0f %% of the measured curve inside the 5-95 %% band, %.0f %% inside the simultaneous prediction band\n",
                    c.test.c_str(), 100 * c.in_quantile_band, 100 * c.in_prediction_band);
    for (const auto& [test, l] : lengths) {
        if (!std::isfinite(l.length)) continue;
        // the measured scatter's length beside it, in the same unit (compression: fraction of D)
        const std::optional<MeasuredCurve>& mc = test == "bending" ? meas.bending : meas.compression;
        const std::string unit = test == "compression" ? "1" : "m";
        std::string measured;
        if (mc && mc->sd_correlation_length > 0) {
            const double ml = measured_curve_length(*mc, mc->sd_correlation_length, meas.specimen.diameter_m);
            measured = "; the measured scatter's: " + length_text(ml, unit) + " (" +
                       (mc->specimens.empty() || states_correlation_length(*mc)
                            ? std::string("stated in set.json")
                            : "estimated from " + std::to_string(mc->specimens.size()) + " specimen files") + ")";
        }
        std::printf("  %s: the seed scatter is correlated along the curve over %s%s (1/e of the correlation)%s\n", test.c_str(),
                    l.reached ? "" : "more than ", length_text(l.length, unit).c_str(), measured.c_str());
    }
    for (const SeedConvergence& c : sc.convergence)
        std::printf("  %s: seeds needed for a mean-CI half width of %.0f %%: %d (observed), %d (1/sqrt(n) law)\n",
                    c.label.c_str(), 100 * c.target, c.n_needed_observed, c.n_needed_predicted);
    return 0;
}

}  // namespace stalk::app
