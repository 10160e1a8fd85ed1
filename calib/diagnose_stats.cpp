// The statistics of the residual loop: shrunk seed covariance, noise covariance, projected quasi-
// score tests with the family-wise adjustment and detection limits, and the decision rules (polish,
// per-test errors, confirmation of a refit) (calib/diagnose.h).
#include "calib/diagnose.h"

#include <gsl/gsl_cdf.h>
#include <gsl/gsl_randist.h>
#include <gsl/gsl_rng.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <sstream>
#include <stdexcept>

namespace stalk {
Eigen::MatrixXd shrunk_covariance(const Eigen::MatrixXd& samples, double& lambda) {
    const Eigen::Index p = samples.rows(), N = samples.cols();
    if (N < 2) throw std::invalid_argument("shrunk_covariance: need at least 2 samples");
    const Eigen::VectorXd mean = samples.rowwise().mean();
    const Eigen::MatrixXd c = samples.colwise() - mean;
    Eigen::VectorXd sd(p);
    for (Eigen::Index i = 0; i < p; ++i) sd(i) = std::sqrt(c.row(i).squaredNorm() / static_cast<double>(N - 1));
    Eigen::MatrixXd x = Eigen::MatrixXd::Zero(p, N);  // standardised; rows without spread stay 0
    for (Eigen::Index i = 0; i < p; ++i)
        if (sd(i) > 0) x.row(i) = c.row(i) / sd(i);
    const double n = static_cast<double>(N);
    // Schaefer & Strimmer (2005), target D: r_ij = n/(n-1) wbar_ij, Var(r_ij) = n/(n-1)^3 sum_k (w_kij - wbar_ij)^2
    double num = 0, den = 0;
    Eigen::MatrixXd R = Eigen::MatrixXd::Identity(p, p);
    for (Eigen::Index i = 0; i < p; ++i)
        for (Eigen::Index j = i + 1; j < p; ++j) {
            if (sd(i) == 0 || sd(j) == 0) continue;
            double wbar = 0;
            for (Eigen::Index k = 0; k < N; ++k) wbar += x(i, k) * x(j, k);
            wbar /= n;
            double v = 0;
            for (Eigen::Index k = 0; k < N; ++k) {
                const double d = x(i, k) * x(j, k) - wbar;
                v += d * d;
            }
            const double r = n / (n - 1) * wbar;
            R(i, j) = R(j, i) = r;
            num += n / ((n - 1) * (n - 1) * (n - 1)) * v;
            den += r * r;
        }
    lambda = den > 0 ? std::clamp(num / den, 0.0, 1.0) : 1.0;
    Eigen::MatrixXd C(p, p);
    for (Eigen::Index i = 0; i < p; ++i)
        for (Eigen::Index j = 0; j < p; ++j) C(i, j) = (i == j ? 1.0 : (1 - lambda) * R(i, j)) * sd(i) * sd(j);
    return C;
}

Eigen::MatrixXd noise_covariance(const OutputRows& rows, const Eigen::MatrixXd& seed_cov, int n_seeds,
                                 double noise_floor, std::map<std::string, CorrelationLength>* estimated,
                                 const Eigen::MatrixXd* seed_cov_sample) {
    const Eigen::MatrixXd& Cs = seed_cov_sample ? *seed_cov_sample : seed_cov;  // for the excess's correlation
    if (Cs.rows() != seed_cov.rows() || Cs.cols() != seed_cov.cols())
        throw std::invalid_argument("noise_covariance: the sample seed covariance's size does not match");
    const Eigen::Index n = static_cast<Eigen::Index>(rows.size());
    if (seed_cov.rows() != n || seed_cov.cols() != n)
        throw std::invalid_argument("noise_covariance: covariance size does not match the rows");
    std::map<std::string, double> peak;
    for (std::size_t i = 0; i < rows.size(); ++i) peak[rows.test[i]] = std::max(peak[rows.test[i]], std::abs(rows.measured[i]));
    Eigen::MatrixXd S(n, n);
    for (Eigen::Index i = 0; i < n; ++i)
        for (Eigen::Index j = 0; j < n; ++j) {
            // measured means over n_m specimens and model means over n_s seeds, with the model's correlations
            const double f = 1.0 / n_seeds + 1.0 / std::sqrt(rows.n_measured[i] * rows.n_measured[j]);
            S(i, j) = seed_cov(i, j) * f;
        }
    const bool has_length = !rows.sd_correlation_length.empty();
    if (has_length && rows.sd_correlation_length.size() != rows.size())
        throw std::invalid_argument("noise_covariance: sd_correlation_length has " +
                                    std::to_string(rows.sd_correlation_length.size()) + " values for " +
                                    std::to_string(rows.size()) + " rows");
    // the measured scatter the model's does not explain: its variance at each row ...
    Eigen::VectorXd excess(n);
    for (Eigen::Index i = 0; i < n; ++i) {
        const double nm = rows.n_measured[i];
        excess(i) = std::max(0.0, rows.measured_sd[i] * rows.measured_sd[i] / nm - seed_cov(i, i) / nm);
        const double fl = noise_floor * std::max(peak[rows.test[i]], 1e-300);
        S(i, i) += excess(i) + fl * fl;
    }
    // ... its correlation length per row: stated, or for a test given as specimen files estimated from the
    // specimens' covariance less the model's (the part of the measured scatter the model's leaves)
    std::vector<double> length(static_cast<std::size_t>(n), 0.0);
    if (has_length) length = rows.sd_correlation_length;
    if (rows.specimen_values.size() == rows.size()) {
        std::map<std::string, std::vector<std::size_t>> by_test;
        for (std::size_t i = 0; i < rows.size(); ++i)
            if (rows.specimen_values[i].size() >= 2) by_test[rows.test[i]].push_back(i);
        for (const auto& [t, idx] : by_test) {
            const std::size_t ns = rows.specimen_values[idx.front()].size();
            std::vector<double> x, mean;
            std::vector<int> br;
            for (std::size_t i : idx) {
                if (rows.specimen_values[i].size() != ns)
                    throw std::invalid_argument("noise_covariance: test " + t + " has rows with different specimen counts");
                x.push_back(rows.x[i]);
                br.push_back(rows.branch[i]);
                double m = 0;
                for (double v : rows.specimen_values[i]) m += v / static_cast<double>(ns);
                mean.push_back(m);
            }
            auto cov = [&](std::size_t a, std::size_t b) {  // the specimens' sample covariance of rows idx[a], idx[b]
                double c = 0;
                for (std::size_t k = 0; k < ns; ++k)
                    c += (rows.specimen_values[idx[a]][k] - mean[a]) * (rows.specimen_values[idx[b]][k] - mean[b]);
                return c / static_cast<double>(ns - 1);
            };
            std::vector<double> ex(idx.size());  // per-specimen excess variance
            for (std::size_t a = 0; a < idx.size(); ++a) {
                const auto ia = static_cast<Eigen::Index>(idx[a]);
                ex[a] = cov(a, a) - Cs(ia, ia);
            }
            const CorrelationLength l = correlation_length_of(x, br, [&](std::size_t a, std::size_t b) -> std::optional<double> {
                if (!(ex[a] > 0) || !(ex[b] > 0)) return std::nullopt;
                const auto ia = static_cast<Eigen::Index>(idx[a]), ib = static_cast<Eigen::Index>(idx[b]);
                // clamped: where the excess is small beside the model's scatter the difference is mostly
                // sampling noise, and a pair must not weigh more than a perfect correlation would
                return std::clamp((cov(a, b) - Cs(ia, ib)) / std::sqrt(ex[a] * ex[b]), -1.0, 1.0);
            });
            const double ell = std::isfinite(l.length) ? l.length : 0.0;
            for (std::size_t i : idx) length[i] = ell;
            if (estimated) (*estimated)[t] = l;
        }
    }
    // ... and, with a correlation length, its correlation exp(-|dx| / length) between rows of one test and
    // branch (positive definite on a line, so Sigma stays so)
    if (has_length || rows.specimen_values.size() == rows.size())
        for (Eigen::Index i = 0; i < n; ++i) {
            const double ell = length[static_cast<std::size_t>(i)];
            if (!(ell > 0) || excess(i) == 0) continue;
            for (Eigen::Index j = i + 1; j < n; ++j) {
                if (rows.test[j] != rows.test[i] || rows.branch[j] != rows.branch[i]) continue;
                const double c = std::sqrt(excess(i) * excess(j)) * std::exp(-std::abs(rows.x[j] - rows.x[i]) / ell);
                S(i, j) += c;
                S(j, i) += c;
            }
        }
    return S;
}

double effective_rows(const Eigen::MatrixXd& block) {
    // on the correlation matrix: the covariance's own participation ratio mostly measures how unequal the
    // variances are (a few rows of large variance dominate trace and norm whatever the correlation)
    const Eigen::Index m = block.rows();
    Eigen::VectorXd s(m);
    Eigen::Index used = 0;
    for (Eigen::Index i = 0; i < m; ++i) {
        s(i) = block(i, i) > 0 ? 1.0 / std::sqrt(block(i, i)) : 0.0;
        if (block(i, i) > 0) ++used;
    }
    if (used == 0) return 0.0;
    const Eigen::MatrixXd R = s.asDiagonal() * block * s.asDiagonal();
    return static_cast<double>(used) * static_cast<double>(used) / R.squaredNorm();
}

std::vector<CandidateScore> score_candidates(const Eigen::MatrixXd& sigma, const Eigen::VectorXd& r,
                                             const Eigen::MatrixXd& J, const Eigen::MatrixXd& S,
                                             const std::vector<EffectInfo>& effects, std::uint64_t mc_seed,
                                             int mc_draws, double alpha) {
    const Eigen::LLT<Eigen::MatrixXd> llt(sigma);
    if (llt.info() != Eigen::Success) throw std::runtime_error("score_candidates: the noise covariance is not positive definite");
    const Eigen::VectorXd z = llt.matrixL().solve(r);
    Eigen::MatrixXd Q;
    if (J.cols() > 0) {
        const Eigen::MatrixXd X = llt.matrixL().solve(J);
        Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(X);
        qr.setThreshold(1e-10);
        const Eigen::Index rank = qr.rank();
        const Eigen::MatrixXd Qfull = qr.householderQ();
        Q = Qfull.leftCols(rank);
    }
    Eigen::VectorXd zt = z;  // the residual the fitted parameters cannot remove
    if (Q.cols() > 0) zt -= Q * (Q.transpose() * z);
    const Eigen::Index n = z.size(), m = static_cast<Eigen::Index>(S.cols());
    // The candidates' signatures whitened (W), and with the fitted directions projected out (Wt).
    const Eigen::MatrixXd W = llt.matrixL().solve(S);
    Eigen::MatrixXd Wt = W;
    if (Q.cols() > 0) Wt -= Q * (Q.transpose() * W);
    // The noise level: what is left of the residual after the fitted directions and the span of all
    // candidate signatures (the largest model), on n - p - rank(W) degrees of freedom. Under "no
    // effect" each projected score is independent of it, so t_j = z_j / s is exactly Student-t; with
    // several effects present their structure does not inflate the noise level the first one is
    // tested against (a dispersion per candidate, from the residual without that one candidate, did:
    // two hidden effects hid each other). Too few rows left (< kMinDof): the residual without the
    // candidate alone, on n - p - 1.
    constexpr double kMinDof = 5;
    double shared_dispersion = -1, shared_dof = 0;
    if (m > 0) {
        Eigen::MatrixXd Wu = Eigen::MatrixXd::Zero(n, m);  // unit columns: a scale-free rank
        for (Eigen::Index j = 0; j < m; ++j)
            if (Wt.col(j).norm() > 0) Wu.col(j) = Wt.col(j).normalized();
        Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qw(Wu);
        qw.setThreshold(1e-10);
        const Eigen::Index rw = qw.rank();
        const double dof_full = static_cast<double>(n - Q.cols() - rw);
        if (dof_full >= kMinDof) {
            const Eigen::MatrixXd Qw = Eigen::MatrixXd(qw.householderQ()).leftCols(rw);
            const Eigen::VectorXd zf = zt - Qw * (Qw.transpose() * zt);
            shared_dispersion = std::max(1e-12, zf.squaredNorm() / dof_full);
            shared_dof = dof_full;
        }
    }
    const double zt2 = zt.squaredNorm();
    const double dof_single = static_cast<double>(n - Q.cols() - 1);
    const double dof = shared_dispersion > 0 ? shared_dof : dof_single;
    std::vector<CandidateScore> out;
    for (Eigen::Index j = 0; j < m; ++j) {
        CandidateScore c;
        c.effect = effects[j].name;
        c.step = effects[j].step;
        c.sensitivity.assign(S.col(j).data(), S.col(j).data() + S.rows());
        const auto wt = Wt.col(j);
        const double nw = W.col(j).norm(), nwt = wt.norm();
        c.unabsorbed = nw > 0 ? nwt / nw : 0.0;
        if (nwt > 1e-12 * std::max(1.0, nw) && c.unabsorbed > 1e-6) {
            c.z = wt.dot(z) / nwt;
            c.lm = c.z * c.z;
            c.dispersion = shared_dispersion > 0 ? shared_dispersion
                                                 : (dof_single > 0 ? std::max(1e-12, (zt2 - c.lm) / dof_single) : 1.0);
            c.dof = dof;
            c.t = c.z / std::sqrt(c.dispersion);
            const double tq = effects[j].one_sided() ? c.t : std::abs(c.t);
            const double q = dof > 0 ? gsl_cdf_tdist_Q(tq, dof) : gsl_cdf_ugaussian_Q(tq);
            c.p = effects[j].one_sided() ? q : 2.0 * q;
            c.gamma_linear = wt.dot(z) / (nwt * nwt);
        }
        out.push_back(std::move(c));
    }
    // Family-wise adjustment by the distribution of the smallest p under "no effect": the scores are
    // jointly normal with correlations w~_i.w~_j/(|w~_i||w~_j|) and share one noise level, so the t's
    // are z's divided by one common sqrt(chi2_dof / dof) (a shared dispersion; with per-candidate
    // dispersions, approximately); simulated with a seeded generator.
    Eigen::MatrixXd Wn = Eigen::MatrixXd::Zero(n, m);
    for (Eigen::Index j = 0; j < m; ++j)
        if (out[j].lm > 0 || out[j].z != 0) Wn.col(j) = Wt.col(j).normalized();
    const Eigen::MatrixXd Rz = Wn.transpose() * Wn;
    for (Eigen::Index i = 0; i < m; ++i)
        for (Eigen::Index j = 0; j < m; ++j)
            if (i != j) out[static_cast<std::size_t>(i)].correlation.emplace_back(effects[j].name, Rz(i, j));
    const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(Rz);
    const Eigen::MatrixXd A = es.eigenvectors() * es.eigenvalues().cwiseMax(0.0).cwiseSqrt().asDiagonal();
    gsl_rng* rng = gsl_rng_alloc(gsl_rng_mt19937);
    gsl_rng_set(rng, static_cast<unsigned long>(mc_seed));
    std::vector<double> min_p(static_cast<std::size_t>(mc_draws));
    Eigen::VectorXd u(m);
    for (int d = 0; d < mc_draws; ++d) {
        for (Eigen::Index j = 0; j < m; ++j) u(j) = gsl_ran_gaussian_ziggurat(rng, 1.0);
        const double scale = dof > 0 ? std::sqrt(gsl_ran_chisq(rng, dof) / dof) : 1.0;
        const Eigen::VectorXd tt = A * u / scale;
        double mp = 1;
        for (Eigen::Index j = 0; j < m; ++j) {
            if (Wn.col(j).squaredNorm() == 0) continue;
            const double q = dof > 0 ? gsl_cdf_tdist_Q(effects[j].one_sided() ? tt(j) : std::abs(tt(j)), dof)
                                     : gsl_cdf_ugaussian_Q(effects[j].one_sided() ? tt(j) : std::abs(tt(j)));
            const double pj = effects[j].one_sided() ? q : 2.0 * q;
            mp = std::min(mp, pj);
        }
        min_p[static_cast<std::size_t>(d)] = mp;
    }
    gsl_rng_free(rng);
    std::sort(min_p.begin(), min_p.end());
    // Detection limits: p_adjusted < alpha where the candidate's own p is below the alpha-quantile of the
    // smallest p under "no effect"; that p as a t (one- or two-sided), times the noise level, over |w~|
    // (z grows by |w~| per unit gamma to first order).
    const double p_crit = min_p[std::min(min_p.size() - 1, static_cast<std::size_t>(alpha * static_cast<double>(mc_draws)))];
    for (Eigen::Index j = 0; j < m; ++j) {
        CandidateScore& c = out[static_cast<std::size_t>(j)];
        const double nwt = Wt.col(j).norm();
        if (c.lm == 0 && c.z == 0) continue;  // absorbed: stays INFINITY
        const bool one = effects[j].one_sided();
        const double q = one ? p_crit : 0.5 * p_crit;
        const double t_crit = dof > 0 ? gsl_cdf_tdist_Qinv(q, dof) : gsl_cdf_ugaussian_Qinv(q);
        c.detection_limit = t_crit * std::sqrt(c.dispersion) / nwt;
    }
    for (CandidateScore& c : out) {
        const auto below = std::upper_bound(min_p.begin(), min_p.end(), c.p) - min_p.begin();
        c.p_adjusted = std::min(1.0, (static_cast<double>(below) + 1.0) / (static_cast<double>(mc_draws) + 1.0));
        if (c.p >= 1.0) c.p_adjusted = 1.0;
    }
    std::vector<std::size_t> order(out.size());
    for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
    std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
        if (out[a].p != out[b].p) return out[a].p < out[b].p;
        return out[a].lm > out[b].lm;
    });
    std::vector<CandidateScore> ranked;
    for (std::size_t i = 0; i < order.size(); ++i) {
        ranked.push_back(out[order[i]]);
        ranked.back().rank = static_cast<int>(i) + 1;
    }
    return ranked;
}

