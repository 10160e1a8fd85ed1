// Seed ensembles: coverage of the bands on curves of a KNOWN distribution (no DEM), the F-test of
// variances, the seed-count convergence, and a small real ensemble that must not depend on the
// number of OpenMP threads.
#include "core/seeding.h"
#include "uq/bands.h"
#include "uq/ensemble_compare.h"
#include "uq/scatter_test.h"
#include "uq/tools/tiny_ensemble.h"

#include <catch2/catch.hpp>
#include <gsl/gsl_cdf.h>
#include <gsl/gsl_randist.h>
#include <gsl/gsl_rng.h>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <memory>

using namespace stalk;

namespace {
using Rng = std::unique_ptr<gsl_rng, decltype(&gsl_rng_free)>;
Rng make_rng(unsigned long seed) {
    Rng r(gsl_rng_alloc(gsl_rng_mt19937), &gsl_rng_free);
    gsl_rng_set(r.get(), seed);
    return r;
}

// The known distribution: y(x) = mu(x) + sigma(x) e(x), x in [0, 1], e a standard normal field.
double mu(double x) { return 100.0 * std::sin(M_PI * x) + 20.0 * x; }
double sigma(double x) { return 5.0 + 10.0 * x; }
std::vector<double> grid_of(std::size_t m) {
    std::vector<double> g(m);
    for (std::size_t j = 0; j < m; ++j) g[j] = static_cast<double>(j) / static_cast<double>(m - 1);
    return g;
}

/// n curves with independent N(0, 1) noise at every point (white).
std::vector<std::vector<double>> white_curves(gsl_rng* r, std::size_t n, const std::vector<double>& g) {
    std::vector<std::vector<double>> c(n, std::vector<double>(g.size()));
    for (auto& row : c)
        for (std::size_t j = 0; j < g.size(); ++j) row[j] = mu(g[j]) + sigma(g[j]) * gsl_ran_gaussian(r, 1.0);
    return c;
}

/// The field's basis at the grid points, row j: J^-1/2 (cos(pi x_j), sin(pi x_j), ..., cos(J pi x_j), sin(J pi x_j)).
std::vector<double> field_basis(const std::vector<double>& g, int J) {
    std::vector<double> basis(g.size() * 2 * J);
    for (std::size_t j = 0; j < g.size(); ++j)
        for (int i = 0; i < J; ++i) {
            basis[j * 2 * J + 2 * i] = std::cos((i + 1) * M_PI * g[j]) / std::sqrt(static_cast<double>(J));
            basis[j * 2 * J + 2 * i + 1] = std::sin((i + 1) * M_PI * g[j]) / std::sqrt(static_cast<double>(J));
        }
    return basis;
}

/// One draw of the standardised field e (N(0, 1) coefficients in basis order) at the grid points.
void draw_field(gsl_rng* r, const std::vector<double>& basis, int J, double* e, std::size_t points) {
    double ab[64];
    for (int q = 0; q < 2 * J; ++q) ab[q] = gsl_ran_gaussian(r, 1.0);
    for (std::size_t j = 0; j < points; ++j) {
        double v = 0;
        for (int q = 0; q < 2 * J; ++q) v += ab[q] * basis[j * 2 * J + q];
        e[j] = v;
    }
}

/// n curves with a smooth stationary field e(x) = J^-1/2 sum_i (a_i cos(i pi x) + b_i sin(i pi x)),
/// a_i, b_i ~ N(0, 1): Var e(x) = 1 at every x, strongly correlated along the curve like seed scatter.
std::vector<std::vector<double>> smooth_curves(gsl_rng* r, std::size_t n, const std::vector<double>& g, int J = 4) {
    const std::vector<double> basis = field_basis(g, J);
    std::vector<std::vector<double>> c(n, std::vector<double>(g.size()));
    std::vector<double> e(g.size());
    for (auto& row : c) {
        draw_field(r, basis, J, e.data(), g.size());
        for (std::size_t j = 0; j < g.size(); ++j) row[j] = mu(g[j]) + sigma(g[j]) * e[j];
    }
    return c;
}

double binomial_sd(double p, double n) { return std::sqrt(p * (1 - p) / n); }
}  // namespace

