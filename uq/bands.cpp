#include "uq/bands.h"

#include "core/validation.h"

#include <gsl/gsl_cdf.h>
#include <gsl/gsl_rng.h>
#include <gsl/gsl_sort.h>
#include <gsl/gsl_statistics_double.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <stdexcept>

namespace stalk {

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();

/// gsl_stats_quantile_from_sorted_data, made safe for +inf entries (0 * inf would give NaN).
double quantile_sorted(const std::vector<double>& sorted, double q) {
    const std::size_t n = sorted.size();
    const double index = q * static_cast<double>(n - 1);
    const auto lhs = static_cast<std::size_t>(index);
    const double delta = index - static_cast<double>(lhs);
    if (lhs + 1 < n && std::isinf(sorted[lhs + 1])) return delta > 0 ? kInf : sorted[lhs];
    if (std::isinf(sorted[lhs])) return kInf;
    return gsl_stats_quantile_from_sorted_data(sorted.data(), 1, n, q);
}

/// t_{1-alpha/2, dof}.
double t_critical(double confidence, std::size_t dof) {
    return gsl_cdf_tdist_Pinv(1.0 - 0.5 * (1.0 - confidence), static_cast<double>(dof));
}

/// Columns (points) of the first n rows (members) of `curves`, after checking the shape.
std::vector<std::vector<double>> columns(const std::vector<std::vector<double>>& curves, std::size_t n,
                                         std::size_t m) {
    if (n < 2) fail_field("band.members", ">= 2", static_cast<double>(n));
    if (n > curves.size()) fail_field("band.members", "<= number of curves " + std::to_string(curves.size()), n);
    std::vector<std::vector<double>> cols(m, std::vector<double>(n));
    for (std::size_t k = 0; k < n; ++k) {
        if (curves[k].size() != m)
            throw std::invalid_argument("band.curves[" + std::to_string(k) + "] must have " + std::to_string(m) +
                                        " points like the grid (got " + std::to_string(curves[k].size()) + ")");
        for (std::size_t j = 0; j < m; ++j) {
            if (!std::isfinite(curves[k][j]))
                fail_field("band.curves[" + std::to_string(k) + "][" + std::to_string(j) + "]", "finite", curves[k][j]);
            cols[j][k] = curves[k][j];
        }
    }
    return cols;
}
}  // namespace

void validate(const BandOptions& o) {
    if (o.quantiles.empty()) throw std::invalid_argument("ensemble.quantiles must hold at least 1 level (got 0)");
    for (std::size_t q = 0; q < o.quantiles.size(); ++q) {
        require_open_interval("ensemble.quantiles[" + std::to_string(q) + "]", o.quantiles[q], 0.0, 1.0);
        if (q > 0 && !(o.quantiles[q] > o.quantiles[q - 1]))
            fail_field("ensemble.quantiles[" + std::to_string(q) + "]", "> the previous level", o.quantiles[q]);
    }
    require_open_interval("ensemble.confidence", o.confidence, 0.0, 1.0);
    if (o.bootstrap < 100) fail_field("ensemble.bootstrap", ">= 100", o.bootstrap);
}