double sensitivity_resolution(const Eigen::MatrixXd& y0, const Eigen::MatrixXd& y1,
                              const std::function<Eigen::VectorXd(const Eigen::VectorXd&)>& whiten) {
    const Eigen::Index ns = y0.cols();
    if (ns < 2 || y1.cols() != ns || y1.rows() != y0.rows()) return NAN;
    const Eigen::MatrixXd D = y1 - y0;
    const Eigen::VectorXd mean = D.rowwise().mean();
    double scatter = 0;
    for (Eigen::Index s = 0; s < ns; ++s) scatter += whiten(D.col(s) - mean).squaredNorm();
    const double noise = scatter / static_cast<double>(ns * (ns - 1));
    const double signal = whiten(mean).squaredNorm();
    return noise > 0 ? signal / noise : (signal > 0 ? INFINITY : NAN);
}

bool detectable_in_bounds(const CandidateScore& c) {
    const EffectInfo& e = effect_info(c.effect);
    const double reach = e.one_sided() ? e.upper : std::max(std::abs(e.lower), std::abs(e.upper));
    return std::isfinite(c.detection_limit) && c.detection_limit <= reach;
}

std::vector<std::pair<std::string, double>> look_alikes(const std::vector<CandidateScore>& c, const std::string& effect) {
    std::vector<std::pair<std::string, double>> out;
    auto listed = [&](const std::string& name) {
        return std::any_of(out.begin(), out.end(), [&](const auto& o) { return o.first == name; });
    };
    auto removes = [&](const std::string& name, double chosen_gain) {
        return std::any_of(c.begin(), c.end(), [&](const CandidateScore& o) {
            return o.effect == name && o.profiled && o.profile_gain > 0 && o.profile_gain >= kLookAlikeGainShare * chosen_gain;
        });
    };
    for (const CandidateScore& s : c)
        if (s.effect == effect && s.profiled)
            for (const auto& [name, r] : s.profile_correlation)
                if (r >= kLookAlikeCorrelation && removes(name, s.profile_gain) && !listed(name)) out.emplace_back(name, r);
    for (const CandidateScore& s : c)
        if (s.effect == effect)
            for (const auto& [name, r] : s.correlation) {
                if (listed(name)) continue;
                if (std::abs(r) < kLookAlikeCorrelation) continue;
                // The other effect explains this residual with a size of sign sign(r) sign(z): where only
                // gamma > 0 is physical for it and that sign is negative, it is no alternative.
                const double implied = r * s.z;
                if (effect_info(name).one_sided() && implied < 0) continue;
                out.emplace_back(name, r);
            }
    std::stable_sort(out.begin(), out.end(), [](const auto& a, const auto& b) { return std::abs(a.second) > std::abs(b.second); });
    return out;
}