TEST_CASE("pointwise mean CI covers the true mean at the nominal share of points", "[ensemble][bands]") {
    const auto rng = make_rng(11);
    const std::vector<double> g = grid_of(2000);
    BandOptions o;
    o.bootstrap = 100;  // the simultaneous band is not looked at here
    const CurveBand b = compute_band(g, std::vector<int>(g.size(), 0), white_curves(rng.get(), 10, g), o);
    std::size_t in = 0;
    for (std::size_t j = 0; j < g.size(); ++j) in += b.mean_ci_lo[j] <= mu(g[j]) && mu(g[j]) <= b.mean_ci_hi[j];
    const double share = static_cast<double>(in) / static_cast<double>(g.size());
    INFO("pointwise coverage " << share);
    // Gaussian data: the t-interval is exact at each point; with independent points the count is
    // Binomial(2000, 0.95): sd 0.0049. Tolerance 4 sd.
    CHECK(std::abs(share - 0.95) <= 4 * binomial_sd(0.95, 2000));
    CHECK(b.t_crit == Approx(gsl_cdf_tdist_Pinv(0.975, 9)).epsilon(1e-15));
}

TEST_CASE("pointwise quantiles estimate the true quantiles", "[ensemble][bands]") {
    const auto rng = make_rng(12);
    const std::vector<double> g = grid_of(100);
    const std::size_t n = 400;
    BandOptions o;
    o.bootstrap = 100;
    const CurveBand b = compute_band(g, std::vector<int>(g.size(), 0), white_curves(rng.get(), n, g), o);
    REQUIRE(b.levels == std::vector<double>{0.05, 0.5, 0.95});
    double worst = 0;
    for (std::size_t q = 0; q < b.levels.size(); ++q) {
        const double p = b.levels[q], z = gsl_cdf_ugaussian_Pinv(p);
        // asymptotic sd of a sample quantile: sqrt(p(1-p)/n) / phi(z) sigma (0.106 sigma at 5/95 %,
        // 0.063 sigma at the median for n = 400); 4.5 sd per point keeps the chance of any of the
        // 300 checks failing by chance at ~300 * 7e-6 = 0.2 %. Plus 0.02 sigma for the O(1/n) bias of
        // the interpolated order statistic (Blom's approximation gives 0.013 sigma at 5/95 %).
        const double sd = std::sqrt(p * (1 - p) / n) / gsl_ran_ugaussian_pdf(z);
        for (std::size_t j = 0; j < g.size(); ++j) {
            const double err = std::abs(b.quantiles[q][j] - (mu(g[j]) + z * sigma(g[j]))) / sigma(g[j]);
            worst = std::max(worst, err / (4.5 * sd + 0.02));
            CHECK(err <= 4.5 * sd + 0.02);
        }
    }
    INFO("worst quantile error / tolerance " << worst);
    CHECK(worst < 1.0);
}

