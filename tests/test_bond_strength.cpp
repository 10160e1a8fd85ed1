// Tests of core/bond_strength: statistics of the stochastic bond strengths and determinism.
// Statistical tolerances are 4 standard errors (SE) of the estimator at the sample size used:
// a two-sided 4-sigma band is missed with probability 6e-5 per check; the seeds are fixed, so a
// pass is reproducible and a failure points at a real bias, not at bad luck.
#include "core/bond_strength.h"
#include "core/seeding.h"

#include <catch2/catch.hpp>
#include <gsl/gsl_cdf.h>
#include <gsl/gsl_randist.h>
#include <gsl/gsl_sf_gamma.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <functional>
#include <numbers>
#include <vector>

using namespace stalk;

namespace {

constexpr std::size_t kN = 100000;  // bonds per statistical sample
constexpr std::uint64_t kSeed = 20240611;

struct Moments {
    double mean = 0, sd = 0;
};

Moments moments(const std::vector<double>& v) {
    double m = 0;
    for (double x : v) m += x;
    m /= static_cast<double>(v.size());
    double ss = 0;
    for (double x : v) ss += (x - m) * (x - m);
    return {m, std::sqrt(ss / static_cast<double>(v.size() - 1))};
}

double correlation(const std::vector<double>& a, const std::vector<double>& b) {
    const Moments ma = moments(a), mb = moments(b);
    double s = 0;
    for (std::size_t i = 0; i < a.size(); ++i) s += (a[i] - ma.mean) * (b[i] - mb.mean);
    return s / (static_cast<double>(a.size() - 1) * ma.sd * mb.sd);
}

std::vector<double> component(const std::vector<BondStrength>& b, double BondStrength::*field) {
    std::vector<double> out;
    out.reserve(b.size());
    for (const auto& s : b) out.push_back(s.*field);
    return out;
}

StrengthSpec spec_with_cov(double cov, StrengthDistribution d = StrengthDistribution::Normal,
                           NonPositiveRule rule = NonPositiveRule::BrokenFromStart) {
    StrengthSpec s;
    s.cov_compressive = s.cov_tensile = s.cov_shear = cov;
    s.distribution = d;
    s.nonpositive = rule;
    return s;
}

}  // namespace

TEST_CASE("Normal BrokenFromStart: mean, sd and non-positive fraction", "[bond_strength]") {
    for (double zeta : {0.4, 1.0}) {
        CAPTURE(zeta);
        const StrengthSpec spec = spec_with_cov(zeta);
        StrengthDrawReport report;
        const auto bonds = draw_bond_strengths(spec, kSeed, kN, &report);
        REQUIRE(report.bonds == kN);
        const double p = gsl_cdf_ugaussian_P(-1.0 / zeta);  // P(zeta N + 1 <= 0)
        const double means[3] = {spec.mean_compressive, spec.mean_tensile, spec.mean_shear};
        double BondStrength::*fields[3] = {&BondStrength::compressive, &BondStrength::tensile, &BondStrength::shear};
        const std::size_t counted[3] = {report.nonpositive_compressive, report.nonpositive_tensile,
                                        report.nonpositive_shear};
        for (int c = 0; c < 3; ++c) {
            CAPTURE(c);
            const auto v = component(bonds, fields[c]);
            const Moments m = moments(v);
            const double sd = zeta * means[c];
            // SE of the mean sd/sqrt(n); SE of the sample sd of a normal sd/sqrt(2n).
            CHECK(std::fabs(m.mean - means[c]) < 4 * sd / std::sqrt(double(kN)));
            CHECK(std::fabs(m.sd - sd) < 4 * sd / std::sqrt(2.0 * kN));
            const auto nonpos = static_cast<std::size_t>(std::count_if(v.begin(), v.end(), [](double x) { return x <= 0; }));
            CHECK(nonpos == counted[c]);  // exact: the report counts the values kept
            // binomial SE of a fraction: sqrt(p(1-p)/n)
            CHECK(std::fabs(double(nonpos) / kN - p) < 4 * std::sqrt(p * (1 - p) / kN));
        }
        std::size_t any = 0;
        for (const auto& b : bonds) any += (b.compressive <= 0 || b.tensile <= 0 || b.shear <= 0) ? 1 : 0;
        CHECK(report.broken_from_start == any);  // exact count
        CHECK(report.resampled == 0);
        CHECK(report.clipped == 0);
    }
}

