// The diagnosis's rows and its model on the virtual laboratory (calib/diagnose.h): the measured
// points as output rows, and lab_model, which runs a batch of parameter points x seeds x tests as one
// OpenMP loop of single-threaded simulations.
#include "calib/diagnose.h"
#include "calib/measured_specimens.h"
#include "calib/run_cache.h"

#include "core/seeding.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace stalk {

std::uint64_t cutting_specimen_seed(std::uint64_t seed, int k) {
    constexpr std::uint64_t kTag = 0x637574;  // "cut": the extra cutting specimens of a seed
    return k == 0 ? seed : derive_seed(seed, kTag, static_cast<std::uint64_t>(k));
}

std::vector<std::size_t> OutputRows::rows_of(const std::string& t) const {
    std::vector<std::size_t> r;
    for (std::size_t i = 0; i < test.size(); ++i)
        if (test[i] == t) r.push_back(i);
    return r;
}

OutputRows output_rows(const MeasuredSet& meas) {
    OutputRows rows;
    const double n_set = std::max(1, meas.specimen.n_specimens);
    auto add_curve = [&](const MeasuredCurve& mc, const std::string& t) {
        const Curve c = measured_curve(mc, meas.specimen.diameter_m);
        // rows.x is measured_curve's abscissa: a compression curve over metres becomes fractions of D
        // a curve of specimen files without a stated length: its rows carry the specimens' values, from which
        // noise_covariance estimates the correlation of the scatter the model's own leaves (the length the
        // loader estimated is that of the whole scatter, most of which the model's seed covariance may hold)
        const bool by_specimen = mc.specimens.size() >= 2 && !states_correlation_length(mc);
        std::vector<std::vector<double>> at;  // [specimen][point]
        if (by_specimen) at = specimens_on(mc);
        const double ell = by_specimen ? 0.0 : measured_curve_length(mc, mc.sd_correlation_length, meas.specimen.diameter_m);
        for (std::size_t k = 0; k < c.x.size(); ++k) {
            rows.test.push_back(t);
            rows.x.push_back(c.x[k]);
            rows.branch.push_back(c.branch.empty() ? 0 : c.branch[k]);
            rows.measured.push_back(c.force[k]);
            rows.measured_sd.push_back(mc.y_sd.empty() ? 0.0 : mc.y_sd[k]);
            rows.n_measured.push_back(mc.n_specimens > 0 ? mc.n_specimens : n_set);  // a curve's own count (specimen files)
            rows.sd_correlation_length.push_back(ell);
            std::vector<double> v;
            for (const auto& sp : at) v.push_back(sp[k]);
            rows.specimen_values.push_back(std::move(v));
        }
    };
    if (meas.bending) add_curve(*meas.bending, "bending");
    if (meas.compression) add_curve(*meas.compression, "compression");
    if (meas.cutting_work) {
        rows.test.push_back("cutting");
        rows.x.push_back(0);
        rows.branch.push_back(0);
        rows.measured.push_back(meas.cutting_work->mean);
        rows.measured_sd.push_back(meas.cutting_work->sd);
        rows.n_measured.push_back(std::max(1, meas.cutting_work->n_specimens));
        rows.sd_correlation_length.push_back(0.0);
        rows.specimen_values.emplace_back();
    }
    if (rows.size() == 0) throw std::invalid_argument("diagnose: the measured set " + meas.name + " has no test data");
    return rows;
}