TEST_CASE("simultaneous bands cover whole curves at the nominal rate", "[ensemble][bands]") {
    const auto rng = make_rng(13);
    const std::vector<double> g = grid_of(60);
    const std::vector<int> br(g.size(), 0);
    const int R = 200;
    const std::size_t n = 30;
    BandOptions o;
    o.bootstrap = 1000;
    int mean_band = 0, pointwise_whole = 0, pred_new = 0;
    std::size_t members_inside_min = n;
    double crit_sum = 0;
    for (int rep = 0; rep < R; ++rep) {
        o.bootstrap_seed = 100 + rep;
        const auto curves = smooth_curves(rng.get(), n, g);
        const CurveBand b = compute_band(g, br, curves, o);
        crit_sum += b.sim_mean_crit;
        bool sim_ok = true, pw_ok = true;
        for (std::size_t j = 0; j < g.size(); ++j) {
            sim_ok = sim_ok && b.sim_mean_lo[j] <= mu(g[j]) && mu(g[j]) <= b.sim_mean_hi[j];
            pw_ok = pw_ok && b.mean_ci_lo[j] <= mu(g[j]) && mu(g[j]) <= b.mean_ci_hi[j];
        }
        mean_band += sim_ok;
        pointwise_whole += pw_ok;
        std::size_t inside = 0;
        for (const auto& c : curves) {
            bool ok = true;
            for (std::size_t j = 0; j < g.size(); ++j) ok = ok && b.sim_pred_lo[j] <= c[j] && c[j] <= b.sim_pred_hi[j];
            inside += ok;
        }
        members_inside_min = std::min(members_inside_min, inside);
        const auto fresh = smooth_curves(rng.get(), 1, g)[0];
        bool ok = true;
        for (std::size_t j = 0; j < g.size(); ++j) ok = ok && b.sim_pred_lo[j] <= fresh[j] && fresh[j] <= b.sim_pred_hi[j];
        pred_new += ok;
    }
    const double cov_mean = mean_band / double(R), cov_pw = pointwise_whole / double(R), cov_new = pred_new / double(R);
    INFO("simultaneous mean band " << cov_mean << ", pointwise CI whole curve " << cov_pw << ", new curve in prediction band "
                                   << cov_new);
    // R = 200 independent experiments: binomial sd 0.0154 at 0.95. Tolerance 3 sd + 0.015 for the
    // bootstrap's finite-n error at n = 30 (studentised bootstrap: coverage error O(1/n)).
    CHECK(std::abs(cov_mean - 0.95) <= 3 * binomial_sd(0.95, R) + 0.015);
    // The pointwise interval misses the curve somewhere far more often: the field has 8 degrees of
    // freedom along the curve, so its whole-curve coverage is ~0.75-0.8, not 0.95.
    CHECK(cov_pw < 0.95 - 3 * binomial_sd(0.95, R));
    // In-sample: at least ceil(0.95 * 30) = 29 of the 30 members lie entirely inside, by construction.
    CHECK(members_inside_min >= 29);
    // A fresh curve: ~29/31 = 0.935 (exchangeability of the leave-one-out deviations); 3 binomial
    // sd (0.052) + 0.03 because a member's leave-one-out deviation uses 29 others while a fresh
    // curve is judged against all 30 (not exactly exchangeable).
    CHECK(std::abs(cov_new - 29.0 / 31.0) <= 3 * binomial_sd(29.0 / 31.0, R) + 0.03);

    // The width, against its exact value: the coverage checks above cannot see a band that is too wide
    // (coverage 1 passes them). The exact critical value of the simultaneous mean band is the 0.95
    // quantile of max_j |mean_j - mu_j| / (s_j / sqrt(n)) over ensembles of n curves of this field,
    // estimated here by direct simulation (M ensembles; its standard error from the order statistics'
    // binomial spread, about 0.3 %). The bootstrap estimates it from one ensemble each time, with an
    // O(1/n) bias; their mean over the R experiments must lie within 5 % of it (a band 10 % too wide
    // covers about 0.98 instead of 0.95).
    const int M = 20000;
    const std::vector<double> basis = field_basis(g, 4);
    const auto rng_exact = make_rng(99);
    std::vector<double> maxt(M), e(n * g.size());
    for (int m = 0; m < M; ++m) {
        // the standardised field (the same draws as smooth_curves): mu and sigma cancel in the t ratio
        for (std::size_t k = 0; k < n; ++k) draw_field(rng_exact.get(), basis, 4, e.data() + k * g.size(), g.size());
        double worst = 0;
        for (std::size_t j = 0; j < g.size(); ++j) {
            double s1 = 0, s2 = 0;
            for (std::size_t k = 0; k < n; ++k) s1 += e[k * g.size() + j];
            const double mean = s1 / n;
            for (std::size_t k = 0; k < n; ++k) s2 += (e[k * g.size() + j] - mean) * (e[k * g.size() + j] - mean);
            worst = std::max(worst, std::abs(mean) / std::sqrt(s2 / (n - 1) / n));
        }
        maxt[m] = worst;
    }
    std::sort(maxt.begin(), maxt.end());
    const double exact_crit = maxt[static_cast<std::size_t>(0.95 * M)];
    const double mean_crit = crit_sum / R;
    INFO("simultaneous mean band: critical value " << mean_crit << " (mean of " << R << " bootstraps) against "
                                                     << exact_crit << " (direct simulation)");
    CHECK(mean_crit == Approx(exact_crit).epsilon(0.05));
}

