#include "calib/diagnose.h"
#include "calib/diagnose_profile.h"

#include "core/seeding.h"

#include <gsl/gsl_blas.h>
#include <gsl/gsl_cdf.h>
#include <gsl/gsl_multifit_nlinear.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <sstream>
#include <stdexcept>

namespace stalk {

namespace {
constexpr std::uint64_t kNoiseTag = 0xD1A6;
constexpr std::uint64_t kHoldoutTag = 0xD1A7;

}  // namespace

namespace detail {
std::string fmt(double v, int prec) {
    std::ostringstream s;
    s.precision(prec);
    s << v;
    return s.str();
}
}  // namespace detail
using detail::fmt;

void validate(const DiagnoseOptions& o) {
    auto bad = [](const std::string& field, const std::string& rule, const std::string& got) {
        throw std::invalid_argument("diagnosis." + field + " must " + rule + " (got " + got + ")");
    };
    if (o.seeds.empty()) bad("seeds", "hold at least one seed", "an empty list");
    if (o.noise_members < 3) bad("noise_members", "be >= 3", std::to_string(o.noise_members));
    if (!(o.alpha > 0 && o.alpha < 1)) bad("alpha", "lie in (0, 1)", fmt(o.alpha));
    if (o.max_effects < 0) bad("max_effects", "be >= 0", std::to_string(o.max_effects));
    if (o.refit_iterations < 1) bad("refit_iterations", "be >= 1", std::to_string(o.refit_iterations));
    if (!(o.theta_step > 0 && o.theta_step < 1)) bad("theta_step", "lie in (0, 1)", fmt(o.theta_step));
    if (!(o.noise_floor > 0 && o.noise_floor < 1)) bad("noise_floor", "lie in (0, 1)", fmt(o.noise_floor));
    if (o.mc_draws < 100) bad("mc_draws", "be >= 100", std::to_string(o.mc_draws));
    if (!(o.polish_tolerance >= 1)) bad("polish_tolerance", "be >= 1", fmt(o.polish_tolerance));
    if (o.profile_points < 0 || o.profile_points > 9) bad("profile_points", "lie in [0, 9]", std::to_string(o.profile_points));
    if (o.profile_candidates < 1) bad("profile_candidates", "be >= 1", std::to_string(o.profile_candidates));
    if (o.fallback_candidates < 0 || o.fallback_candidates > 8) bad("fallback_candidates", "lie in [0, 8]", std::to_string(o.fallback_candidates));
    if (!(o.min_error_gain >= 0 && o.min_error_gain <= 10)) bad("min_error_gain", "lie in [0, 10]", fmt(o.min_error_gain));
    if (o.cutting_seeds < 1 || o.cutting_seeds > 64) bad("cutting_seeds", "lie in [1, 64]", std::to_string(o.cutting_seeds));
    if (o.profile_expand < 0 || o.profile_expand > 10) bad("profile_expand", "lie in [0, 10]", std::to_string(o.profile_expand));
    if (!(o.profile_neighbour_correlation >= 0 && o.profile_neighbour_correlation <= 1))
        bad("profile_neighbour_correlation", "lie in [0, 1]", fmt(o.profile_neighbour_correlation));
    for (const std::string& c : o.candidates) {
        try {
            (void)effect_info(c);
        } catch (const std::invalid_argument& e) {
            bad("candidates", "name effects of the library", e.what());
        }
    }
}


namespace {

struct Context {
    const DiagnosisModel& model;
    const OutputRows& rows;
    const DiagnoseOptions& opt;
    Eigen::MatrixXd sigma;
    Eigen::LLT<Eigen::MatrixXd> llt;
    Eigen::VectorXd ym;
    std::map<std::vector<double>, Eigen::MatrixXd> cache;  // full point key -> per-seed outputs
    int evaluations = 0;
    std::function<void(const std::string&)> progress;

    void say(const std::string& s) const {
        if (progress) progress(s);
    }

    static std::vector<double> key(const ModelPoint& p) {
        std::vector<double> k = p.theta;
        const std::vector<EffectInfo>& lib = effect_library();
        for (const auto& [name, g] : p.effects) {
            const auto it = std::find_if(lib.begin(), lib.end(), [&](const EffectInfo& e) { return e.name == name; });
            k.push_back(static_cast<double>(1000 + (it - lib.begin())));  // tags the effect
            k.push_back(g);
        }
        return k;
    }

    ModelPoint clamp(ModelPoint p) const {
        for (std::size_t i = 0; i < p.theta.size(); ++i)
            p.theta[i] = std::clamp(p.theta[i], model.theta_lower[i], model.theta_upper[i]);
        for (auto& [name, g] : p.effects) {
            const EffectInfo& e = effect_info(name);
            g = std::clamp(g, e.lower, e.upper);
        }
        return p;
    }