TEST_CASE("Resample gives the normal truncated at 0", "[bond_strength]") {
    for (double zeta : {0.4, 1.0}) {
        CAPTURE(zeta);
        StrengthDrawReport report;
        const StrengthSpec spec = spec_with_cov(zeta, StrengthDistribution::Normal, NonPositiveRule::Resample);
        const auto v = component(draw_bond_strengths(spec, kSeed, kN, &report), &BondStrength::tensile);
        CHECK(*std::min_element(v.begin(), v.end()) > 0.0);  // exact: every value > 0
        // X = S + sigma Z truncated below at 0: alpha = -1/zeta, lambda = phi(alpha)/(1-Phi(alpha)).
        const double S = spec.mean_tensile, sigma = zeta * S, alpha = -1.0 / zeta;
        const double lambda = gsl_ran_ugaussian_pdf(alpha) / gsl_cdf_ugaussian_Q(alpha);
        const double mean_t = S * (1 + zeta * gsl_ran_ugaussian_pdf(1 / zeta) / gsl_cdf_ugaussian_P(1 / zeta));
        REQUIRE(mean_t == Approx(S + sigma * lambda).epsilon(1e-12));  // self-check: the two textbook forms agree
        const double sd_t = sigma * std::sqrt(1 + alpha * lambda - lambda * lambda);
        const Moments mo = moments(v);
        CHECK(std::fabs(mo.mean - mean_t) < 4 * sd_t / std::sqrt(double(kN)));  // 4 SE of the mean
        // the sd of the truncated normal too: SE of a sample sd by the delta method, s sqrt((kurtosis - 1)
        // / (4 n)), with the sample's own kurtosis (the truncated law's is not 3)
        double m4 = 0;
        for (double x : v) m4 += std::pow(x - mo.mean, 4);
        const double kurtosis = m4 / static_cast<double>(kN) / std::pow(mo.sd, 4);
        const double se_sd = mo.sd * std::sqrt((kurtosis - 1) / (4.0 * static_cast<double>(kN)));
        INFO("sd " << mo.sd << " against " << sd_t << " (SE " << se_sd << ", kurtosis " << kurtosis << ")");
        CHECK(std::fabs(mo.sd - sd_t) < 4 * se_sd);
        CHECK(report.resampled ==
              report.nonpositive_compressive + report.nonpositive_tensile + report.nonpositive_shear);
        CHECK(report.broken_from_start == 0);
    }
}

TEST_CASE("Clip replaces non-positive draws by clip_fraction * mean", "[bond_strength]") {
    StrengthSpec spec = spec_with_cov(1.0, StrengthDistribution::Normal, NonPositiveRule::Clip);
    spec.clip_fraction = 0.01;
    StrengthDrawReport report;
    const auto v = component(draw_bond_strengths(spec, kSeed, kN, &report), &BondStrength::tensile);
    const double floor_value = 0.01 * spec.mean_tensile;  // same expression as the code: exact equality
    CHECK(*std::min_element(v.begin(), v.end()) == floor_value);
    const auto n_floor = static_cast<std::size_t>(std::count(v.begin(), v.end(), floor_value));
    CHECK(n_floor >= report.nonpositive_tensile);  // exact: every draw <= 0 ends at the floor
    // exact: clipped counts all three components raised to their floors (here the tensile ones)
    const auto comp = component(draw_bond_strengths(spec, kSeed, kN), &BondStrength::compressive);
    const auto shear = component(draw_bond_strengths(spec, kSeed, kN), &BondStrength::shear);
    CHECK(report.clipped == n_floor + std::count(comp.begin(), comp.end(), 0.01 * spec.mean_compressive) +
                                std::count(shear.begin(), shear.end(), 0.01 * spec.mean_shear));
    // P(S (N + 1) < 0.01 S) = Phi(-0.99) at zeta = 1; 4 binomial SE sqrt(p(1-p)/n)
    const double p = gsl_cdf_ugaussian_P(-0.99);
    CHECK(std::fabs(double(n_floor) / kN - p) < 4 * std::sqrt(p * (1 - p) / kN));
}

