#include "calib/residual.h"

#include <gsl/gsl_cdf.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace stalk {

void runs_test(const std::vector<double>& z, int& runs, double& z_score, double& p) {
    int n_pos = 0, n_neg = 0, last = 0;
    runs = 0;
    for (double v : z) {
        const int s = v > 0 ? 1 : (v < 0 ? -1 : 0);
        if (s == 0) continue;
        s > 0 ? ++n_pos : ++n_neg;
        if (s != last) ++runs;
        last = s;
    }
    const double n1 = n_pos, n2 = n_neg, n = n1 + n2;
    if (n1 == 0 || n2 == 0) {  // all of one sign: as structured as it gets
        z_score = -INFINITY;
        p = n >= 2 ? 2.0 * std::pow(0.5, n) : 1.0;  // probability of n equal signs under H0
        return;
    }
    const double mu = 2 * n1 * n2 / n + 1;
    const double var = 2 * n1 * n2 * (2 * n1 * n2 - n) / (n * n * (n - 1));
    z_score = var > 0 ? (runs - mu) / std::sqrt(var) : 0.0;
    p = 2.0 * gsl_cdf_ugaussian_P(-std::abs(z_score));
}

void ljung_box(const std::vector<double>& z, int lags, double& q, double& p) {
    const std::size_t n = z.size();
    q = 0;
    p = 1;
    if (n < 3 || lags < 1) return;
    double mean = 0;
    for (double v : z) mean += v;
    mean /= n;
    double c0 = 0;
    for (double v : z) c0 += (v - mean) * (v - mean);
    if (c0 <= 0) return;
    for (int h = 1; h <= lags && h < static_cast<int>(n); ++h) {
        double ch = 0;
        for (std::size_t k = h; k < n; ++k) ch += (z[k] - mean) * (z[k - h] - mean);
        const double rho = ch / c0;
        q += rho * rho / static_cast<double>(n - h);
    }
    q *= static_cast<double>(n) * (n + 2);
    p = gsl_cdf_chisq_Q(q, lags);
}

ResidualStats residual_stats(const std::string& test, const std::vector<double>& x, const std::vector<double>& measured,
                             const std::vector<double>& simulated, const std::vector<double>& sigma,
                             const std::vector<int>& branch, double alpha, const std::vector<double>& decorrelated) {
    const std::size_t n = x.size();
    if (measured.size() != n || simulated.size() != n || sigma.size() != n || (!branch.empty() && branch.size() != n) ||
        (!decorrelated.empty() && decorrelated.size() != n))
        throw std::invalid_argument("residual_stats: x, measured, simulated, sigma (and branch, decorrelated) must have equal lengths");
    ResidualStats s;
    s.test = test;
    s.x = x;
    s.sigma = sigma;
    for (std::size_t k = 0; k < n; ++k) {
        if (!(sigma[k] > 0)) throw std::invalid_argument("residual_stats: sigma must be > 0 at every point (point " + std::to_string(k) + ")");
        s.residual.push_back(measured[k] - simulated[k]);
        s.whitened.push_back(s.residual.back() / sigma[k]);
    }
    s.decorrelated = decorrelated;
    const std::vector<double>& z = decorrelated.empty() ? s.whitened : decorrelated;  // what the noise tests see
    for (double v : z) s.chi2 += v * v;
    s.chi2_p = n ? gsl_cdf_chisq_Q(s.chi2, static_cast<double>(n)) : 1.0;
    runs_test(z, s.runs, s.runs_z, s.runs_p);
    s.ljung_box_lags = static_cast<int>(std::clamp<std::size_t>(n / 5, 1, 10));
    ljung_box(z, s.ljung_box_lags, s.ljung_box_q, s.ljung_box_p);
    if (n > 1) {
        double num = 0, den = 0;
        for (std::size_t k = 0; k < n; ++k) den += z[k] * z[k];
        for (std::size_t k = 1; k < n; ++k) num += z[k] * z[k - 1];
        s.lag1_autocorrelation = den > 0 ? num / den : 0.0;
    }
    s.structured = s.runs_p < alpha || s.ljung_box_p < alpha;

    // regions
    auto region_of = [&](std::size_t k) -> std::string {
        const int b = branch.empty() ? 0 : branch[k];
        if (test == "bending") {
            double xp = 0, fp = -INFINITY;
            for (std::size_t j = 0; j < n; ++j)
                if ((branch.empty() || branch[j] == 0) && measured[j] > fp) fp = measured[j], xp = x[j];
            if (b == 1) return "unloading";
            return x[k] < xp / 3 ? "elastic" : (x[k] <= 1.5 * xp ? "around_peak" : "post_peak");
        }
        if (test == "compression") {
            if (b == 1) return "unloading";
            return x[k] < 0.05 ? "initial" : (x[k] <= 0.35 ? "plateau" : "rise");
        }
        return "all";
    };
    for (std::size_t k = 0; k < n; ++k) {
        const std::string name = region_of(k);
        auto it = std::find_if(s.regions.begin(), s.regions.end(), [&](const ResidualRegion& r) { return r.name == name; });
        if (it == s.regions.end()) {
            s.regions.push_back(ResidualRegion{name, 0, 0, 0});
            it = s.regions.end() - 1;
        }
        ++it->points;
        it->rms_whitened += s.whitened[k] * s.whitened[k];
        it->mean_whitened += s.whitened[k];
    }
    for (ResidualRegion& r : s.regions) {
        r.rms_whitened = std::sqrt(r.rms_whitened / r.points);
        r.mean_whitened /= r.points;
    }
    return s;
}

}  // namespace stalk
