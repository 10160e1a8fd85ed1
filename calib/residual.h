// Residual of a calibrated model against a measured curve, and its structure (issue 6, first step).
//
// residual r_k = F_meas(x_k) - F_sim_mean(x_k) on the measured grid, whitened by
//   sigma_k^2 = sd_seed(x_k)^2 / n_seeds + sd_meas(x_k)^2
// (seed spread of the model's mean from an ensemble, and the measurement's own spread). Then:
//   chi2        sum z_k^2 with its p-value against chi-square(n)            (is the misfit larger than the noise?)
//   runs test   Wald-Wolfowitz runs of the signs of z, normal approximation  (is it random in sign?)
//   Ljung-Box   Q = n(n+2) sum_{h=1..H} rho_h^2/(n-h), chi-square(H)         (is it autocorrelated?)
//   regions     RMS of z in the physically meaningful parts of the curve     (where does it live?)
// "structured" means the runs test or the Ljung-Box test rejects whiteness at `alpha`.
// With noise correlated from point to point (diagnose: a curve's sd_correlation_length) z is
// autocorrelated under "no misfit" too; the caller then passes the residual whitened with the full
// covariance block (L^-1 r, L L^T the block: for a correlation along the curve, row k's innovation
// given the rows before it), and chi2, runs, Ljung-Box and lag-1 autocorrelation are computed on it
// instead. The regions stay on the pointwise z.
#pragma once

#include <string>
#include <vector>

namespace stalk {

struct ResidualRegion {
    std::string name;   ///< e.g. "elastic", "around_peak", "post_peak", "plateau", "rise", "unloading"
    int points = 0;
    double rms_whitened = 0;  ///< RMS of z in the region [-]
    double mean_whitened = 0; ///< mean of z (sign: measured above model when > 0) [-]
};

struct ResidualStats {
    std::string test;
    std::vector<double> x, residual, sigma, whitened;
    std::vector<double> decorrelated;  ///< the caller's fully whitened residual, if given (else empty)
    double chi2 = 0, chi2_p = 1;
    double lag1_autocorrelation = 0;
    double ljung_box_q = 0, ljung_box_p = 1;
    int ljung_box_lags = 0;
    int runs = 0;
    double runs_z = 0, runs_p = 1;
    bool structured = false;
    std::vector<ResidualRegion> regions;
};

/// Statistics of a curve residual. `branch` may be empty (all loading). `alpha` significance level.
/// Regions: bending (peak abscissa from the measured curve): elastic x < x_peak/3, around_peak
/// x_peak/3..1.5 x_peak, post_peak beyond; compression (x as fraction of D): initial < 0.05,
/// plateau 0.05-0.35, rise > 0.35 (loading), unloading (branch 1); other tests: one region "all".
ResidualStats residual_stats(const std::string& test, const std::vector<double>& x, const std::vector<double>& measured,
                             const std::vector<double>& simulated, const std::vector<double>& sigma,
                             const std::vector<int>& branch, double alpha = 0.05,
                             const std::vector<double>& decorrelated = {});

/// Wald-Wolfowitz runs test on the signs of z (zeros dropped): number of runs, z score, two-sided p.
void runs_test(const std::vector<double>& z, int& runs, double& z_score, double& p);
/// Ljung-Box statistic with `lags` lags and its p-value.
void ljung_box(const std::vector<double>& z, int lags, double& q, double& p);

}  // namespace stalk
