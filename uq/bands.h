// Confidence and prediction bands of a set of curves on a common grid, and summary statistics of
// a scalar over ensemble members. Pure functions of a curves matrix: no DEM, usable on any data.
//
// Notation: n members, curves y_k(x_j), k = 0..n-1, j = 0..m-1, on a fixed grid x_j.
//   m(x)  = (1/n) sum_k y_k(x)                        pointwise mean            (gsl_stats_mean)
//   s(x)  = sqrt(sum_k (y_k - m)^2 / (n - 1))         pointwise sample sd       (gsl_stats_sd)
//   alpha = 1 - confidence
//
// Bands of CurveBand (each a pair lo/hi of vectors on the grid):
//   quantiles[q]      pointwise sample quantile of the members at level levels[q]: sort the n values
//                     at x_j (gsl_sort) and interpolate linearly between order statistics
//                     (gsl_stats_quantile_from_sorted_data; "type 7" of Hyndman & Fan). A statement
//                     about where a member's force lies at ONE abscissa.
//   mean_ci_lo/hi     pointwise t-interval of the mean: m(x) -+ t_{1-alpha/2, n-1} s(x)/sqrt(n)
//                     (gsl_cdf_tdist_Pinv). For Gaussian scatter, at each single x it covers the
//                     expected curve (the mean over infinitely many seeds) with probability
//                     `confidence`; the whole curve is covered less often.
//   sim_mean_lo/hi    simultaneous band of the mean: m(x) -+ c_mean s(x)/sqrt(n), where c_mean is the
//                     `confidence` quantile of the bootstrap distribution of the max-|t| statistic
//                       T*_b = max_j |m*_b(x_j) - m(x_j)| / (s*_b(x_j)/sqrt(n)),   b = 1..B,
//                     m*_b, s*_b the mean and sd of n members drawn with replacement (studentised
//                     bootstrap; gsl_rng_mt19937 seeded with `bootstrap_seed`). It covers the WHOLE
//                     expected curve at once with probability ~ `confidence`. Grid points where
//                     s*_b = 0 contribute 0 when m*_b = m there, else +inf (an unbounded band: too
//                     few distinct members); points with s(x) = 0 have a zero-width band.
//   sim_pred_lo/hi    simultaneous prediction band (envelope of whole member curves):
//                     m(x) -+ c_pred s(x), where c_pred is the ceil(confidence n)-th smallest of the
//                     members' max standardized deviations
//                       D_k = max_j max(|y_k - m| / s, |y_k - m_(-k)| / s_(-k))  at x_j with s(x_j) > 0,
//                     m_(-k), s_(-k) the mean and sd of the OTHER n - 1 members (leave-one-out; the
//                     second term is skipped where s_(-k) = 0, and for n = 2).
//                     Since D_k >= max_j |y_k - m|/s, at least `confidence` of the member curves lie
//                     entirely inside the band (in-sample, guaranteed). The leave-one-out term
//                     judges each member as if it were new, so a NEW member's curve lies entirely
//                     inside with probability ~ ceil(confidence n)/(n + 1) (exchangeability); an
//                     in-sample-only D_k would give a clearly narrower band that a new curve leaves
//                     far more often (0.80 instead of 0.93 in tests/test_ensemble.cpp, n = 30).
#pragma once

#include "calib/scatter_correlation.h"

#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

namespace stalk {

/// Statistical settings of the bands (a subset of EnsembleOptions, which fills it).
struct BandOptions {
    std::vector<double> quantiles{0.05, 0.5, 0.95};  ///< levels in (0, 1), increasing
    double confidence = 0.95;                        ///< in (0, 1)
    int bootstrap = 2000;                            ///< B >= 100 bootstrap resamples of the members
    std::uint64_t bootstrap_seed = 1;                ///< seed of the bootstrap generator (recorded in the band)
};
void validate(const BandOptions& o);

/// Ensemble statistics of one curve test on a fixed grid; see the header comment for each band.
struct CurveBand {
    std::string test;                         ///< "bending", "compression" (or any label)
    std::vector<double> grid;                 ///< abscissae x_j (units of the test's curve)
    std::vector<int> branch;                  ///< branch of x_j: 0 loading, 1 unloading
    std::vector<std::vector<double>> curves;  ///< [member][point] members resampled onto the grid [N]
    std::vector<double> mean, sd;             ///< m(x), s(x) [N]
    std::vector<double> levels;               ///< quantile levels [-]
    std::vector<std::vector<double>> quantiles;   ///< [q][point] [N]
    std::vector<double> mean_ci_lo, mean_ci_hi;   ///< pointwise t-interval of the mean [N]
    std::vector<double> sim_mean_lo, sim_mean_hi; ///< simultaneous band of the mean [N]
    std::vector<double> sim_pred_lo, sim_pred_hi; ///< simultaneous prediction band (member envelope) [N]
    double confidence = 0;                    ///< level of the three lo/hi bands [-]
    double t_crit = 0;                        ///< t_{1-alpha/2, n-1} of the pointwise interval [-]
    double sim_mean_crit = 0;                 ///< c_mean [-]
    double sim_pred_crit = 0;                 ///< c_pred [-]
    int bootstrap = 0;                        ///< B used
    std::uint64_t bootstrap_seed = 0;         ///< seed used for the bootstrap of c_mean
};

/// All bands of `curves` ([member][point], n >= 2 members, every row of size grid.size()).
/// Deterministic: a function of the inputs and o.bootstrap_seed only. Throws std::invalid_argument
/// for fewer than 2 members, ragged rows, non-finite values or bad options.
CurveBand compute_band(const std::vector<double>& grid, const std::vector<int>& branch,
                       const std::vector<std::vector<double>>& curves, const BandOptions& o);

/// The distance at which the mean correlation of two points' seed deviations from the ensemble mean
/// falls to 1/e (calib/scatter_correlation.h, on CurveBand::curves about mean and sd): what
/// `sd_correlation_length` in a measured set, stated or estimated from its specimen curves, can be
/// compared with.
CorrelationLength scatter_correlation_length(const CurveBand& band);

/// Pointwise t-interval half widths t_{1-alpha/2, n-1} s(x)/sqrt(n) of the first `n` members.
std::vector<double> mean_ci_half_width(const std::vector<std::vector<double>>& curves, std::size_t n,
                                       double confidence);

/// Mean, sd and t-interval of the mean of a scalar over the members.
struct ScalarStats {
    std::string name;             ///< e.g. "peak_force"
    std::string unit;             ///< e.g. "N"
    std::vector<double> values;   ///< per member, member order
    double mean = 0, sd = 0;      ///< sample mean and sd (n - 1)
    double ci_lo = 0, ci_hi = 0;  ///< mean -+ t_{1-alpha/2, n-1} sd / sqrt(n)
};
/// Statistics of `values` (>= 2 finite values) at `confidence`.
ScalarStats scalar_stats(std::string name, std::string unit, std::vector<double> values, double confidence);

}  // namespace stalk