TEST_CASE("the scatter's correlation length: an exponential field's own length, white noise below one step",
          "[ensemble][bands]") {
    // Members of an Ornstein-Uhlenbeck field on 201 points 0.1 mm apart: corr(d) = exp(-d / 1.5 mm) exactly.
    // With 400 members a correlation near 1/e is estimated to about 0.04 per pair, the bin mean (about 185
    // overlapping pairs) to about 0.015, i.e. 4 % of l at the crossing: 10 % is 2.5 of those.
    const auto rng = make_rng(2026);
    const std::size_t points = 201, members = 400;
    const double h = 1e-4, ell = 1.5e-3, rho = std::exp(-h / ell);
    std::vector<double> g(points);
    for (std::size_t j = 0; j < points; ++j) g[j] = h * static_cast<double>(j);
    const std::vector<int> branch(points, 0);
    std::vector<std::vector<double>> ou(members, std::vector<double>(points)), white = ou, same = ou;
    for (std::size_t k = 0; k < members; ++k) {
        double e = gsl_ran_gaussian(rng.get(), 1.0);
        const double common = gsl_ran_gaussian(rng.get(), 1.0);
        for (std::size_t j = 0; j < points; ++j) {
            if (j > 0) e = rho * e + std::sqrt(1 - rho * rho) * gsl_ran_gaussian(rng.get(), 1.0);
            ou[k][j] = 100 + 7 * e;
            white[k][j] = 100 + 7 * gsl_ran_gaussian(rng.get(), 1.0);
            same[k][j] = 100 + (1 + 1e3 * g[j]) * common;  // one draw per member: correlation 1 at every distance
        }
    }
    BandOptions o;
    o.bootstrap = 100;
    const CorrelationLength l_ou = scatter_correlation_length(compute_band(g, branch, ou, o));
    CHECK(l_ou.reached);
    CHECK(l_ou.pairs == static_cast<long>(points * (points - 1) / 2));
    CHECK(l_ou.length == Approx(ell).epsilon(0.10));
    const CorrelationLength l_white = scatter_correlation_length(compute_band(g, branch, white, o));
    CHECK(l_white.reached);
    CHECK(l_white.length < h);  // neighbours already uncorrelated: the crossing lies inside the first step
    const CorrelationLength l_same = scatter_correlation_length(compute_band(g, branch, same, o));
    CHECK_FALSE(l_same.reached);  // never falls to 1/e: the largest distance, a lower bound
    CHECK(l_same.length == Approx(g.back()).epsilon(1e-9));
    // two branches are never paired: the unloading half of an OU loading curve shuffled against it adds no pairs
    std::vector<int> two(points, 0);
    for (std::size_t j = points / 2 + 1; j < points; ++j) two[j] = 1;
    const CorrelationLength l_two = scatter_correlation_length(compute_band(g, two, ou, o));
    const long a = static_cast<long>(points / 2 + 1), b = static_cast<long>(points - points / 2 - 1);
    CHECK(l_two.pairs == a * (a - 1) / 2 + b * (b - 1) / 2);
}

