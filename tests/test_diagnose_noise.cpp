// The noise model of the residual loop (calib/diagnose.h): the shrunk seed covariance and the noise
// covariance Sigma with a measured scatter correlated along a curve, against known covariances and the
// closed form of an AR(1) correlation matrix.
#include "calib/diagnose.h"

#include <catch2/catch.hpp>
#include <gsl/gsl_randist.h>
#include <gsl/gsl_rng.h>

#include <cmath>

using namespace stalk;

TEST_CASE("shrunk covariance recovers a known covariance and shrinks independent rows", "[diagnose]") {
    gsl_rng* rng = gsl_rng_alloc(gsl_rng_mt19937);
    gsl_rng_set(rng, 7);
    const int N = 4000;
    Eigen::MatrixXd X(3, N);
    for (int k = 0; k < N; ++k) {
        const double a = gsl_ran_gaussian(rng, 1), b = gsl_ran_gaussian(rng, 1);
        X(0, k) = 2 * a;
        X(1, k) = a + b;            // corr(0,1) = 1/sqrt(2)
        X(2, k) = gsl_ran_gaussian(rng, 3);
    }
    double lambda = -1;
    const Eigen::MatrixXd C = shrunk_covariance(X, lambda);
    // sampling error of a variance with N = 4000: sqrt(2/N) = 2.2 %; allow 4 sd
    CHECK(C(0, 0) == Approx(4.0).epsilon(0.09));
    CHECK(C(1, 1) == Approx(2.0).epsilon(0.09));
    CHECK(C(2, 2) == Approx(9.0).epsilon(0.09));
    CHECK(C(0, 1) == Approx(2.0).epsilon(0.1));  // cov = 2; shrinkage is tiny when a correlation is strong
    CHECK(lambda >= 0.0);
    CHECK(lambda < 0.05);
    Eigen::MatrixXd Y(4, 50);
    for (int k = 0; k < 50; ++k)
        for (int i = 0; i < 4; ++i) Y(i, k) = gsl_ran_gaussian(rng, 1);
    shrunk_covariance(Y, lambda);
    CHECK(lambda > 0.5);  // no true correlation: the estimate is shrunk most of the way
    gsl_rng_free(rng);
}

TEST_CASE("a stated correlation length makes the measured scatter an AR(1) process along the curve", "[diagnose]") {
    // rows on an even grid dx apart with excess variance sigma^2 (no seed covariance): the measured part of
    // Sigma is then sigma^2 rho^|i-j| with rho = exp(-dx / l), whose inverse is known in closed form
    const int m = 30;
    const double dx = 0.5e-3, ell = 2e-3, sigma = 1.7, nm = 10;
    const double rho = std::exp(-dx / ell);
    OutputRows rows;
    auto add = [&](const std::string& t, double x, int branch, double length) {
        rows.test.push_back(t);
        rows.x.push_back(x);
        rows.branch.push_back(branch);
        rows.measured.push_back(0.0);  // no floor: it scales with the largest |y_m|
        rows.measured_sd.push_back(sigma * std::sqrt(nm));
        rows.n_measured.push_back(nm);
        rows.sd_correlation_length.push_back(length);
    };
    for (int k = 0; k < m; ++k) add("bending", k * dx, 0, ell);
    for (int k = 0; k < 4; ++k) add("compression", 0.1 * k, 0, 0.2);  // loading ...
    for (int k = 0; k < 4; ++k) add("compression", 0.1 * k, 1, 0.2);  // ... and unloading at the same x
    add("cutting", 0.0, 0, 0.0);
    const Eigen::Index n = static_cast<Eigen::Index>(rows.size());
    const Eigen::MatrixXd S = noise_covariance(rows, Eigen::MatrixXd::Zero(n, n), 3, 1e-3);
    for (int i = 0; i < m; ++i)
        for (int j = 0; j < m; ++j) REQUIRE(S(i, j) == Approx(sigma * sigma * std::pow(rho, std::abs(i - j))).epsilon(1e-12));
    // compression: correlated within a branch (0.1 apart, l 0.2), never across branches, tests or with the cut
    CHECK(S(m, m + 1) == Approx(sigma * sigma * std::exp(-0.5)).epsilon(1e-12));
    CHECK(S(m, m + 4) == 0.0);
    CHECK(S(m + 1, m + 5) == 0.0);
    CHECK(S(0, m) == 0.0);
    CHECK(S(n - 1, n - 1) == Approx(sigma * sigma).epsilon(1e-12));
    for (Eigen::Index i = 0; i < n - 1; ++i) CHECK(S(i, n - 1) == 0.0);
    // a constant residual c over the bending rows: chi2 = c^2 / sigma^2 (m - (m - 2) rho) / (1 + rho), the
    // sum of the AR(1) correlation matrix's tridiagonal inverse (m = 30 independent rows would give 30 c^2/sigma^2)
    const Eigen::MatrixXd B = S.topLeftCorner(m, m);
    const double c = 0.9;
    const Eigen::VectorXd r = Eigen::VectorXd::Constant(m, c);
    const double chi2 = r.dot(B.llt().solve(r));
    CHECK(chi2 == Approx(c * c / (sigma * sigma) * (m - (m - 2) * rho) / (1 + rho)).epsilon(1e-10));
    // effective rows: (tr B)^2 / |B|_F^2 = m^2 / (m + 2 sum_k (m - k) rho^(2k)); m when independent
    double f2 = m;
    for (int k = 1; k < m; ++k) f2 += 2.0 * (m - k) * std::pow(rho, 2 * k);
    CHECK(effective_rows(B) == Approx(m * m / f2).epsilon(1e-12));
    CHECK(effective_rows(B) < 0.5 * m);  // rho 0.78: the curve is worth fewer than half its rows
    // a measure of correlation, not of unequal variances: rows scaled by 1 .. 1000 are worth as much
    Eigen::VectorXd scale(m);
    for (int k = 0; k < m; ++k) scale(k) = std::pow(1000.0, k / double(m - 1));
    CHECK(effective_rows(scale.asDiagonal() * B * scale.asDiagonal()) == Approx(effective_rows(B)).epsilon(1e-12));
    CHECK(effective_rows(Eigen::MatrixXd(scale.cwiseProduct(scale).asDiagonal())) == Approx(m).epsilon(1e-12));
    // without lengths (empty, or all 0) every row is independent, with the same variances
    OutputRows independent = rows;
    independent.sd_correlation_length.clear();
    const Eigen::MatrixXd D = noise_covariance(independent, Eigen::MatrixXd::Zero(n, n), 3, 1e-3);
    CHECK((D - Eigen::MatrixXd(D.diagonal().asDiagonal())).norm() == 0.0);
    CHECK((D.diagonal() - S.diagonal()).norm() == 0.0);
    CHECK(effective_rows(D.topLeftCorner(m, m)) == Approx(m).epsilon(1e-12));
    independent.sd_correlation_length.assign(rows.size(), 0.0);
    CHECK((noise_covariance(independent, Eigen::MatrixXd::Zero(n, n), 3, 1e-3) - D).norm() == 0.0);
    independent.sd_correlation_length.resize(3);
    CHECK_THROWS_AS(noise_covariance(independent, Eigen::MatrixXd::Zero(n, n), 3, 1e-3), std::invalid_argument);
}