std::string look_alike_note(const std::string& chosen, const std::vector<std::pair<std::string, double>>& look_alikes) {
    std::ostringstream s;
    s.precision(3);
    s << "these data cannot tell " << chosen << " from";
    for (std::size_t i = 0; i < look_alikes.size(); ++i)
        s << (i ? ", " : " ") << look_alikes[i].first << " (correlation " << look_alikes[i].second << ")";
    s << ": an effect of this group is present; which one rests on the model's form";
    return s.str();
}

bool keep_polish(const FitState& calibrated, const FitState& polished, double tolerance) {
    return polished.geometric_error("", &calibrated) <= tolerance * calibrated.geometric_error("", &polished);
}

double FitState::error_floor(std::size_t t, const FitState* paired) const {
    const TestError& e = errors[t];
    double f = std::max(e.error_se, e.noise_error);
    if (paired)
        for (const TestError& o : paired->errors)
            if (o.test == e.test) f = std::max({f, o.error_se, o.noise_error});
    return f;
}

double FitState::total_error() const {
    double s = 0;
    for (const TestError& e : errors) s += e.error * e.error;
    return errors.empty() ? 0.0 : std::sqrt(s / static_cast<double>(errors.size()));
}

double FitState::geometric_error(const std::string& acts_on, const FitState* paired) const {
    double s = 0;
    int n = 0;
    // an error counts at no less than its floor (error_floor: its standard error and the error the noise
    // alone gives, at both states compared): below it, "closer" is noise (a cutting z of 0.01 would
    // otherwise veto any later refit). Since session 17 the floor includes the noise error and is common
    // to the two states compared: in the CI lab's two-effect case (compliance, then pith) a pith refit
    // brought every test closer or inside its noise, chi2 269 -> 38 over 31 rows, and its geometric error
    // still rose, because the cutting z (0.48 -> 0.10, noise error 0.57) counted at each state's own
    // jackknife se, 0.55 before and 0.64 after.
    for (std::size_t t = 0; t < errors.size(); ++t)
        if (acts_on.empty() || acts_on.find(errors[t].test) != std::string::npos) {
            s += std::log(std::max({errors[t].error, error_floor(t, paired), 1e-12}));
            ++n;
        }
    return n == 0 ? 0.0 : std::exp(s / n);
}