TEST_CASE("the band is a deterministic function of the curves and the bootstrap seed", "[ensemble][bands]") {
    const auto rng = make_rng(14);
    const std::vector<double> g = grid_of(30);
    const auto curves = smooth_curves(rng.get(), 8, g);
    BandOptions o;
    const CurveBand a = compute_band(g, std::vector<int>(g.size(), 0), curves, o);
    const CurveBand b = compute_band(g, std::vector<int>(g.size(), 0), curves, o);
    o.bootstrap_seed = 2;
    const CurveBand c = compute_band(g, std::vector<int>(g.size(), 0), curves, o);
    CHECK(a.sim_mean_crit == b.sim_mean_crit);  // exact: same seed, same sequential bootstrap
    CHECK(a.sim_mean_crit != c.sim_mean_crit);  // another seed resamples differently (B = 2000 draws)
    // the two critical values estimate the same quantile: their bootstrap noise is a few % of it
    CHECK(std::abs(a.sim_mean_crit / c.sim_mean_crit - 1.0) < 0.1);
    CHECK_THROWS_WITH(compute_band(g, std::vector<int>(g.size(), 0), {curves[0]}, o), Catch::Contains("band.members"));
    o.confidence = 1.5;
    CHECK_THROWS_WITH(compute_band(g, std::vector<int>(g.size(), 0), curves, o), Catch::Contains("ensemble.confidence"));
}

TEST_CASE("F-test of variances: a tabulated case and uniform p-values under the null", "[ensemble][scatter]") {
    // Upper 2.5 % point of F(10, 10) is 3.7168 (4 decimals of the standard tables), so the
    // two-sided p at F = 3.7168 is 0.05; the table's rounding (5e-5 in F, density ~0.03 there)
    // moves p by < 1e-5.
    const VarianceFTest t = f_test_variances(std::sqrt(3.7168), 11, 1.0, 11);
    CHECK(t.statistic == Approx(3.7168).epsilon(1e-14));
    CHECK(t.dof_model == 10);
    CHECK(t.dof_measured == 10);
    CHECK(std::abs(t.p_value - 0.05) < 1e-5);
    // at the edge of significance the sd-ratio CI just touches 1 (CI and test agree); same rounding
    CHECK(std::abs(t.ratio_lo - 1.0) < 1e-4);
    CHECK(f_test_variances(1.0, 11, std::sqrt(3.7168), 11).p_value == Approx(t.p_value).epsilon(1e-10));  // symmetric
    // F = 1 with equal dof is the median of F(9, 9): P = Q = 1/2, p = 1 up to GSL's rounding
    CHECK(f_test_variances(6.8, 10, 6.8, 10).p_value == Approx(1.0).margin(1e-12));
    // no model scatter at all (CoV 0): F = 0, significantly smaller than any measured scatter
    const VarianceFTest z = f_test_variances(0.0, 30, 6.8, 10);
    CHECK(z.statistic == 0.0);
    CHECK(z.p_value == 0.0);
    CHECK(z.ratio_lo == 0.0);
    CHECK(z.ratio_hi == 0.0);
    CHECK_THROWS_WITH(f_test_variances(-1.0, 30, 6.8, 10), Catch::Contains("f_test.sd_model"));

    // Under the null the p-value is uniform: shares below 0.05, 0.25, 0.5, 0.75 of 4000 tests
    // within 4 binomial sd (at most 0.032).
    const auto rng = make_rng(21);
    const int N = 4000;
    int below[4] = {0, 0, 0, 0};
    const double cut[4] = {0.05, 0.25, 0.5, 0.75};
    for (int i = 0; i < N; ++i) {
        auto sd_of = [&](int n) {
            std::vector<double> v(n);
            for (double& x : v) x = gsl_ran_gaussian(rng.get(), 3.0);
            double m = 0, s = 0;
            for (double x : v) m += x / n;
            for (double x : v) s += (x - m) * (x - m);
            return std::sqrt(s / (n - 1));
        };
        const double p = f_test_variances(sd_of(30), 30, sd_of(10), 10).p_value;
        for (int k = 0; k < 4; ++k) below[k] += p < cut[k];
    }
    for (int k = 0; k < 4; ++k) CHECK(std::abs(below[k] / double(N) - cut[k]) <= 4 * binomial_sd(cut[k], N));
    CHECK_THROWS_WITH(f_test_variances(1.0, 1, 1.0, 10), Catch::Contains("f_test.n_model"));
}