TEST_CASE("specimen values give the correlation of the excess over the model's scatter", "[diagnose]") {
    // 400 specimens on 120 rows 0.1 mm apart: each = a smooth part (an OU field, l = 2 mm, sd 5: what the
    // model's seeds reproduce) + an excess (an OU field of length l_e, sd 3). Given the smooth part's exact
    // covariance as the model's, the excess's length comes back; given none, a mixture's length, longer.
    // The excess is a difference of two covariances, so its length is less sure than a whole scatter's:
    // over 40 draws of this set-up (session 21) l / l_e = 0.974 +- 0.156; the tolerance 45 % is about three
    // sd (this draw: 0.585 mm). A white excess falls below 1/e within the first step.
    const std::size_t m = 120, ns = 400;
    const double h = 1e-4, l_model = 2e-3, s_model = 5, s_ex = 3;
    gsl_rng* rng = gsl_rng_alloc(gsl_rng_mt19937);
    auto ou = [&](double ell, double sd) {
        const double rho = ell > 0 ? std::exp(-h / ell) : 0.0;
        std::vector<double> v(m);
        double e = gsl_ran_gaussian(rng, 1.0);
        for (std::size_t j = 0; j < m; ++j) {
            if (j > 0) e = rho * e + std::sqrt(1 - rho * rho) * gsl_ran_gaussian(rng, 1.0);
            v[j] = sd * e;
        }
        return v;
    };
    Eigen::MatrixXd C(m, m);
    for (std::size_t i = 0; i < m; ++i)
        for (std::size_t j = 0; j < m; ++j) C(i, j) = s_model * s_model * std::exp(-h * std::abs(double(i) - double(j)) / l_model);
    for (const double l_ex : {0.5e-3, 0.0}) {
        gsl_rng_set(rng, 77);
        OutputRows rows;
        std::vector<std::vector<double>> spec(ns);
        for (auto& sp : spec) {
            const std::vector<double> a = ou(l_model, s_model), b = ou(l_ex, s_ex);
            for (std::size_t j = 0; j < m; ++j) sp.push_back(100 + a[j] + b[j]);
        }
        for (std::size_t j = 0; j < m; ++j) {
            rows.test.push_back("bending");
            rows.x.push_back(h * double(j));
            rows.branch.push_back(0);
            rows.measured.push_back(100);
            rows.measured_sd.push_back(std::sqrt(s_model * s_model + s_ex * s_ex));
            rows.n_measured.push_back(double(ns));
            rows.sd_correlation_length.push_back(0.0);
            std::vector<double> v;
            for (const auto& sp : spec) v.push_back(sp[j]);
            rows.specimen_values.push_back(v);
        }
        std::map<std::string, CorrelationLength> est;
        const Eigen::MatrixXd S = noise_covariance(rows, C, 3, 0.0, &est);
        REQUIRE(est.count("bending") == 1);
        INFO("excess length " << l_ex << ": estimated " << est["bending"].length);
        if (l_ex > 0) {
            CHECK(est["bending"].length == Approx(l_ex).epsilon(0.45));
            // Sigma's excess part carries it: S = C (1/3 + 1/400) + excess sd^2 / 400 exp(-dx / l)
            const double ell = est["bending"].length, ex = (s_ex * s_ex) / double(ns);
            CHECK(S(0, 5) == Approx(C(0, 5) * (1.0 / 3 + 1.0 / ns) + ex * std::exp(-5 * h / ell)).epsilon(1e-9));
        } else {
            CHECK(est["bending"].length < h);  // a white excess
        }
        // without the model's covariance the whole scatter is the excess: a mixture, longer than the excess alone
        std::map<std::string, CorrelationLength> all;
        (void)noise_covariance(rows, Eigen::MatrixXd::Zero(m, m), 3, 0.0, &all);
        CHECK(all["bending"].length > 2 * std::max(l_ex, h));
    }
    gsl_rng_free(rng);
}