CurveBand compute_band(const std::vector<double>& grid, const std::vector<int>& branch,
                       const std::vector<std::vector<double>>& curves, const BandOptions& o) {
    validate(o);
    const std::size_t m = grid.size(), n = curves.size();
    if (branch.size() != m)
        throw std::invalid_argument("band.branch must have " + std::to_string(m) + " entries like the grid (got " +
                                    std::to_string(branch.size()) + ")");
    const std::vector<std::vector<double>> cols = columns(curves, n, m);
    const double sqn = std::sqrt(static_cast<double>(n));

    CurveBand b;
    b.grid = grid;
    b.branch = branch;
    b.curves = curves;
    b.levels = o.quantiles;
    b.confidence = o.confidence;
    b.bootstrap = o.bootstrap;
    b.bootstrap_seed = o.bootstrap_seed;
    b.t_crit = t_critical(o.confidence, n - 1);
    b.mean.resize(m);
    b.sd.resize(m);
    b.quantiles.assign(o.quantiles.size(), std::vector<double>(m));
    std::vector<double> sorted(n);
    for (std::size_t j = 0; j < m; ++j) {
        b.mean[j] = gsl_stats_mean(cols[j].data(), 1, n);
        b.sd[j] = gsl_stats_sd_m(cols[j].data(), 1, n, b.mean[j]);
        sorted = cols[j];
        gsl_sort(sorted.data(), 1, n);
        for (std::size_t q = 0; q < o.quantiles.size(); ++q)
            b.quantiles[q][j] = gsl_stats_quantile_from_sorted_data(sorted.data(), 1, n, o.quantiles[q]);
    }

    // simultaneous band of the mean: studentised bootstrap of the max-|t| statistic
    std::unique_ptr<gsl_rng, decltype(&gsl_rng_free)> rng(gsl_rng_alloc(gsl_rng_mt19937), &gsl_rng_free);
    gsl_rng_set(rng.get(), static_cast<unsigned long>(o.bootstrap_seed));
    std::vector<double> tmax(static_cast<std::size_t>(o.bootstrap));
    std::vector<std::size_t> idx(n);
    std::vector<double> draw(n);
    for (std::size_t r = 0; r < tmax.size(); ++r) {
        for (std::size_t k = 0; k < n; ++k) idx[k] = gsl_rng_uniform_int(rng.get(), static_cast<unsigned long>(n));
        double t = 0;
        for (std::size_t j = 0; j < m && !std::isinf(t); ++j) {
            for (std::size_t k = 0; k < n; ++k) draw[k] = cols[j][idx[k]];
            const double mb = gsl_stats_mean(draw.data(), 1, n);
            const double sb = gsl_stats_sd_m(draw.data(), 1, n, mb);
            const double d = std::abs(mb - b.mean[j]);
            if (sb > 0) t = std::max(t, d * sqn / sb);
            else if (d > 0) t = kInf;
        }
        tmax[r] = t;
    }
    std::sort(tmax.begin(), tmax.end());  // std::sort: total order incl. +inf (gsl_sort would do the same)
    b.sim_mean_crit = quantile_sorted(tmax, o.confidence);

    // simultaneous prediction band: the ceil(confidence n)-th smallest leave-one-out max
    // standardized deviation (see the header)
    std::vector<double> dev(n, 0.0), others(n > 1 ? n - 1 : 1);
    for (std::size_t k = 0; k < n; ++k)
        for (std::size_t j = 0; j < m; ++j) {
            if (!(b.sd[j] > 0)) continue;  // all members equal here
            double d = std::abs(cols[j][k] - b.mean[j]) / b.sd[j];  // in-sample (used where LOO is degenerate)
            if (n >= 3) {
                std::copy(cols[j].begin(), cols[j].begin() + static_cast<std::ptrdiff_t>(k), others.begin());
                std::copy(cols[j].begin() + static_cast<std::ptrdiff_t>(k) + 1, cols[j].end(),
                          others.begin() + static_cast<std::ptrdiff_t>(k));
                const double mk = gsl_stats_mean(others.data(), 1, n - 1);
                const double sk = gsl_stats_sd_m(others.data(), 1, n - 1, mk);
                if (sk > 0) d = std::max(d, std::abs(cols[j][k] - mk) / sk);
            }
            dev[k] = std::max(dev[k], d);
        }
    gsl_sort(dev.data(), 1, n);
    const auto rank = static_cast<std::size_t>(std::ceil(o.confidence * static_cast<double>(n) - 1e-9));
    b.sim_pred_crit = dev[std::clamp<std::size_t>(rank, 1, n) - 1];

    for (auto* v : {&b.mean_ci_lo, &b.mean_ci_hi, &b.sim_mean_lo, &b.sim_mean_hi, &b.sim_pred_lo, &b.sim_pred_hi})
        v->resize(m);
    for (std::size_t j = 0; j < m; ++j) {
        const double se = b.sd[j] / sqn;
        const double hw_mean = b.sd[j] > 0 ? b.sim_mean_crit * se : 0.0;  // inf * 0 would be NaN
        b.mean_ci_lo[j] = b.mean[j] - b.t_crit * se;
        b.mean_ci_hi[j] = b.mean[j] + b.t_crit * se;
        b.sim_mean_lo[j] = b.mean[j] - hw_mean;
        b.sim_mean_hi[j] = b.mean[j] + hw_mean;
        b.sim_pred_lo[j] = b.mean[j] - b.sim_pred_crit * b.sd[j];
        b.sim_pred_hi[j] = b.mean[j] + b.sim_pred_crit * b.sd[j];
    }
    return b;
}

std::vector<double> mean_ci_half_width(const std::vector<std::vector<double>>& curves, std::size_t n,
                                       double confidence) {
    require_open_interval("confidence", confidence, 0.0, 1.0);
    const std::size_t m = curves.empty() ? 0 : curves.front().size();
    const std::vector<std::vector<double>> cols = columns(curves, n, m);
    const double tc = t_critical(confidence, n - 1), sqn = std::sqrt(static_cast<double>(n));
    std::vector<double> hw(m);
    for (std::size_t j = 0; j < m; ++j) hw[j] = tc * gsl_stats_sd(cols[j].data(), 1, n) / sqn;
    return hw;
}

ScalarStats scalar_stats(std::string name, std::string unit, std::vector<double> values, double confidence) {
    require_open_interval("confidence", confidence, 0.0, 1.0);
    const std::size_t n = values.size();
    if (n < 2) fail_field("scalar '" + name + "' values", "at least 2", static_cast<double>(n));
    for (std::size_t k = 0; k < n; ++k)
        if (!std::isfinite(values[k])) fail_field(name + "[" + std::to_string(k) + "]", "finite", values[k]);
    ScalarStats s;
    s.name = std::move(name);
    s.unit = std::move(unit);
    s.values = std::move(values);
    s.mean = gsl_stats_mean(s.values.data(), 1, n);
    s.sd = gsl_stats_sd_m(s.values.data(), 1, n, s.mean);
    const double hw = t_critical(confidence, n - 1) * s.sd / std::sqrt(static_cast<double>(n));
    s.ci_lo = s.mean - hw;
    s.ci_hi = s.mean + hw;
    return s;
}


CorrelationLength scatter_correlation_length(const CurveBand& band) {
    return correlation_length(band.grid, band.branch, band.curves, band.mean, band.sd);
}

}  // namespace stalk