TEST_CASE("mean-CI width against the number of seeds follows t/sqrt(n)", "[ensemble][scatter]") {
    const auto rng = make_rng(31);
    const std::vector<double> g = grid_of(50);
    const auto curves = white_curves(rng.get(), 200, g);
    // scale = 100 N, target 2 %: half width 2 N; sigma(x) averages 10 N
    const SeedConvergence s = seed_convergence(curves, 0.95, 0.02, 100.0, "white");
    REQUIRE(s.n.size() == 199);
    CHECK(s.n.front() == 2);
    CHECK(s.n.back() == 200);
    // expected hw(n) = t_{n-1} sbar(n)/sqrt(n), sbar the grid-averaged sd (10 N); at n = 200 the
    // average of 50 independent sample sds (each relative sd 1/sqrt(2*199) = 0.050) has relative sd
    // 0.007, and E s = 0.9987 sigma: tolerance 4 * 0.007 + 0.0013 = 0.03 relative.
    const double expect = gsl_cdf_tdist_Pinv(0.975, 199) * 10.0 / std::sqrt(200.0);
    CHECK(std::abs(s.half_width.back() / expect - 1.0) < 0.03);
    // n for 2 N: t_{n-1} 10 / sqrt(n) <= 2 -> n_true; n scales with sbar^2 (relative 2 * 0.03)
    int n_true = 2;
    while (gsl_cdf_tdist_Pinv(0.975, n_true - 1.0) * 10.0 / std::sqrt(double(n_true)) > 2.0) ++n_true;
    INFO("n_true " << n_true << " predicted " << s.n_needed_predicted << " observed " << s.n_needed_observed);
    CHECK(std::abs(s.n_needed_predicted / double(n_true) - 1.0) < 0.07);
    // observed: first crossing of a noisy decreasing sequence (relative noise ~1 % at n ~ 100 against
    // a slope of 0.5 %/member): within 15 %.
    CHECK(std::abs(s.n_needed_observed / double(n_true) - 1.0) < 0.15);
}