    /// Per-seed outputs of each point (cached); runs the missing ones as one batch.
    std::vector<Eigen::MatrixXd> run(std::vector<ModelPoint> points) {
        for (ModelPoint& p : points) p = clamp(p);
        std::vector<ModelPoint> missing;
        std::vector<std::vector<double>> keys;
        for (const ModelPoint& p : points) {
            const std::vector<double> k = key(p);
            if (!cache.count(k) && std::find(keys.begin(), keys.end(), k) == keys.end()) {
                missing.push_back(p);
                keys.push_back(k);
            }
        }
        if (!missing.empty()) {
            const std::vector<Eigen::MatrixXd> res = model.run(missing, opt.seeds);
            for (std::size_t i = 0; i < missing.size(); ++i) cache[keys[i]] = res[i];
            evaluations += static_cast<int>(missing.size());
        }
        std::vector<Eigen::MatrixXd> out;
        for (const ModelPoint& p : points) out.push_back(cache.at(key(p)));
        return out;
    }

    Eigen::VectorXd whiten(const Eigen::VectorXd& v) const { return llt.matrixL().solve(v); }

    FitState state(const ModelPoint& p_in, const std::vector<double>& gamma_se) {
        const ModelPoint p = clamp(p_in);
        const Eigen::MatrixXd Y = run({p})[0];
        FitState s;
        s.theta = p.theta;
        for (const auto& [name, g] : p.effects) {
            s.effects.push_back(name);
            s.gamma.push_back(g);
        }
        s.gamma_se = gamma_se;
        s.gamma_se.resize(s.gamma.size(), 0.0);
        const Eigen::Index n = Y.rows(), ns = Y.cols();
        const Eigen::VectorXd mean = Y.rowwise().mean();
        const Eigen::VectorXd r = ym - mean;
        const Eigen::VectorXd z = whiten(r);
        s.mean.assign(mean.data(), mean.data() + n);
        s.residual.assign(r.data(), r.data() + n);
        s.whitened.assign(z.data(), z.data() + n);
        for (Eigen::Index i = 0; i < n; ++i) {
            // seed part of Sigma_ii is C_ii (1/n_s + 1/n_m): recover C_ii/n_s from it is not possible once
            // the measured part is mixed in; use the seed spread of these runs instead
            double v = 0;
            if (ns > 1) v = (Y.row(i).array() - mean(i)).square().sum() / static_cast<double>(ns - 1) / static_cast<double>(ns);
            s.mean_se.push_back(std::sqrt(v));
        }
        s.chi2 = z.squaredNorm();
        s.n = static_cast<int>(n);
        s.k = static_cast<int>(p.theta.size() + p.effects.size());
        // Gaussian information criteria with Sigma known up to a scale (profiled): n ln(chi2/n) + penalty
        s.bic = s.n * std::log(std::max(s.chi2, 1e-300) / s.n) + s.k * std::log(static_cast<double>(s.n));
        s.aic = s.n * std::log(std::max(s.chi2, 1e-300) / s.n) + 2.0 * s.k;
        for (const std::string t : {"bending", "compression", "cutting"}) {
            const std::vector<std::size_t> idx = rows.rows_of(t);
            if (idx.empty()) continue;
            // the error's normaliser: the measured sd (cutting; |y_m| without one), the measured peak (curves)
            double scale = 0;
            if (t == "cutting") {
                const double sd = rows.measured_sd[idx[0]];
                scale = sd > 0 ? sd : std::abs(ym(idx[0]));
            } else {
                for (std::size_t i : idx) scale = std::max(scale, std::abs(ym(i)));
            }
            scale = std::max(scale, 1e-300);
            auto error_of = [&](const Eigen::VectorXd& m) {
                if (t == "cutting") return std::abs(m(idx[0]) - ym(idx[0])) / scale;
                double ss = 0;
                for (std::size_t i : idx) ss += (m(i) - ym(i)) * (m(i) - ym(i));
                return std::sqrt(ss / static_cast<double>(idx.size())) / scale;
            };
            TestError e;
            e.test = t;
            e.points = static_cast<int>(idx.size());
            e.error = error_of(mean);
            if (ns > 1) {  // jackknife over the seeds
                std::vector<double> loo;
                for (Eigen::Index k = 0; k < ns; ++k) loo.push_back(error_of((mean * ns - Y.col(k)) / static_cast<double>(ns - 1)));
                double lm = 0;
                for (double v : loo) lm += v;
                lm /= static_cast<double>(ns);
                double ss = 0;
                for (double v : loo) ss += (v - lm) * (v - lm);
                e.error_se = std::sqrt(static_cast<double>(ns - 1) / static_cast<double>(ns) * ss);
            }
            {
                // the error of the noise alone (TestError::noise_error): the expected mean square of r is
                // the mean of Sigma_ii
                double vs = 0;
                for (std::size_t i : idx) vs += sigma(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(i));
                e.noise_error = std::sqrt(vs / static_cast<double>(idx.size())) / scale;
            }
            // chi2 of the block
            const Eigen::MatrixXd B = sigma(idx, idx);
            const Eigen::VectorXd rb = r(idx);
            const Eigen::LLT<Eigen::MatrixXd> block(B);
            e.chi2 = rb.dot(block.solve(rb));
            // the block's innovations L_B^-1 r_B: white under "no misfit" whatever the correlation along the
            // curve, so the residual's noise tests use them (ResidualStats::decorrelated)
            const Eigen::VectorXd zb = block.matrixL().solve(rb);
            s.errors.push_back(e);
            std::vector<double> x, meas, sim, sig;
            std::vector<int> br;
            for (std::size_t i : idx) {
                x.push_back(rows.x[i]);
                meas.push_back(ym(static_cast<Eigen::Index>(i)));
                sim.push_back(mean(static_cast<Eigen::Index>(i)));
                sig.push_back(std::sqrt(sigma(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(i))));
                br.push_back(rows.branch[i]);
            }
            s.residual_stats.push_back(residual_stats(t, x, meas, sim, sig, br, opt.alpha,
                                                      std::vector<double>(zb.data(), zb.data() + zb.size())));
        }
        return s;
    }

