#include "uq/scatter_test.h"

#include "core/validation.h"

#include <gsl/gsl_cdf.h>
#include <gsl/gsl_statistics_double.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace stalk {

VarianceFTest f_test_variances(double sd1, int n1, double sd2, int n2, double confidence) {
    // sd_model = 0 is a real outcome (CoV 0: every seed is the same specimen): statistic 0, p = 0, the
    // model's scatter is significantly below the measured one
    require_at_least("f_test.sd_model", sd1, 0.0);
    require_positive("f_test.sd_measured", sd2);
    if (n1 < 2) fail_field("f_test.n_model", ">= 2", n1);
    if (n2 < 2) fail_field("f_test.n_measured", ">= 2", n2);
    require_open_interval("f_test.confidence", confidence, 0.0, 1.0);
    VarianceFTest t;
    t.sd_model = sd1, t.sd_measured = sd2, t.n_model = n1, t.n_measured = n2, t.confidence = confidence;
    t.dof_model = n1 - 1;
    t.dof_measured = n2 - 1;
    t.statistic = (sd1 * sd1) / (sd2 * sd2);
    const double lower = gsl_cdf_fdist_P(t.statistic, t.dof_model, t.dof_measured);
    const double upper = gsl_cdf_fdist_Q(t.statistic, t.dof_model, t.dof_measured);
    t.p_value = std::min(1.0, 2.0 * std::min(lower, upper));
    const double a = 1.0 - confidence;
    t.ratio_lo = std::sqrt(t.statistic / gsl_cdf_fdist_Pinv(1.0 - 0.5 * a, t.dof_model, t.dof_measured));
    t.ratio_hi = std::sqrt(t.statistic / gsl_cdf_fdist_Pinv(0.5 * a, t.dof_model, t.dof_measured));
    return t;
}

namespace {
std::size_t level_row(const CurveBand& b, double level, const char* field) {
    for (std::size_t q = 0; q < b.levels.size(); ++q)
        if (std::abs(b.levels[q] - level) < 1e-12) return q;
    fail_field(field, "one of the band's quantile levels", level);
}
}  // namespace

BandCoverage band_coverage(const CurveBand& band, const std::vector<double>& y, double lo_level, double hi_level) {
    const std::size_t m = band.grid.size();
    if (y.size() != m)
        throw std::invalid_argument("coverage: the measured " + band.test + " curve must have " + std::to_string(m) +
                                    " points like the band grid (got " + std::to_string(y.size()) +
                                    "); run the ensemble on the measured grid");
    if (m == 0) throw std::invalid_argument("coverage: the " + band.test + " band has no points");
    const std::size_t lo = level_row(band, lo_level, "scatter.lo_level");
    const std::size_t hi = level_row(band, hi_level, "scatter.hi_level");
    BandCoverage c;
    c.test = band.test;
    c.points = m;
    c.lo_level = lo_level;
    c.hi_level = hi_level;
    std::size_t nq = 0, np = 0, nc = 0;
    for (std::size_t j = 0; j < m; ++j) {
        nq += band.quantiles[lo][j] <= y[j] && y[j] <= band.quantiles[hi][j];
        np += band.sim_pred_lo[j] <= y[j] && y[j] <= band.sim_pred_hi[j];
        nc += band.mean_ci_lo[j] <= y[j] && y[j] <= band.mean_ci_hi[j];
    }
    const double dm = static_cast<double>(m);
    c.in_quantile_band = static_cast<double>(nq) / dm;
    c.in_prediction_band = static_cast<double>(np) / dm;
    c.in_mean_ci = static_cast<double>(nc) / dm;
    return c;
}

SeedConvergence seed_convergence(const std::vector<std::vector<double>>& curves, double confidence,
                                 double target_relative, double scale, std::string label) {
    require_open_interval("scatter.confidence", confidence, 0.0, 1.0);
    require_positive("scatter.target_relative", target_relative);
    const std::size_t members = curves.size();
    if (members < 2) fail_field("seed_convergence.members", ">= 2", static_cast<double>(members));
    const std::size_t m = curves.front().size();
    if (m == 0) throw std::invalid_argument("seed_convergence: the curves have no points");
    SeedConvergence s;
    s.label = std::move(label);
    s.confidence = confidence;
    s.target = target_relative;
    const std::vector<double> hw_all = mean_ci_half_width(curves, members, confidence);
    // full-ensemble mean and sd per point (sd = hw * sqrt(n) / t)
    const double t_all = gsl_cdf_tdist_Pinv(1.0 - 0.5 * (1.0 - confidence), static_cast<double>(members - 1));
    double peak = 0, sbar = 0;
    std::vector<double> col(members);
    for (std::size_t j = 0; j < m; ++j) {
        for (std::size_t k = 0; k < members; ++k) col[k] = curves[k][j];
        peak = std::max(peak, std::abs(gsl_stats_mean(col.data(), 1, members)));
        sbar += hw_all[j] * std::sqrt(static_cast<double>(members)) / t_all;
    }
    sbar /= static_cast<double>(m);
    s.scale = scale > 0 ? scale : peak;
    if (!(s.scale > 0)) fail_field("seed_convergence.scale", "> 0 (the mean curve is zero everywhere)", s.scale);
    for (std::size_t n = 2; n <= members; ++n) {
        const std::vector<double> hw = mean_ci_half_width(curves, n, confidence);
        double avg = 0;
        for (double v : hw) avg += v;
        avg /= static_cast<double>(m);
        s.n.push_back(static_cast<int>(n));
        s.half_width.push_back(avg);
        s.relative.push_back(avg / s.scale);
        if (s.n_needed_observed < 0 && avg / s.scale <= target_relative) s.n_needed_observed = static_cast<int>(n);
    }
    for (int n = 2; n <= 1000000; ++n) {
        const double t = gsl_cdf_tdist_Pinv(1.0 - 0.5 * (1.0 - confidence), n - 1.0);
        if (t * sbar / std::sqrt(static_cast<double>(n)) <= target_relative * s.scale) {
            s.n_needed_predicted = n;
            break;
        }
    }
    return s;
}