TEST_CASE("a small DEM ensemble gives identical results with 1 and 2 OpenMP threads", "[ensemble][slow]") {
    const testing::TinyEnsemble t = testing::tiny_ensemble(4);
    const int threads_before = omp_get_max_threads();
    omp_set_num_threads(1);
    const EnsembleResult one = run_ensemble(t.lab, t.material, t.options);
    omp_set_num_threads(2);
    const EnsembleResult two = run_ensemble(t.lab, t.material, t.options);
    CHECK(first_difference(one, two) == "");

    // recorded seeds and structure
    REQUIRE(one.seeds.size() == 4);
    for (std::size_t k = 0; k < 4; ++k) CHECK(one.seeds[k] == derive_seed(77, k));
    CHECK(one.bending.enabled);
    CHECK_FALSE(one.compression.enabled);
    REQUIRE(one.bending.has_band);
    CHECK(one.bending.grid_source == "member0");
    const CurveBand& b = one.bending.band;
    REQUIRE(b.curves.size() == 4);
    // the mean lies within the members and the envelope holds ceil(0.95 * 4) = 4 members (all)
    double peak = 0;
    for (double v : b.mean) peak = std::max(peak, v);
    REQUIRE(peak > 0);
    // the seeds matter (CoV 0.4): somewhere the members differ by more than 1 % of the peak
    CHECK(*std::max_element(b.sd.begin(), b.sd.end()) > 0.01 * peak);
    for (std::size_t j = 0; j < b.grid.size(); ++j) {
        double lo = b.curves[0][j], hi = lo;
        for (const auto& c : b.curves) lo = std::min(lo, c[j]), hi = std::max(hi, c[j]);
        CHECK(b.mean[j] >= lo - 1e-12 * peak);  // rounding of a 4-term mean
        CHECK(b.mean[j] <= hi + 1e-12 * peak);
        for (const auto& c : b.curves) CHECK(b.sim_pred_lo[j] <= c[j]);
        for (const auto& c : b.curves) CHECK(c[j] <= b.sim_pred_hi[j]);
    }
    const ScalarStats* pf = one.bending.scalar("peak_force");
    REQUIRE(pf != nullptr);
    CHECK(pf->values.size() == 4);
    CHECK(pf->ci_lo <= pf->mean);
    CHECK(pf->mean <= pf->ci_hi);
    REQUIRE(one.bending.scalar("broken_from_start") != nullptr);

    // the same members on a measured grid; the seed-mean as "measurement" lies inside every band
    // (n = 4: the mean is always between the 5 % and 95 % quantiles, see the order statistics)
    MeasuredSet meas;
    MeasuredCurve mc;
    mc.test = "bending";
    for (double x = 2e-4; x <= 0.004 * (1 + 1e-9); x += 2e-4) mc.x.push_back(x);
    mc.y.assign(mc.x.size(), 0.0);
    meas.bending = mc;
    EnsembleResult on_grid = run_ensemble(t.lab, t.material, t.options, &meas);
    omp_set_num_threads(threads_before);
    CHECK(on_grid.bending.grid_source == "measured");
    meas.bending->y = on_grid.bending.band.mean;
    const ScatterReport rep = scatter_test(on_grid, meas);
    REQUIRE(rep.coverage.size() == 1);
    CHECK(rep.coverage[0].in_quantile_band == 1.0);
    CHECK(rep.coverage[0].in_prediction_band == 1.0);
    CHECK(rep.coverage[0].in_mean_ci == 1.0);
    // and a measurement far above every band from the middle of the grid on: the shares are exactly
    // those of the first half (the bands are not "always covered")
    const std::size_t m = meas.bending->y.size(), half = m / 2;
    for (std::size_t j = half; j < m; ++j) meas.bending->y[j] += 1e3 * peak;
    const ScatterReport off = scatter_test(on_grid, meas);
    REQUIRE(off.coverage.size() == 1);
    const double share = static_cast<double>(half) / static_cast<double>(m);
    CHECK(off.coverage[0].in_quantile_band == Approx(share).epsilon(1e-12));
    CHECK(off.coverage[0].in_prediction_band == Approx(share).epsilon(1e-12));
    CHECK(off.coverage[0].in_mean_ci == Approx(share).epsilon(1e-12));
    CHECK_FALSE(rep.has_cutting);
    REQUIRE(rep.convergence.size() == 1);
    CHECK(rep.convergence[0].n == std::vector<int>{2, 3, 4});
}

TEST_CASE("ensemble options are validated with field, rule and value", "[ensemble]") {
    const testing::TinyEnsemble t = testing::tiny_ensemble(4);
    EnsembleOptions o = t.options;
    o.members = 1;
    CHECK_THROWS_WITH(run_ensemble(t.lab, t.material, o), Catch::Contains("ensemble.members must be >= 2 (got 1)"));
    o = t.options;
    o.quantiles = {0.5, 0.05};
    CHECK_THROWS_WITH(run_ensemble(t.lab, t.material, o), Catch::Contains("ensemble.quantiles[1]"));
    o = t.options;
    o.bootstrap = 10;
    CHECK_THROWS_WITH(run_ensemble(t.lab, t.material, o), Catch::Contains("ensemble.bootstrap must be >= 100 (got 10)"));
    o = t.options;
    o.bending = false;
    CHECK_THROWS_WITH(run_ensemble(t.lab, t.material, o), Catch::Contains("ensemble.tests"));
}