DiagnosisModel lab_model(const LabSetup& lab, const MeasuredSet& meas, const OutputRows& rows, double cov,
                         const ParameterSpace& space, int cutting_seeds, std::shared_ptr<RunCache> cache) {
    if (cutting_seeds < 1) throw std::invalid_argument("lab_model: cutting_seeds must be >= 1 (got " + std::to_string(cutting_seeds) + ")");
    DiagnosisModel m;
    m.cutting_seeds = cutting_seeds;
    for (const std::string& n : space.symbols()) m.theta_names.push_back("log_" + n);  // log_S_C, ... [, log_E] [, log_softening]
    if (space.fit_softening) m.fitted_effects.push_back("softening");
    m.theta_lower = space.lower();
    m.theta_upper = space.upper();
    const bool bend = rows.has("bending"), comp = rows.has("compression"), cut = rows.has("cutting");
    Curve bend_grid, comp_grid;
    if (bend) bend_grid = measured_curve(*meas.bending, meas.specimen.diameter_m);
    if (comp) comp_grid = measured_curve(*meas.compression, meas.specimen.diameter_m);
    const std::vector<std::size_t> rb = rows.rows_of("bending"), rc = rows.rows_of("compression"),
                                   rw = rows.rows_of("cutting");
    const std::size_t nrows = rows.size();
    const std::array<int, 3> order = tests_longest_first(lab);
    m.run = [=](const std::vector<ModelPoint>& points, const std::vector<std::uint64_t>& seeds) {
        const std::size_t np = points.size(), ns = seeds.size();
        std::vector<LabSetup> labs(np);
        std::vector<MaterialSpec> mats(np);
        for (std::size_t p = 0; p < np; ++p) {
            labs[p] = lab;
            for (const auto& [name, g] : points[p].effects) apply_effect(labs[p], name, g);
            std::vector<double> params;
            for (double t : points[p].theta) params.push_back(std::exp(t));
            mats[p] = material_at(labs[p], params, cov, space);
            labs[p].run.progress = nullptr;
            labs[p].run.vtk_dir.clear();
        }
        struct Task {
            std::size_t p, s;
            int test;
            int sub = 0;  ///< cutting: which of the seed's cutting_seeds specimens
        };
        // every run of the longest test first, then the next (LPT, as run_model): a batch of one point and
        // three seeds otherwise ends on a bending run started after the short ones (with the default tests'
        // one-core times, 3.9 / 1.5 / 0.4 s in stalk_bench, a greedy schedule on 2 cores takes 9.7 s in
        // per-seed order and 8.8 s longest first). Each (point, seed)'s cutting specimens keep their order,
        // so the sum below is the same.
        const bool on[3] = {bend, comp, cut};
        std::vector<Task> tasks;
        for (int test : order)
            if (on[test])
                for (std::size_t p = 0; p < np; ++p)
                    for (std::size_t s = 0; s < ns; ++s)
                        for (int k = 0; k < (test == 2 ? cutting_seeds : 1); ++k) tasks.push_back({p, s, test, k});
        std::vector<Eigen::MatrixXd> out(np, Eigen::MatrixXd::Zero(static_cast<Eigen::Index>(nrows), static_cast<Eigen::Index>(ns)));
        std::vector<std::string> failures(tasks.size());
        std::vector<std::exception_ptr> errors(tasks.size());  // what is not a failed simulation (Cancelled)
        std::vector<double> work(tasks.size(), 0.0);           // cutting work per task, averaged in task order below
        // a task's outputs into `out` (curves) or `work` (cutting), from a simulation or from the cache
        const auto store = [&](std::size_t k, const std::vector<double>& f) {
            const Task& t = tasks[k];
            const std::vector<std::size_t>& r = t.test == 0 ? rb : rc;
            if (t.test == 2) work[k] = f[0];
            else
                for (std::size_t i = 0; i < r.size(); ++i) out[t.p](r[i], t.s) = f[i];
        };
        std::vector<std::size_t> to_run;  // the tasks the cache does not answer
        for (std::size_t k = 0; k < tasks.size(); ++k) {
            const Task& t = tasks[k];
            const std::size_t want = t.test == 0 ? rb.size() : t.test == 1 ? rc.size() : 1;
            const std::optional<std::vector<double>> hit =
                cache ? cache->lookup(RunCache::key(t.test, seeds[t.s], t.sub, points[t.p].theta, points[t.p].effects), want)
                      : std::nullopt;
            if (hit) store(k, *hit);
            else to_run.push_back(k);
        }
        std::atomic<bool> unwritable{false};  // the cache cannot be written: the rest of the batch is not run
#pragma omp parallel for schedule(dynamic, 1)
        for (std::ptrdiff_t kk = 0; kk < static_cast<std::ptrdiff_t>(to_run.size()); ++kk) {
            if (unwritable.load(std::memory_order_relaxed)) continue;
            const std::size_t k = to_run[static_cast<std::size_t>(kk)];
            const Task t = tasks[k];
            const LabSetup& L = labs[t.p];
            std::vector<double> f;
            try {
                if (t.test == 0) f = resample(to_curve(run_bending(L.specimen, mats[t.p], L.bending, seeds[t.s], L.run)), bend_grid);
                else if (t.test == 1) f = resample(to_curve(run_compression(L.specimen, mats[t.p], L.compression, seeds[t.s], L.run)), comp_grid);
                else f = {run_cutting(L.specimen, mats[t.p], L.cutting, cutting_specimen_seed(seeds[t.s], t.sub), L.run).cutting_work};
                store(k, f);
            } catch (const std::exception& e) {
                failures[k] = std::string(t.test == 0 ? "bending" : t.test == 1 ? "compression" : "cutting") + " seed " +
                              std::to_string(t.test == 2 ? cutting_specimen_seed(seeds[t.s], t.sub) : seeds[t.s]) + ": " + e.what();
                continue;
            } catch (...) {
                errors[k] = std::current_exception();
                continue;
            }
            try {  // a cache that cannot be written is an error of the run (RunCacheError), not a failed simulation
                if (cache) cache->put(t.test, seeds[t.s], t.sub, points[t.p].theta, points[t.p].effects, f);
            } catch (...) {
                errors[k] = std::current_exception();
                unwritable.store(true, std::memory_order_relaxed);
            }
        }
        rethrow_task_errors(errors);
        for (std::size_t k = 0; k < tasks.size(); ++k)  // out starts at zero; task order fixes the sum's order
            if (tasks[k].test == 2) out[tasks[k].p](rw[0], tasks[k].s) += work[k] / cutting_seeds;
        std::string failure;
        for (const std::string& f : failures)
            if (!f.empty()) failure += (failure.empty() ? "" : "; ") + f;
        if (!failure.empty()) throw std::runtime_error("simulation failed: " + failure);
        return out;
    };
    return m;
}

}  // namespace stalk