const FitState& DiagnosisRound::reference() const {
    if (!base_refitted_run || !(base_refitted.chi2 < before.chi2)) return before;
    const std::string acts_on = chosen.empty() ? std::string() : effect_info(chosen).acts_on;
    return base_refitted.geometric_error(acts_on, &before) <= before.geometric_error(acts_on, &base_refitted) ? base_refitted
                                                                                                              : before;
}

double FitState::log_error_se(const std::string& acts_on, const FitState* paired) const {
    double s = 0;
    int n = 0;
    for (std::size_t t = 0; t < errors.size(); ++t) {
        const TestError& e = errors[t];
        if (acts_on.empty() || acts_on.find(e.test) != std::string::npos) {
            // a term counted at its floor (see geometric_error) is the same constant at both ends: no
            // noise of its own
            const double rel = e.error > error_floor(t, paired) ? e.error_se / e.error : 0.0;
            s += rel * rel;
            ++n;
        }
    }
    return n == 0 ? 0.0 : std::sqrt(s) / n;
}

void confirm(DiagnosisRound& r, double alpha, double min_error_gain) {
    const FitState& ref = r.reference();
    r.delta_bic = r.after.bic - ref.bic;
    r.delta_aic = r.after.aic - ref.aic;
    // The geometric mean of the per-test errors must not rise: each test counts once and in relative
    // terms. The errors mix NRMSE (about 0.1) and the cutting z (about 1-5): an RMS over them (the
    // rule before) was the cutting row's verdict alone and vetoed a refit that brought both curves
    // 2-4x closer to the data; counting tests that improve vetoed one that brought the cutting work
    // 3x closer for a 6 % and 20 % loss on the curves.
    //
    // Over the tests the chosen effect acts on (EffectInfo::acts_on; all tests when none is named): a
    // test it does not act on changes only through the refitted strengths, and with a second effect
    // still missing that change can go either way (two hidden effects, compliance and pith: compliance
    // brought bending and compression 2.5x closer while the strengths, compensating the missing pith,
    // moved the cutting work from 0.04 to 7.7 sd; the pith, found next, brought it back). The report
    // shows every test before and after.
    const std::string acts_on = r.chosen.empty() ? std::string() : effect_info(r.chosen).acts_on;
    //
    // And it must fall by more than its seed noise (DiagnoseOptions::min_error_gain standard errors of
    // ln G): a gain of 0.1 % (session 14, bundled data, seating with a fallback) is no gain.
    const double g_ref = ref.geometric_error(acts_on, &r.after), g_after = r.after.geometric_error(acts_on, &ref);
    r.error_gain = g_ref > 0 && g_after > 0 ? std::log(g_ref / g_after) : 0.0;  // 0: no rows of those tests
    // (Session 17 tried the se of the gain itself, jackknifed paired over the common seeds: in the CI
    // lab's two-effect case it came out 0.265 against the unpaired 0.093 - after a refit the seeds'
    // brittle breakage takes other paths, so common seeds do not make the two states' errors move
    // together - and it was not kept.)
    r.error_gain_required = min_error_gain * ref.log_error_se(acts_on, &r.after);
    // With a minimum gain the error must also fall at all: when every error counted is at its floor at both
    // states (inside its noise), the gain is exactly 0 and so is its se, and "0 >= 0" confirmed an effect on
    // chi2 alone (session 17, the example study's bond damping case: a second round confirmed a 6 % softer
    // ring at G 0.3275 -> 0.3275, every test inside its noise, and halved the bond damping found first).
    r.error_improved = r.error_gain >= r.error_gain_required && (min_error_gain == 0 || r.error_gain > 0);
    // The fitted size must be resolved: |gamma| / se beyond the normal quantile of alpha (one-sided when
    // only gamma > 0 is physical), the Wald form of the score test that chose it. A refit can lower BIC
    // by fitting the fixed seed noise of the common seeds with a size it cannot resolve (session 6: a
    // second round added softening 0.38 +- 0.29 after compliance had brought chi2 to 19 over 31 rows).
    r.size_resolved = true;
    if (!r.chosen.empty() && !r.after.gamma.empty()) {
        const double g = r.after.gamma.back(), se = r.after.gamma_se.back();
        const bool one = effect_info(r.chosen).one_sided();
        const double zq = gsl_cdf_ugaussian_Qinv(one ? alpha : 0.5 * alpha);
        r.size_resolved = se > 0 ? (one ? g : std::abs(g)) > zq * se : g != 0;
    }
    // the gain on the held-out seeds (DiagnoseOptions::holdout), in the same BIC form
    r.holdout_passed = true;
    if (r.holdout_run && r.holdout_failed) {
        r.holdout_delta_bic = NAN;
        r.holdout_passed = false;
    } else if (r.holdout_run) {
        const double n = ref.n;
        r.holdout_delta_bic = n * std::log(std::max(r.holdout_chi2_after, 1e-300) / std::max(r.holdout_chi2_reference, 1e-300)) +
                              (r.after.k - ref.k) * std::log(n);
        r.holdout_passed = r.holdout_delta_bic < 0;
    }
    r.confirmed = r.delta_bic < 0 && r.error_improved && r.size_resolved && r.holdout_passed;
}

}  // namespace stalk