TEST_CASE("Weibull draws have the requested mean and CoV and are positive", "[bond_strength]") {
    for (double zeta : {0.4, 1.0}) {
        CAPTURE(zeta);
        const StrengthSpec spec = spec_with_cov(zeta, StrengthDistribution::Weibull);
        StrengthDrawReport report;
        const auto v = component(draw_bond_strengths(spec, kSeed, kN, &report), &BondStrength::shear);
        CHECK(*std::min_element(v.begin(), v.end()) > 0.0);  // exact
        CHECK(report.nonpositive_shear == 0);
        const double S = spec.mean_shear, sd = zeta * S;
        // Kurtosis from the raw moments lambda^r Gamma(1+r/k); SE(sample sd) = sd sqrt((kappa-1)/(4n))
        // (the normal value sd/sqrt(2n) is too small: kappa = 9 for k = 1).
        const double k = weibull_shape_for_cov(zeta), lam = S / gsl_sf_gamma(1 + 1 / k);
        double m[5];
        for (int r = 1; r <= 4; ++r) m[r] = std::pow(lam, r) * gsl_sf_gamma(1 + r / k);
        const double mu4 = m[4] - 4 * m[3] * m[1] + 6 * m[2] * m[1] * m[1] - 3 * std::pow(m[1], 4);
        const double kappa = mu4 / std::pow(sd, 4);
        const Moments mo = moments(v);
        CHECK(std::fabs(mo.mean - S) < 4 * sd / std::sqrt(double(kN)));  // 4 SE of the mean
        CHECK(std::fabs(mo.sd - sd) < 4 * sd * std::sqrt((kappa - 1) / (4.0 * kN)));  // 4 SE of the sd
    }
}

TEST_CASE("Weibull shape <-> CoV", "[bond_strength]") {
    for (double c : {0.1, 0.4, 1.0}) {
        CAPTURE(c);
        CHECK(std::fabs(weibull_cov_for_shape(weibull_shape_for_cov(c)) - c) < 1e-9);  // solver tol ~1e-13
    }
    // Closed forms: k = 1 is the exponential (CoV 1); k = 2 the Rayleigh (CoV sqrt(4/pi - 1)).
    CHECK(std::fabs(weibull_shape_for_cov(1.0) - 1.0) < 1e-9);
    CHECK(std::fabs(weibull_cov_for_shape(2.0) - std::sqrt(4 / std::numbers::pi - 1)) < 1e-12);
    // Large k (x = 1/k): CoV^2 = pi^2/6 x^2 - 2 zeta(3) x^3 + O(x^4), so at k = 1e6 the two terms
    // are exact to ~1e-12 relative; lngamma differences would lose ~4e-5 here (cancellation).
    const double x = 1e-6, zeta3 = 1.2020569031595942;
    const double cov_asym = std::sqrt(std::numbers::pi * std::numbers::pi / 6 * x * x - 2 * zeta3 * x * x * x);
    CHECK(std::fabs(weibull_cov_for_shape(1 / x) / cov_asym - 1) < 1e-9);
    CHECK_THROWS_AS(weibull_shape_for_cov(0.0), std::invalid_argument);
    CHECK_THROWS_AS(weibull_cov_for_shape(-1.0), std::invalid_argument);
}

