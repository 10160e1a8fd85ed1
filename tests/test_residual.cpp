// Residual statistics: whiteness tests on known synthetic residuals.
#include "calib/residual.h"

#include <catch2/catch.hpp>
#include <gsl/gsl_randist.h>
#include <gsl/gsl_rng.h>

#include <cmath>
#include <memory>

using namespace stalk;

namespace {
struct Rng {
    std::unique_ptr<gsl_rng, decltype(&gsl_rng_free)> r{gsl_rng_alloc(gsl_rng_mt19937), &gsl_rng_free};
    explicit Rng(unsigned long seed) { gsl_rng_set(r.get(), seed); }
    double normal() { return gsl_ran_gaussian(r.get(), 1.0); }
};
}  // namespace

TEST_CASE("on white noise each whiteness test rejects at about alpha, the union at most 2 alpha", "[residual]") {
    // 400 white residuals of 80 points: under H0 the runs test and Ljung-Box each reject with
    // probability ~alpha = 0.05 (normal and chi-square approximations); "structured" is their union,
    // at most 2 alpha. Binomial sd of a rejection share over 400 trials: sqrt(0.05 0.95 / 400) = 0.011,
    // sqrt(0.1 0.9 / 400) = 0.015 for the union.
    Rng rng(7);
    const int trials = 400, n = 80;
    int structured = 0, runs_rejects = 0, lb_rejects = 0;
    double chi2_p_sum = 0;
    std::vector<double> x(n), meas(n), sim(n, 0.0), sigma(n, 2.0);
    for (int k = 0; k < n; ++k) x[k] = 0.001 * k;
    for (int t = 0; t < trials; ++t) {
        for (int k = 0; k < n; ++k) meas[k] = 2.0 * rng.normal();
        const ResidualStats s = residual_stats("bending", x, meas, sim, sigma, {}, 0.05);
        structured += s.structured ? 1 : 0;
        runs_rejects += s.runs_p < 0.05 ? 1 : 0;
        lb_rejects += s.ljung_box_p < 0.05 ? 1 : 0;
        chi2_p_sum += s.chi2_p;
    }
    const double sd1 = std::sqrt(0.05 * 0.95 / trials), sd2 = std::sqrt(0.1 * 0.9 / trials);
    INFO("runs test " << runs_rejects / double(trials) << ", Ljung-Box " << lb_rejects / double(trials) << ", union "
                      << structured / double(trials));
    // each test at its level: 4 sd (the approximations' own error at n = 80 is well below that)
    CHECK(std::abs(runs_rejects / double(trials) - 0.05) < 4 * sd1);
    CHECK(std::abs(lb_rejects / double(trials) - 0.05) < 4 * sd1);
    // the union between alpha and 2 alpha (3 sd)
    CHECK(structured / double(trials) < 0.10 + 3 * sd2);
    CHECK(structured / double(trials) > 0.05 - 3 * sd1);
    // chi2 p-values are uniform under H0: mean 0.5, sd of the mean sqrt(1/12/400) = 0.0144
    CHECK(chi2_p_sum / trials == Approx(0.5).margin(4 * 0.0144));
}

TEST_CASE("a smooth misfit is detected and located", "[residual]") {
    // A model too stiff before the peak and too weak after it: a slow sign change over the curve.
    const int n = 60;
    std::vector<double> x(n), meas(n), sim(n), sigma(n, 1.0);
    Rng rng(3);
    for (int k = 0; k < n; ++k) {
        x[k] = 0.02 * k / (n - 1);                                   // 0..20 mm
        meas[k] = 250 * std::exp(-std::pow((x[k] - 0.006) / 0.006, 2));  // peak at 6 mm
        sim[k] = meas[k] - 3.0 * std::sin(2 * M_PI * x[k] / 0.02) + 0.3 * rng.normal();
    }
    const ResidualStats s = residual_stats("bending", x, meas, sim, sigma, {}, 0.05);
    CHECK(s.structured);
    CHECK(s.runs_p < 1e-6);         // a handful of runs in 60 points (expected ~31)
    CHECK(s.ljung_box_p < 1e-6);
    CHECK(s.lag1_autocorrelation > 0.8);
    // where it lives: the misfit 3 sin(2 pi x / 20 mm) has RMS ~ 3 * 0.7 = 2.1 around and after the
    // peak (x > 2 mm) but only ~3 * 0.33 = 1.0 in the elastic part (x < 2 mm, where the sine is small)
    REQUIRE(s.regions.size() == 3);
    for (const ResidualRegion& r : s.regions) {
        if (r.name == "elastic") CHECK(r.rms_whitened < 1.3);
        else CHECK(r.rms_whitened > 1.5);
    }
}