void validate(const ScatterOptions& o) {
    require_open_interval("scatter.alpha", o.alpha, 0.0, 1.0);
    require_positive("scatter.target_relative", o.target_relative);
    require_open_interval("scatter.lo_level", o.lo_level, 0.0, 1.0);
    require_open_interval("scatter.hi_level", o.hi_level, o.lo_level, 1.0);
}

ScatterReport scatter_test(const EnsembleResult& ens, const MeasuredSet& meas, const ScatterOptions& o) {
    validate(o);
    ScatterReport r;
    const double conf = ens.options.confidence;
    if (ens.cutting.enabled && meas.cutting_work) {
        const ScalarStats* w = ens.cutting.scalar("cutting_work");
        r.has_cutting = true;
        r.cutting = f_test_variances(w->sd, static_cast<int>(w->values.size()), meas.cutting_work->sd,
                                     meas.cutting_work->n_specimens, 1.0 - o.alpha);
    }
    const std::pair<const TestEnsemble*, const std::optional<MeasuredCurve>*> curve_tests[] = {
        {&ens.bending, &meas.bending}, {&ens.compression, &meas.compression}};
    for (const auto& [te, mc] : curve_tests) {
        if (!te->enabled || !te->has_band) continue;
        if (mc->has_value()) {
            if (te->grid_source != "measured")
                throw std::invalid_argument("scatter_test: the " + te->test +
                                            " band is on member 0's grid; run the ensemble with the measured set");
            r.coverage.push_back(band_coverage(te->band, (*mc)->y, o.lo_level, o.hi_level));
        }
        r.convergence.push_back(seed_convergence(te->band.curves, conf, o.target_relative, 0, te->test));
    }
    if (ens.cutting.enabled) {
        const ScalarStats* w = ens.cutting.scalar("cutting_work");
        std::vector<std::vector<double>> rows;
        for (double v : w->values) rows.push_back({v});
        r.convergence.push_back(seed_convergence(rows, conf, o.target_relative, 0, "cutting_work"));
    }
    return r;
}

nlohmann::json to_json(const ScatterReport& r) {
    nlohmann::json j;
    if (r.has_cutting) {
        const VarianceFTest& t = r.cutting;
        j["cutting_work_f_test"] = {{"sd_model", t.sd_model},         {"n_model", t.n_model},
                                    {"sd_measured", t.sd_measured},   {"n_measured", t.n_measured},
                                    {"F", t.statistic},               {"dof", {t.dof_model, t.dof_measured}},
                                    {"p_value_two_sided", t.p_value}, {"confidence", t.confidence},
                                    {"sd_ratio_ci", {t.ratio_lo, t.ratio_hi}}};
    }
    j["coverage"] = nlohmann::json::array();
    for (const BandCoverage& c : r.coverage)
        j["coverage"].push_back({{"test", c.test},
                                 {"points", c.points},
                                 {"quantile_levels", {c.lo_level, c.hi_level}},
                                 {"in_quantile_band", c.in_quantile_band},
                                 {"in_prediction_band", c.in_prediction_band},
                                 {"in_mean_ci", c.in_mean_ci}});
    j["seed_convergence"] = nlohmann::json::array();
    for (const SeedConvergence& s : r.convergence)
        j["seed_convergence"].push_back({{"label", s.label},
                                         {"n", s.n},
                                         {"half_width", s.half_width},
                                         {"relative_half_width", s.relative},
                                         {"scale", s.scale},
                                         {"confidence", s.confidence},
                                         {"target_relative", s.target},
                                         {"n_needed_observed", s.n_needed_observed},
                                         {"n_needed_predicted", s.n_needed_predicted}});
    return j;
}

}  // namespace stalk