    // ---- trust-region refit (GSL multifit_nlinear, dogleg) ----
    // Fitted vector q: offsets from the start, the log strengths in log units (theta = centre + q) and
    // the gammas in units of their effect's step (gamma = gamma_centre + q step), so q0 = 0. With unit
    // scaling (D = I) GSL's first trust radius is 0.3 max(1, |D q0|) = 0.3, and the dogleg step honours
    // it (GSL's Levenberg-Marquardt step does not look at the radius): the first step changes a
    // strength by at most 35 %, and the radius grows only while the predicted decrease is confirmed.
    // The seed mean of brittle bonds is rough on the scale of a finite-difference step, and an
    // unbounded first step jumped to a far local minimum (S_S 22 -> 428 MPa in a test whose truth is
    // 20 MPa).
    struct Fit {
        Context* ctx;
        std::vector<std::string> effects;
        std::size_t nt;
        std::vector<double> centre;        ///< theta at the start of the refit
        std::vector<double> gamma_centre;  ///< the gammas at the start [effect unit]
        double gamma(std::size_t j, double qj) const { return gamma_centre[j] + qj * effect_info(effects[j]).step; }
        ModelPoint point(const gsl_vector* q) const {
            ModelPoint p;
            for (std::size_t i = 0; i < nt; ++i) p.theta.push_back(centre[i] + gsl_vector_get(q, i));
            for (std::size_t j = 0; j < effects.size(); ++j) p.effects.emplace_back(effects[j], gamma(j, gsl_vector_get(q, nt + j)));
            return p;
        }
    };
    static void residual_into(Context& c, const Eigen::MatrixXd& Y, gsl_vector* f) {
        const Eigen::VectorXd z = c.whiten(Y.rowwise().mean() - c.ym);
        for (Eigen::Index i = 0; i < z.size(); ++i) gsl_vector_set(f, static_cast<std::size_t>(i), z(i));
    }
    static int f_cb(const gsl_vector* q, void* data, gsl_vector* f) {
        Fit& fit = *static_cast<Fit*>(data);
        try {
            residual_into(*fit.ctx, fit.ctx->run({fit.point(q)})[0], f);
        } catch (const std::runtime_error& e) {  // a blown-up trial point: a large residual, the step is rejected
            fit.ctx->say(std::string("  trial point failed (rejected): ") + e.what());
            for (std::size_t i = 0; i < f->size; ++i) gsl_vector_set(f, i, 1e6);
        }
        return GSL_SUCCESS;
    }
    static int df_cb(const gsl_vector* q, void* data, gsl_matrix* J) {
        Fit& fit = *static_cast<Fit*>(data);
        Context& c = *fit.ctx;
        const std::size_t k = q->size;
        std::vector<ModelPoint> pts{fit.point(q)};
        std::vector<double> h(k);
        for (std::size_t i = 0; i < k; ++i) {
            gsl_vector* qq = gsl_vector_alloc(k);
            gsl_vector_memcpy(qq, q);
            double step = i < fit.nt ? c.opt.theta_step : 1.0;
            const double v = gsl_vector_get(q, i);
            if (i < fit.nt) {
                if (fit.centre[i] + v + step > c.model.theta_upper[i]) step = -step;
            } else {
                const EffectInfo& e = effect_info(fit.effects[i - fit.nt]);
                if (fit.gamma(i - fit.nt, v + step) > e.upper) step = -step;
            }
            gsl_vector_set(qq, i, v + step);
            pts.push_back(fit.point(qq));
            h[i] = step;
            gsl_vector_free(qq);
        }
        std::vector<Eigen::MatrixXd> Y;
        try {
            Y = c.run(pts);
        } catch (const std::runtime_error& e) {
            c.say(std::string("  Jacobian point failed: ") + e.what());
            return GSL_EBADFUNC;
        }
        const Eigen::VectorXd z0 = c.whiten(Y[0].rowwise().mean() - c.ym);
        for (std::size_t i = 0; i < k; ++i) {
            const Eigen::VectorXd zi = c.whiten(Y[i + 1].rowwise().mean() - c.ym);
            for (Eigen::Index r = 0; r < zi.size(); ++r) gsl_matrix_set(J, static_cast<std::size_t>(r), i, (zi(r) - z0(r)) / h[i]);
        }
        return GSL_SUCCESS;
    }