TEST_CASE("runs test and Ljung-Box on hand-checked sequences", "[residual]") {
    int runs;
    double z, p;
    runs_test({1, -1, 1, -1, 1, -1, 1, -1}, runs, z, p);  // alternating: the maximum, 8 runs
    CHECK(runs == 8);
    // n1 = n2 = 4: mu = 5, var = 2*16*(32-8)/(64*7) = 1.714 -> z = 3/1.309 = 2.291
    CHECK(z == Approx(2.291).epsilon(1e-3));
    runs_test({1, 1, 1, 1, -1, -1, -1, -1}, runs, z, p);  // two runs: z = -2.291
    CHECK(runs == 2);
    CHECK(z == Approx(-2.291).epsilon(1e-3));
    double q, pq;
    ljung_box({1, -1, 1, -1, 1, -1, 1, -1, 1, -1}, 1, q, pq);  // rho_1 = -0.9: Q = 10*12*0.81/9 = 10.8
    CHECK(q == Approx(10.8).epsilon(1e-9));
    CHECK(pq < 0.01);
}

TEST_CASE("noise correlated along the curve: the tests on its innovations keep their level", "[residual]") {
    // AR(1) noise e_k = rho e_(k-1) + sqrt(1 - rho^2) u_k, rho 0.9, unit marginal sd: no misfit, but the
    // pointwise z = e / 1 is autocorrelated, so Ljung-Box on it rejects nearly always; the innovations
    // (e_k - rho e_(k-1)) / sqrt(1 - rho^2) (e_0 itself), which L^-1 e gives for this covariance, are white,
    // and the tests on them reject at about alpha (binomial sd over 400 trials 0.011; 4 sd as above).
    Rng rng(11);
    const int trials = 400, n = 80;
    const double rho = 0.9, q = std::sqrt(1 - rho * rho);
    int lb_pointwise = 0, lb_innov = 0, runs_innov = 0;
    std::vector<double> x(n), meas(n), sim(n, 0.0), sigma(n, 1.0), innov(n);
    for (int k = 0; k < n; ++k) x[k] = 0.001 * k;
    for (int t = 0; t < trials; ++t) {
        meas[0] = rng.normal();
        for (int k = 1; k < n; ++k) meas[k] = rho * meas[k - 1] + q * rng.normal();
        innov[0] = meas[0];
        for (int k = 1; k < n; ++k) innov[k] = (meas[k] - rho * meas[k - 1]) / q;
        lb_pointwise += residual_stats("bending", x, meas, sim, sigma, {}, 0.05).ljung_box_p < 0.05 ? 1 : 0;
        const ResidualStats s = residual_stats("bending", x, meas, sim, sigma, {}, 0.05, innov);
        lb_innov += s.ljung_box_p < 0.05 ? 1 : 0;
        runs_innov += s.runs_p < 0.05 ? 1 : 0;
        REQUIRE(s.whitened[5] == meas[5]);  // the regions and the plots keep the pointwise z
        REQUIRE(s.decorrelated == innov);
    }
    const double sd1 = std::sqrt(0.05 * 0.95 / trials);
    INFO("Ljung-Box pointwise " << lb_pointwise / double(trials) << ", on the innovations " << lb_innov / double(trials)
                                << ", runs on the innovations " << runs_innov / double(trials));
    CHECK(lb_pointwise / double(trials) > 0.9);
    CHECK(std::abs(lb_innov / double(trials) - 0.05) < 4 * sd1);
    CHECK(std::abs(runs_innov / double(trials) - 0.05) < 4 * sd1);
    std::vector<double> short_innov(n - 1);
    CHECK_THROWS_AS(residual_stats("bending", x, meas, sim, sigma, {}, 0.05, short_innov), std::invalid_argument);
}