TEST_CASE("zeta = 0 gives exactly the mean", "[bond_strength]") {
    for (auto d : {StrengthDistribution::Normal, StrengthDistribution::Weibull}) {
        const StrengthSpec spec = spec_with_cov(0.0, d);
        for (const auto& b : draw_bond_strengths(spec, kSeed, 1000)) {
            REQUIRE(b.compressive == spec.mean_compressive);  // exact: no random number is used
            REQUIRE(b.tensile == spec.mean_tensile);
            REQUIRE(b.shear == spec.mean_shear);
        }
    }
}

TEST_CASE("Draws depend only on (seed, bond index)", "[bond_strength]") {
    for (auto rule : {NonPositiveRule::BrokenFromStart, NonPositiveRule::Resample}) {
        for (auto d : {StrengthDistribution::Normal, StrengthDistribution::Weibull}) {
            const StrengthSpec spec = spec_with_cov(0.8, d, rule);
            const std::size_t n = 2000;
            const auto forward = draw_bond_strengths(spec, kSeed, n);
            BondStrengthSampler sampler(spec);
            std::size_t mismatches = 0;
            for (std::size_t i = n; i-- > 0;) {  // reverse order, alternating entry points
                const BondStrength b = (i % 2) ? draw_bond_strength(spec, kSeed, i) : sampler.draw(kSeed, i);
                mismatches += (std::bit_cast<std::uint64_t>(b.compressive) != std::bit_cast<std::uint64_t>(forward[i].compressive)) +
                              (std::bit_cast<std::uint64_t>(b.tensile) != std::bit_cast<std::uint64_t>(forward[i].tensile)) +
                              (std::bit_cast<std::uint64_t>(b.shear) != std::bit_cast<std::uint64_t>(forward[i].shear));
            }
            CHECK(mismatches == 0);  // bitwise identical
        }
    }
}

TEST_CASE("Different seeds and bonds give different values", "[bond_strength]") {
    const StrengthSpec spec = spec_with_cov(0.4);
    const auto a = draw_bond_strengths(spec, 1, 10000), b = draw_bond_strengths(spec, 2, 10000);
    std::size_t equal_seed = 0, equal_next = 0;
    for (std::size_t i = 0; i < a.size(); ++i) {
        equal_seed += (a[i].tensile == b[i].tensile);
        if (i + 1 < a.size()) equal_next += (a[i].tensile == a[i + 1].tensile);
    }
    // GSL's ziggurat output takes ~2^33 distinct values: a tie has probability ~1e-8 per pair,
    // ~1e-4 expected in 1e4 pairs, so any tie means shared streams.
    CHECK(equal_seed == 0);
    CHECK(equal_next == 0);
    // Seeding uses all 64 key bits: keys that differ only above bit 31 give different streams
    // (plain gsl_rng_set would keep only the low 32 bits of the seed for taus2).
    std::unique_ptr<gsl_rng, decltype(&gsl_rng_free)> r1(gsl_rng_alloc(gsl_rng_taus2), &gsl_rng_free),
        r2(gsl_rng_alloc(gsl_rng_taus2), &gsl_rng_free);
    seed_rng_from_key(r1.get(), 12345);
    seed_rng_from_key(r2.get(), 12345 + (std::uint64_t{1} << 32));
    CHECK(gsl_rng_get(r1.get()) != gsl_rng_get(r2.get()));
    CHECK(derive_seed(7, 1) != derive_seed(7, 2));
    CHECK(derive_seed(7, 1, 2) != derive_seed(7, 2, 1));
}