    /// Refit theta and the gammas of `start` by the dogleg trust-region method; returns the state at the optimum.
    FitState refit(const ModelPoint& start_in) {
        const ModelPoint start = clamp(start_in);
        const std::size_t nt = start.theta.size(), ne = start.effects.size(), k = nt + ne, n = rows.size();
        Fit fit{this, {}, nt, start.theta, {}};
        for (const auto& [name, g] : start.effects) {
            fit.effects.push_back(name);
            fit.gamma_centre.push_back(g);
        }
        if (n < k) throw std::runtime_error("diagnose: fewer data rows than parameters to fit");
        gsl_multifit_nlinear_fdf fdf;
        fdf.f = f_cb;
        fdf.df = df_cb;
        fdf.fvv = nullptr;
        fdf.n = n;
        fdf.p = k;
        fdf.params = &fit;
        gsl_multifit_nlinear_parameters prm = gsl_multifit_nlinear_default_parameters();
        prm.scale = gsl_multifit_nlinear_scale_levenberg;  // D = I: a first step of at most 0.3 (see Fit)
        prm.trs = gsl_multifit_nlinear_trs_dogleg;
        gsl_multifit_nlinear_workspace* w = gsl_multifit_nlinear_alloc(gsl_multifit_nlinear_trust, &prm, n, k);
        gsl_vector* q0 = gsl_vector_alloc(k);
        gsl_vector_set_zero(q0);
        gsl_multifit_nlinear_init(q0, &fdf, w);
        int info = 0;
        const int status = gsl_multifit_nlinear_driver(static_cast<std::size_t>(opt.refit_iterations), 1e-3, 1e-8, 1e-6,
                                                       nullptr, nullptr, &info, w);
        if (status != GSL_SUCCESS && status != GSL_EMAXITER && status != GSL_ENOPROG)
            say(std::string("  refit stopped: ") + gsl_strerror(status));
        const gsl_vector* q = gsl_multifit_nlinear_position(w);
        const ModelPoint best = clamp(fit.point(q));
        // uncertainty from the last Jacobian
        gsl_matrix* covar = gsl_matrix_alloc(k, k);
        gsl_multifit_nlinear_covar(gsl_multifit_nlinear_jac(w), 0.0, covar);
        std::vector<double> gse;
        FitState s0 = state(best, {});
        s0.refit_iterations = static_cast<int>(gsl_multifit_nlinear_niter(w));
        // the move of the point the state is made at (clamped to the bounds: GSL's own position can drift
        // past a bound, where the clamped objective is flat), in the refit's scaled coordinates
        double moved2 = 0;
        for (std::size_t i = 0; i < nt; ++i) moved2 += (best.theta[i] - start.theta[i]) * (best.theta[i] - start.theta[i]);
        for (std::size_t j = 0; j < ne; ++j) {
            const double dg = (best.effects[j].second - start.effects[j].second) / effect_info(fit.effects[j]).step;
            moved2 += dg * dg;
        }
        s0.refit_step = std::sqrt(moved2);
        // (GSL's driver returns GSL_EMAXITER with info GSL_ENOPROG when its first iteration found no step
        // that lowers chi2; on success info 1 = small step, 2 = small gradient)
        s0.refit_status = status == GSL_SUCCESS ? (info == 1 ? "converged (small step)" : info == 2 ? "converged (small gradient)" : "converged")
                          : status == GSL_EMAXITER && info == GSL_ENOPROG ? "no step lowered chi2"
                          : status == GSL_EMAXITER                        ? "iteration limit"
                                                                          : gsl_strerror(status);
        const double scale = s0.n > static_cast<int>(k) ? std::max(1.0, std::sqrt(s0.chi2 / (s0.n - static_cast<double>(k)))) : 1.0;
        for (std::size_t j = 0; j < ne; ++j)
            gse.push_back(std::sqrt(std::max(0.0, gsl_matrix_get(covar, nt + j, nt + j))) * effect_info(fit.effects[j]).step * scale);
        s0.gamma_se = gse;
        gsl_matrix_free(covar);
        gsl_vector_free(q0);
        gsl_multifit_nlinear_free(w);
        // Whether it moved at all (known since session 14: a confirmed seating refit on the bundled data had
        // never left its profile's size, which nothing said)
        say("    refit: " + std::to_string(s0.refit_iterations) + " iteration(s), " + s0.refit_status + ", moved " +
            fmt(s0.refit_step, 3) + " from its start (scaled)" + (s0.refit_stayed() ? ": it stayed at its start" : ""));
        return s0;
    }
};

ModelPoint point_of(const FitState& s) {
    ModelPoint p;
    p.theta = s.theta;
    for (std::size_t j = 0; j < s.effects.size(); ++j) p.effects.emplace_back(s.effects[j], s.gamma[j]);
    return p;
}

/// Confirmation of a round whose refit is in R.after: the refitted point without the new effect
/// (DiagnosisRound::base_refitted), confirm(), and the held-out seeds when it confirms (DiagnoseOptions::holdout).
void judge_round(Context& ctx, DiagnosisRound& R, const std::string& effect, bool earlier_effects,
                 const std::vector<std::uint64_t>& holdout_seeds) {
    {
        // the refitted point without the new effect (DiagnosisRound::base_refitted)
        ModelPoint kept = point_of(R.after);
        kept.effects.pop_back();
        std::vector<double> se = R.after.gamma_se;  // the earlier effects' se as fitted with the new one
        se.resize(kept.effects.size());
        try {
            R.base_refitted = ctx.state(kept, se);
            R.base_refitted_run = true;
        } catch (const std::runtime_error& e) {  // the reference stays the base
            ctx.say(std::string("  the refitted point without ") + effect + " failed: " + e.what());
        }
        if (&R.reference() == &R.base_refitted)
            ctx.say("  the refitted point without " + effect + ": chi2 " + fmt(R.base_refitted.chi2) + " (the reference: the " +
                    (earlier_effects ? std::string("strengths and earlier effects") : std::string("strengths")) +
                    " improved too)");
    }
    confirm(R, ctx.opt.alpha, ctx.opt.min_error_gain);
    if (R.confirmed && ctx.opt.holdout) {
        // the gain on seeds the fit never saw (DiagnoseOptions::holdout)
        R.holdout_run = true;
        ctx.evaluations += 2;
        try {
            const std::vector<Eigen::MatrixXd> H = ctx.model.run({point_of(R.reference()), point_of(R.after)}, holdout_seeds);
            R.holdout_chi2_reference = ctx.whiten(H[0].rowwise().mean() - ctx.ym).squaredNorm();
            R.holdout_chi2_after = ctx.whiten(H[1].rowwise().mean() - ctx.ym).squaredNorm();
        } catch (const std::runtime_error& e) {  // a point that blows up on other seeds is not confirmed
            ctx.say(std::string("  a held-out run failed (not confirmed): ") + e.what());
            R.holdout_failed = true;
            R.holdout_chi2_reference = R.holdout_chi2_after = NAN;
        }
        confirm(R, ctx.opt.alpha, ctx.opt.min_error_gain);
        ctx.say("  on " + std::to_string(holdout_seeds.size()) + " held-out seeds: chi2 " + fmt(R.holdout_chi2_reference) +
                " -> " + fmt(R.holdout_chi2_after) + ", dBIC " + fmt(R.holdout_delta_bic) +
                (R.holdout_passed ? "" : " (the gain does not hold on other seeds)"));
    }
}

}  // namespace

void check_start(const DiagnosisModel& model, const std::vector<double>& theta0) {
    if (theta0.size() != model.theta_names.size())
        throw std::invalid_argument("diagnose: theta0 has " + std::to_string(theta0.size()) + " entries, the model " +
                                    std::to_string(model.theta_names.size()));
    for (std::size_t k = 0; k < theta0.size() && k < model.theta_lower.size() && k < model.theta_upper.size(); ++k)
        if (!(theta0[k] >= model.theta_lower[k] - 1e-12 && theta0[k] <= model.theta_upper[k] + 1e-12)) {
            const std::string& n = model.theta_names[k];
            throw std::invalid_argument("diagnose: the starting " + (n.rfind("log_", 0) == 0 ? n.substr(4) : n) + " " +
                                        fmt(std::exp(theta0[k])) + " lies outside the bounds [" + fmt(std::exp(model.theta_lower[k])) +
                                        ", " + fmt(std::exp(model.theta_upper[k])) + "] of the configuration (/calibration)");
        }
}

Diagnosis diagnose(const DiagnosisModel& model, const OutputRows& rows, const std::vector<double>& theta0,
                   const DiagnoseOptions& opt, const std::function<void(const std::string&)>& progress) {
    validate(opt);
    struct HandlerGuard {  // GSL's default handler aborts; report through return codes instead
        gsl_error_handler_t* old = gsl_set_error_handler_off();
        ~HandlerGuard() { gsl_set_error_handler(old); }
    } guard;
    const auto t0 = std::chrono::steady_clock::now();
    check_start(model, theta0);
    if (model.cutting_seeds != opt.cutting_seeds)
        throw std::invalid_argument("diagnose: the model runs " + std::to_string(model.cutting_seeds) +
                                    " cutting specimens per seed but /diagnosis/cutting_seeds is " + std::to_string(opt.cutting_seeds) +
                                    " (build the model with lab_model(..., cutting_seeds))");
    Diagnosis d;
    d.theta_names = model.theta_names;
    d.rows = rows;
    d.options = opt;
    std::vector<EffectInfo> pool;
    if (opt.candidates.empty())
        pool = effect_library();
    else
        for (const std::string& c : opt.candidates) pool.push_back(effect_info(c));
    for (const std::string& f : model.fitted_effects) {
        const auto it = std::find_if(pool.begin(), pool.end(), [&](const EffectInfo& e) { return e.name == f; });
        if (it == pool.end()) continue;
        pool.erase(it);
        d.not_screened.push_back(f);
        if (progress) progress("diagnose: " + f + " is a fitted parameter of the calibration, not screened as an effect");
    }

    Context ctx{model, rows, opt, {}, {}, {}, {}, 0, progress};
    ctx.ym = Eigen::Map<const Eigen::VectorXd>(rows.measured.data(), static_cast<Eigen::Index>(rows.size()));

    // 1. noise: the model's seed covariance at the starting point from a separate ensemble
    for (int k = 0; k < opt.noise_members; ++k) d.noise_seeds.push_back(derive_seed(opt.noise_base_seed, static_cast<std::uint64_t>(k), kNoiseTag));
    for (std::size_t k = 0; opt.holdout && k < opt.seeds.size(); ++k) d.holdout_seeds.push_back(derive_seed(opt.noise_base_seed, k, kHoldoutTag));
    ctx.say("noise ensemble: " + std::to_string(opt.noise_members) + " seeds at the calibrated point");
    const Eigen::MatrixXd noise = model.run({ModelPoint{theta0, {}}}, d.noise_seeds)[0];
    ctx.evaluations += 1;
    const Eigen::MatrixXd C = shrunk_covariance(noise, d.shrinkage);
    const Eigen::MatrixXd centred = noise.colwise() - noise.rowwise().mean();
    const Eigen::MatrixXd C_sample = centred * centred.transpose() / static_cast<double>(std::max<Eigen::Index>(1, noise.cols() - 1));
    d.sigma = noise_covariance(rows, C, static_cast<int>(opt.seeds.size()), opt.noise_floor, &d.excess_correlation, &C_sample);
    ctx.sigma = d.sigma;
    ctx.llt.compute(d.sigma);
    if (ctx.llt.info() != Eigen::Success) throw std::runtime_error("diagnose: the noise covariance is not positive definite");

    // 2. the base model at its best (chi2) strengths
    ctx.say("base model: " + std::string(opt.polish ? "refitting the strengths on chi2" : "at the given strengths"));
    d.calibrated = ctx.state(ModelPoint{theta0, {}}, {});
    FitState current = d.calibrated;
    if (opt.polish) {
        // The chi2 refit weights rows by the whitened noise; with a large effect missing it can buy chi2 with
        // strengths that move the tests away from the data (hidden compliance and seating: S_T 37 -> 6.7 MPa,
        // chi2 12 100 -> 1 830, geometric error 0.51 -> 1.41, cutting z 0.5 -> 9.1), and the screening then
        // sees a residual the strengths have bent out of shape. chi2 is the likelihood, so the polished
        // point is the base model unless the geometric mean of the per-test errors (the confirmation rule's
        // measure, over all tests) grows by more than polish_tolerance: a gross failure, not a trade within
        // the noise (hidden compliance and pith core: 0.415 -> 0.491 through a cutting z 0.60 -> 1.04, both
        // inside the measured sd, and the polished point is the better start there).
        d.polished = ctx.refit(ModelPoint{theta0, {}});
        d.polish_accepted = keep_polish(d.calibrated, d.polished, opt.polish_tolerance);
        if (d.polish_accepted)
            current = d.polished;
        else
            ctx.say("  polish refused: chi2 " + fmt(d.calibrated.chi2) + " -> " + fmt(d.polished.chi2) +
                    " but the error (geometric mean over tests) rises " + fmt(d.calibrated.geometric_error("", &d.polished)) + " -> " +
                    fmt(d.polished.geometric_error("", &d.calibrated)) + ", more than polish_tolerance " + fmt(opt.polish_tolerance) +
                    " x; the base model is the calibrated one");
    }
    d.initial = current;
    ctx.say("  chi2 " + fmt(current.chi2) + " over " + std::to_string(current.n) + " rows, error (geometric mean over tests) " +
            fmt(current.geometric_error()));

    // 3. rounds of screening and confirmation
    std::vector<EffectInfo> remaining = pool;
    for (int round = 0; round < opt.max_effects && !remaining.empty(); ++round) {
        DiagnosisRound R;
        R.round = round + 1;
        R.before = current;
        const ModelPoint base = point_of(current);
        std::vector<ModelPoint> pts{base};
        const std::size_t nt = base.theta.size();
        for (std::size_t i = 0; i < nt; ++i) {
            ModelPoint p = base;
            p.theta[i] += (p.theta[i] + opt.theta_step > model.theta_upper[i] ? -1 : 1) * opt.theta_step;
            pts.push_back(p);
        }
        for (const EffectInfo& e : remaining) {
            ModelPoint p = base;
            p.effects.emplace_back(e.name, e.step);
            pts.push_back(p);
        }
        ctx.say("round " + std::to_string(round + 1) + ": screening " + std::to_string(remaining.size()) + " effects (" +
                std::to_string(pts.size()) + " model points)");
        const std::vector<Eigen::MatrixXd> Y = ctx.run(pts);
        const Eigen::VectorXd m0 = Y[0].rowwise().mean();
        const Eigen::Index n = m0.size();
        Eigen::MatrixXd J(n, static_cast<Eigen::Index>(nt)), S(n, static_cast<Eigen::Index>(remaining.size()));
        for (std::size_t i = 0; i < nt; ++i) J.col(static_cast<Eigen::Index>(i)) = (Y[1 + i].rowwise().mean() - m0) / (pts[1 + i].theta[i] - base.theta[i]);
        // effects active in the model are fitted parameters too: their directions are projected out as well
        for (std::size_t j = 0; j < remaining.size(); ++j)
            S.col(static_cast<Eigen::Index>(j)) = (Y[1 + nt + j].rowwise().mean() - m0) / remaining[j].step;
        Eigen::MatrixXd Jall = J;
        if (!base.effects.empty()) {
            std::vector<ModelPoint> gp;
            for (std::size_t j = 0; j < base.effects.size(); ++j) {
                ModelPoint p = base;
                const EffectInfo& e = effect_info(p.effects[j].first);
                p.effects[j].second += (p.effects[j].second + e.step > e.upper ? -1 : 1) * e.step;
                gp.push_back(p);
            }
            const std::vector<Eigen::MatrixXd> G = ctx.run(gp);
            Jall.conservativeResize(n, static_cast<Eigen::Index>(nt + gp.size()));
            for (std::size_t j = 0; j < gp.size(); ++j)
                Jall.col(static_cast<Eigen::Index>(nt + j)) = (G[j].rowwise().mean() - m0) / (gp[j].effects[j].second - base.effects[j].second);
        }
        R.candidates = score_candidates(d.sigma, ctx.ym - m0, Jall, S, remaining, derive_seed(opt.mc_seed, static_cast<std::uint64_t>(round)), opt.mc_draws, opt.alpha);
        for (CandidateScore& c : R.candidates)
            for (std::size_t j = 0; j < remaining.size(); ++j)
                if (remaining[j].name == c.effect)
                    c.resolution = sensitivity_resolution(Y[0], Y[1 + nt + j], [&ctx](const Eigen::VectorXd& v) { return ctx.whiten(v); });
        for (const CandidateScore& c : R.candidates)
            ctx.say("  " + std::to_string(c.rank) + ". " + c.effect + "  t " + fmt(c.t, 3) + "  p " + fmt(c.p, 3) +
                    "  p_adj " + fmt(c.p_adjusted, 3) + "  unabsorbed " + fmt(c.unabsorbed, 2) + "  detectable from " +
                    (std::isfinite(c.detection_limit) ? fmt(c.detection_limit, 3) + " " + effect_info(c.effect).unit : "-") +
                    (detectable_in_bounds(c) ? "" : " (beyond its bounds)") +
                    (c.resolved() ? "" : " (sensitivity not resolved above the seed noise, resolution " + fmt(c.resolution, 2) + ")"));
        {
            const CandidateScore& c = R.candidates.front();
            R.remainder_p = c.dof > 0 ? gsl_cdf_chisq_Q(c.dispersion * c.dof, c.dof) : 1.0;
        }
        if (!(R.candidates.front().p_adjusted < opt.alpha)) {
            if (!(opt.continue_on_structure && !d.found.empty() && R.remainder_p < opt.alpha)) {
                ctx.say("  nothing significant at alpha " + fmt(opt.alpha) + " (remainder: dispersion " +
                        fmt(R.candidates.front().dispersion, 3) + ", p " + fmt(R.remainder_p, 3) + ")");
                d.rounds.push_back(std::move(R));
                break;
            }
            R.structure_driven = true;
            ctx.say("  no score significant, but the remainder is (dispersion " + fmt(R.candidates.front().dispersion, 3) +
                    " on " + fmt(R.candidates.front().dof, 3) + " dof, p " + fmt(R.remainder_p, 3) +
                    "): the first effect's misfit may hide another; trying " + R.candidates.front().effect);
        }
        if (opt.profile_points > 0) {
            const detail::ProfileContext pc{opt, ctx.ym, [&ctx](const std::vector<ModelPoint>& p) { return ctx.run(p); },
                                            [&ctx](const Eigen::VectorXd& v) { return ctx.whiten(v); },
                                            [&ctx](const std::string& line) { ctx.say(line); }};
            detail::profile(pc, R.candidates, base, Jall, m0, R.structure_driven);
        }
        if (R.structure_driven && !(R.candidates.front().profiled && R.candidates.front().profile_gain > 0)) {
            ctx.say("  " + R.candidates.front().effect + " removes none of the remainder at the sizes profiled: stopping");
            R.structure_driven = false;
            d.rounds.push_back(std::move(R));
            break;
        }
        // The candidates the round tries, in order: its choice, then after each refusal the next significant
        // one (DiagnoseOptions::fallback_candidates), skipping those the profile found to remove nothing.
        std::vector<std::size_t> order{0};
        if (!R.structure_driven)
            for (std::size_t k = 1; k < R.candidates.size() && static_cast<int>(order.size()) <= opt.fallback_candidates; ++k) {
                const CandidateScore& c = R.candidates[k];
                if (c.p_adjusted < opt.alpha && !(c.profiled && !(c.profile_gain > 0))) order.push_back(k);
            }
        const DiagnosisRound screening = R;  // what the attempts of the round share
        bool confirmed = false;
        for (std::size_t a = 0; a < order.size() && !confirmed; ++a) {
            if (a > 0) {
                R = screening;
                R.attempt = static_cast<int>(a) + 1;
                R.before = current;
                ctx.say("  " + d.rounds.back().chosen + " refused; trying the next significant candidate, " +
                        R.candidates[order[a]].effect + " (rank " + std::to_string(R.candidates[order[a]].rank) + ")");
            }
            const CandidateScore& top = R.candidates[order[a]];
            const ModelPoint from = point_of(current);  // the base, or the refitted point a refused attempt left
            R.chosen = top.effect;
            R.chosen_look_alikes = look_alikes(R.candidates, top.effect);
            if (!R.chosen_look_alikes.empty()) ctx.say("  note: " + look_alike_note(top.effect, R.chosen_look_alikes));
            const EffectInfo& info = effect_info(top.effect);
            double g0 = top.profiled ? top.profile_gamma : std::clamp(top.gamma_linear, info.lower, info.upper);
            if (info.one_sided() && g0 < 0.5 * info.step) g0 = 0.5 * info.step;
            ModelPoint start = from;
            start.effects.emplace_back(top.effect, g0);
            ctx.say("  refitting with " + top.effect + " from gamma " + fmt(g0) + " " + info.unit);
            R.after = ctx.refit(start);
            if (!from.effects.empty()) {
                // The effects found before were fitted while this one was missing and may have taken its part
                // (example study, compliance 5e-6 m/N + seating 6e-4 m hidden: seating alone refitted to 1.35e-3,
                // and a refit from there with compliance added stayed in that valley: chi2 701 -> 670). A second
                // start splits the misfit the other way, the earlier effects at half their sizes and this one at
                // twice its start size; the lower chi2 wins (there: 33.8, seating 6.66e-4, compliance 5.09e-6).
                ModelPoint split = from;
                for (auto& e : split.effects) e.second *= 0.5;
                split.effects.emplace_back(top.effect, std::clamp(2.0 * g0, info.lower, info.upper));
                ctx.say("  refitting again from the split start (earlier effects x 0.5, " + top.effect + " x 2)");
                try {
                    FitState alt = ctx.refit(split);
                    ctx.say("    chi2 " + fmt(alt.chi2) + " from the split start, " + fmt(R.after.chi2) + " from the first");
                    if (alt.chi2 < R.after.chi2) {
                        R.after = std::move(alt);
                        R.split_start = true;
                    }
                } catch (const std::runtime_error& e) {
                    ctx.say(std::string("    the split start failed (the first start stands): ") + e.what());
                }
            }
            judge_round(ctx, R, top.effect, !from.effects.empty(), d.holdout_seeds);
            const FitState& ref = R.reference();
            {
                // each test's error at both ends (which test a refit trades against which is then in the log)
                std::string per_test;
                for (std::size_t t = 0; t < ref.errors.size() && t < R.after.errors.size(); ++t)
                    per_test += (per_test.empty() ? "" : ", ") + ref.errors[t].test + " " + fmt(ref.errors[t].error) +
                                " -> " + fmt(R.after.errors[t].error) + " (noise " + fmt(R.after.errors[t].noise_error, 2) + ")";
                ctx.say("    per-test errors " + per_test);
            }
            ctx.say("  " + top.effect + " = " + fmt(R.after.gamma.back()) + " +- " + fmt(R.after.gamma_se.back()) + " " +
                    info.unit + ", chi2 " + fmt(ref.chi2) + " -> " + fmt(R.after.chi2) + ", dBIC " + fmt(R.delta_bic) +
                    ", error (geometric mean over " + info.acts_on + ") " + fmt(ref.geometric_error(info.acts_on, &R.after)) +
                    " -> " + fmt(R.after.geometric_error(info.acts_on, &ref)) +
                    (R.confirmed              ? " (confirmed)"
                     : !R.error_improved      ? (R.error_gain < 0    ? " (not confirmed: the error rises)"
                                                 : R.error_gain == 0 ? " (not confirmed: every error is inside its noise at both ends)"
                                                                  : " (not confirmed: the error falls by " + fmt(R.error_gain) +
                                                                        " in ln, less than min_error_gain x its standard error, " +
                                                                        fmt(R.error_gain_required) + ")")
                     : !(R.delta_bic < 0)     ? " (not confirmed: BIC)"
                     : !R.holdout_passed      ? " (not confirmed: not on the held-out seeds)"
                                              : " (not confirmed: the size is not resolved)"));
            confirmed = R.confirmed;
            if (!confirmed && &ref == &R.base_refitted) {
                current = R.base_refitted;
                ctx.say("  the base model becomes the refitted point without " + top.effect + " (chi2 " + fmt(current.chi2) + ")");
            }
            if (confirmed) {
                current = R.after;
                d.found.push_back(top.effect);
                const std::string name = top.effect;
                remaining.erase(std::remove_if(remaining.begin(), remaining.end(), [&](const EffectInfo& e) { return e.name == name; }),
                                remaining.end());
            }
            d.rounds.push_back(std::move(R));
        }
        if (!confirmed) break;
    }
    d.final = current;
    if (d.found.empty()) {
        d.conclusion = "no effect found";
    } else {
        d.conclusion = "found:";
        for (std::size_t j = 0; j < d.final.effects.size(); ++j) {
            d.conclusion += (j ? ", " : " ") + d.final.effects[j] + " = " + fmt(d.final.gamma[j]) + " +- " +
                            fmt(d.final.gamma_se[j]) + " " + effect_info(d.final.effects[j]).unit;
            for (const DiagnosisRound& r : d.rounds)
                if (r.confirmed && r.chosen == d.final.effects[j] && !r.chosen_look_alikes.empty()) {
                    d.conclusion += " (not told apart from";
                    for (const auto& la : r.chosen_look_alikes) d.conclusion += " " + la.first;
                    d.conclusion += ")";
                }
        }
    }
    d.evaluations = ctx.evaluations;
    d.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    ctx.say(d.conclusion);
    return d;
}

}  // namespace stalk