TEST_CASE("The three components and neighbouring bonds are uncorrelated", "[bond_strength]") {
    for (auto d : {StrengthDistribution::Normal, StrengthDistribution::Weibull}) {
        const auto bonds = draw_bond_strengths(spec_with_cov(0.4, d), kSeed, kN);
        const auto c = component(bonds, &BondStrength::compressive), t = component(bonds, &BondStrength::tensile),
                   s = component(bonds, &BondStrength::shear);
        const double tol = 4 / std::sqrt(double(kN));  // SE of r under independence ~ 1/sqrt(n)
        CHECK(std::fabs(correlation(c, t)) < tol);
        CHECK(std::fabs(correlation(c, s)) < tol);
        CHECK(std::fabs(correlation(t, s)) < tol);
        const std::vector<double> t0(t.begin(), t.end() - 1), t1(t.begin() + 1, t.end());
        CHECK(std::fabs(correlation(t0, t1)) < tol);  // lag-1 between bonds i and i+1
    }
}

TEST_CASE("Paper Figure 1: tensile mean 500 MPa, zeta 0..1 by 0.2", "[bond_strength]") {
    StrengthSpec spec;
    spec.mean_tensile = 500e6;
    for (int i = 0; i <= 5; ++i) {
        const double zeta = 0.2 * i;
        CAPTURE(zeta);
        spec.cov_tensile = zeta;
        const Moments m = moments(component(draw_bond_strengths(spec, kSeed, kN), &BondStrength::tensile));
        const double sd = zeta * 500e6;
        // 4 SE: sd/sqrt(2n) for the sd, sd/sqrt(n) for the mean; at zeta = 0 both are exact.
        CHECK(std::fabs(m.sd - sd) <= 4 * sd / std::sqrt(2.0 * kN));
        CHECK(std::fabs(m.mean - 500e6) <= 4 * sd / std::sqrt(double(kN)));
    }
}

TEST_CASE("validate and string conversions", "[bond_strength]") {
    REQUIRE_NOTHROW(validate(StrengthSpec{}));
    const double nan = std::nan("");
    const std::vector<std::pair<const char*, std::function<void(StrengthSpec&)>>> bad = {
        {"strength.mean_compressive", [](StrengthSpec& s) { s.mean_compressive = 0; }},
        {"strength.mean_tensile", [](StrengthSpec& s) { s.mean_tensile = -1e6; }},
        {"strength.mean_shear", [](StrengthSpec& s) { s.mean_shear = INFINITY; }},
        {"strength.mean_shear", [nan](StrengthSpec& s) { s.mean_shear = nan; }},
        {"strength.cov_compressive", [](StrengthSpec& s) { s.cov_compressive = 3.5; }},
        {"strength.cov_tensile must be >= 0 (got -0.1)", [](StrengthSpec& s) { s.cov_tensile = -0.1; }},
        {"strength.cov_shear", [nan](StrengthSpec& s) { s.cov_shear = nan; }},
        {"strength.clip_fraction", [](StrengthSpec& s) { s.clip_fraction = 0; }},
        {"strength.clip_fraction", [](StrengthSpec& s) { s.clip_fraction = 1.5; }},
        {"strength.distribution", [](StrengthSpec& s) { s.distribution = static_cast<StrengthDistribution>(7); }},
        {"strength.nonpositive", [](StrengthSpec& s) { s.nonpositive = static_cast<NonPositiveRule>(7); }},
    };
    for (const auto& [field, mutate] : bad) {
        CAPTURE(field);
        StrengthSpec s;
        mutate(s);
        CHECK_THROWS_WITH(validate(s), Catch::Contains(field));
        CHECK_THROWS_AS(draw_bond_strength(s, 1, 0), std::invalid_argument);
    }
    for (auto d : {StrengthDistribution::Normal, StrengthDistribution::Weibull})
        CHECK(strength_distribution_from_string(to_string(d)) == d);
    for (auto r : {NonPositiveRule::BrokenFromStart, NonPositiveRule::Resample, NonPositiveRule::Clip})
        CHECK(nonpositive_rule_from_string(to_string(r)) == r);
    CHECK_THROWS_WITH(strength_distribution_from_string("gauss"), Catch::Contains("gauss") && Catch::Contains("weibull"));
    CHECK_THROWS_WITH(nonpositive_rule_from_string("Clip"), Catch::Contains("Clip") && Catch::Contains("resample"));
}
