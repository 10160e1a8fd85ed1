// The statistics of the residual loop (calib/diagnose.h) on a synthetic model with known truth:
// an analytic "curve" of 40 points plus a scalar, three absorbable parameters, the seven library
// effects with analytic signatures, seed-to-seed scatter that is correlated along the curve, and
// measurement noise. Because everything is known, the tests check the method itself: calibrated
// null distribution of the score, the family-wise false-alarm rate, recovery of a hidden effect and
// of two effects, and that a signature the parameters can absorb is never blamed.
#include "calib/diagnose.h"

#include "core/seeding.h"

#include <catch2/catch.hpp>
#include <gsl/gsl_randist.h>
#include <gsl/gsl_rng.h>

#include <algorithm>
#include <cmath>
#include <map>

using namespace stalk;

namespace {

constexpr int kPoints = 40;
constexpr double kSeedSd = 0.8;  // amplitude of the seed-to-seed modes [force units]
constexpr double kCutSd = 1.5;   // seed sd of the scalar

double unit_normal(std::uint64_t key) {  // deterministic N(0,1) of a key (Box-Muller on two hashes)
    const double u1 = (static_cast<double>(derive_seed(key, 1) >> 11) + 0.5) / 9007199254740992.0;
    const double u2 = (static_cast<double>(derive_seed(key, 2) >> 11) + 0.5) / 9007199254740992.0;
    return std::sqrt(-2 * std::log(u1)) * std::cos(2 * M_PI * u2);
}

double xk(int k) { return (k + 1.0) / kPoints; }

/// Signature of effect `name` per screening step (force units) at row k (k = kPoints: the scalar).
double signature(const std::string& name, int k) {
    // softening's screening step is 2 (0.5 before session 6): its signatures are per 2 units, as 4 x 0.5
    if (k == kPoints) return name == "softening" ? 4.0 : (name == "tool_friction" ? -0.5 : 0.0);
    const double x = xk(k);
    if (name == "compliance") return -2.0 * x * x * x;
    if (name == "seating") return -1.5 * std::sin(3 * M_PI * x);
    if (name == "bond_damping") return 2.0 * std::exp(-8 * x);
    if (name == "softening") return x > 0.5 ? 16.0 * (x - 0.5) : 0.0;
    if (name == "pith") return 1.0 * x;  // = a change of the first parameter: fully absorbable
    if (name == "tool_friction") return 1.5 * std::cos(2 * M_PI * x);
    if (name == "gravity") return 0.05;
    return 0;
}

/// Model output at row k for parameters theta, effects, and specimen `seed`.
/// With nonlinear_seating, seating's contribution is u sig + kSeatQuad u^2 (compliance signature), u = gamma /
/// step: its first-order signature at gamma = 0 is the linear one, its curve at a large size is mostly the
/// compliance shape (a stand-in for the laboratory's seating toe, whose linearisation misleads; kSeatQuad
/// is large enough that the score alone ranks compliance first, which the test asserts).
bool nonlinear_seating = false;
constexpr double kSeatQuad = 16.0;
/// With saturating_compliance, compliance does what its signature says up to one screening step and nearly
/// nothing beyond (1 % of the slope): its score at gamma = 0 promises what its refit cannot deliver.
bool saturating_compliance = false;

double output(const std::vector<double>& theta, const std::vector<std::pair<std::string, double>>& effects,
              std::uint64_t seed, int k) {
    double y;
    if (k == kPoints) {
        y = std::exp(theta[2]) + kCutSd * unit_normal(derive_seed(seed, 99));
    } else {
        const double x = xk(k);
        y = std::exp(theta[0]) * x - 0.5 * std::exp(theta[1]) * x * x;
        // seed scatter: two smooth modes and a small rough part, correlated along the curve
        y += kSeedSd * (unit_normal(derive_seed(seed, 1)) * std::sin(M_PI * x) + unit_normal(derive_seed(seed, 2)) * x) +
             0.1 * unit_normal(derive_seed(seed, 10 + k));
    }
    for (const auto& [name, g] : effects) {
        double u = g / effect_info(name).step;
        if (saturating_compliance && name == "compliance") u = std::min(u, 1.0) + 0.01 * std::max(0.0, u - 1.0);
        y += u * signature(name, k);
        if (nonlinear_seating && name == "seating") y += kSeatQuad * u * u * signature("compliance", k);
    }
    return y;
}

DiagnosisModel synthetic_model() {
    DiagnosisModel m;
    m.theta_names = {"a", "b", "c"};
    m.theta_lower = {std::log(1.0), std::log(1.0), std::log(1.0)};
    m.theta_upper = {std::log(1e3), std::log(1e3), std::log(1e3)};
    m.run = [](const std::vector<ModelPoint>& pts, const std::vector<std::uint64_t>& seeds) {
        std::vector<Eigen::MatrixXd> out;
        for (const ModelPoint& p : pts) {
            Eigen::MatrixXd Y(kPoints + 1, static_cast<Eigen::Index>(seeds.size()));
            for (std::size_t s = 0; s < seeds.size(); ++s)
                for (int k = 0; k <= kPoints; ++k) Y(k, static_cast<Eigen::Index>(s)) = output(p.theta, p.effects, seeds[s], k);
            out.push_back(Y);
        }
        return out;
    };
    return m;
}

const std::vector<double> kTruth{std::log(100.0), std::log(60.0), std::log(20.0)};

/// Measured data: the mean of n_m specimens (seeds never used by the model) plus independent
/// measurement noise sd_e, with the per-point sd the data file would state.
OutputRows synthetic_data(const std::vector<std::pair<std::string, double>>& effects, std::uint64_t rep, int n_m = 5,
                          double sd_e = 0.3) {
    OutputRows rows;
    gsl_rng* rng = gsl_rng_alloc(gsl_rng_mt19937);
    gsl_rng_set(rng, static_cast<unsigned long>(derive_seed(rep, 0xDA7A)));
    for (int k = 0; k <= kPoints; ++k) {
        double sum = 0;
        for (int s = 0; s < n_m; ++s) sum += output(kTruth, effects, derive_seed(1000000 + rep, static_cast<std::uint64_t>(s)), k);
        const bool cut = k == kPoints;
        const double e = cut ? 0.0 : gsl_ran_gaussian(rng, sd_e);
        rows.test.push_back(cut ? "cutting" : "bending");
        rows.x.push_back(cut ? 0.0 : xk(k));
        rows.branch.push_back(0);
        rows.measured.push_back(sum / n_m + e);
        // pointwise specimen variance of the model's scatter, plus n_m sd_e^2 (the mean's error is then exact)
        const double x = xk(k);
        const double var_seed = cut ? kCutSd * kCutSd
                                    : kSeedSd * kSeedSd * (std::sin(M_PI * x) * std::sin(M_PI * x) + x * x) + 0.01;
        rows.measured_sd.push_back(std::sqrt(var_seed + (cut ? 0.0 : n_m * sd_e * sd_e)));
        rows.n_measured.push_back(n_m);
    }
    gsl_rng_free(rng);
    return rows;
}

DiagnoseOptions fast_options() {
    DiagnoseOptions o;
    o.seeds = {1, 2, 3, 4};
    o.noise_members = 16;
    o.mc_draws = 4000;
    return o;
}

const std::vector<double> kStart{std::log(90.0), std::log(66.0), std::log(18.0)};

/// Sets a model flag for its lifetime (off again however the test ends, a failed REQUIRE included).
struct FlagOn {
    bool& flag;
    explicit FlagOn(bool& f) : flag(f) { flag = true; }
    ~FlagOn() { flag = false; }
    FlagOn(const FlagOn&) = delete;
    FlagOn& operator=(const FlagOn&) = delete;
};

/// The nonlinear-seating case: seating hidden at 4 screening steps, with nonlinear_seating on for the
/// lifetime of the object (the model reads it while diagnose() runs; off again however the test ends).
struct NonlinearSeatingCase {
    const FlagOn flag{nonlinear_seating};  // first member: on before the data are made
    const DiagnosisModel model = synthetic_model();
    const double size = 4 * effect_info("seating").step;
    const OutputRows data = synthetic_data({{"seating", size}}, 5);
    DiagnoseOptions options() const {
        DiagnoseOptions o = fast_options();
        o.max_effects = 1;
        return o;
    }
};

}  // namespace

TEST_CASE("score statistic is standard normal under no effect (exact covariance)", "[diagnose]") {
    // Linear model y = J beta + e, e ~ N(0, Sigma) with Sigma correlated; beta fitted by GLS; the
    // projected score of any fixed signature must then be N(0, 1).
    const int n = 30, reps = 3000;
    Eigen::MatrixXd Sigma(n, n), J(n, 2), S(n, 2);
    for (int i = 0; i < n; ++i) {
        const double x = (i + 1.0) / n;
        J(i, 0) = x;
        J(i, 1) = x * x;
        S(i, 0) = std::sin(3 * M_PI * x);
        S(i, 1) = x * x * x;  // partly absorbable
        for (int j = 0; j < n; ++j) Sigma(i, j) = 0.5 * std::exp(-std::abs(i - j) / 5.0) + (i == j ? 0.2 : 0.0);
    }
    const Eigen::MatrixXd L = Sigma.llt().matrixL();
    const Eigen::MatrixXd Li = L.inverse();
    gsl_rng* rng = gsl_rng_alloc(gsl_rng_mt19937);
    gsl_rng_set(rng, 11);
    const std::vector<EffectInfo> eff{effect_info("tool_friction"), effect_info("tool_friction")};  // two-sided
    double sum[2] = {0, 0}, sum2[2] = {0, 0};
    int reject = 0;
    for (int r = 0; r < reps; ++r) {
        Eigen::VectorXd u(n);
        for (int i = 0; i < n; ++i) u(i) = gsl_ran_gaussian(rng, 1);
        const Eigen::VectorXd y = J * Eigen::Vector2d(3, -1) + L * u;
        const Eigen::VectorXd beta = (Li * J).colPivHouseholderQr().solve(Li * y);
        const std::vector<CandidateScore> c = score_candidates(Sigma, y - J * beta, J, S, eff, static_cast<std::uint64_t>(r), 200);
        for (const CandidateScore& s : c) {
            const int j = s.sensitivity[0] == S(0, 0) ? 0 : 1;
            sum[j] += s.z;
            sum2[j] += s.z * s.z;
            if (s.p < 0.05) ++reject;
        }
    }
    for (int j = 0; j < 2; ++j) {
        // mean of N(0,1) over 3000: sd 0.018; variance: sd sqrt(2/3000) = 0.026; 4 sd bounds
        CHECK(std::abs(sum[j] / reps) < 0.073);
        CHECK(sum2[j] / reps == Approx(1.0).margin(0.104));
    }
    // pointwise rejection at 5 %: 6000 tests, sd sqrt(.05 .95 / 6000) = 0.0028
    CHECK(reject / 6000.0 == Approx(0.05).margin(0.012));
    gsl_rng_free(rng);
}

TEST_CASE("a signature the fitted parameters can absorb is never blamed", "[diagnose]") {
    // pith's signature here is x per step, exactly the direction of the first parameter a (y = a x - ...):
    // hidden at 10 steps it adds 10 x to the data, which a = 100 -> 110 reproduces exactly.
    const DiagnosisModel model = synthetic_model();
    const double steps = 10;
    const OutputRows data = synthetic_data({{"pith", steps * effect_info("pith").step}}, 3);
    DiagnoseOptions o = fast_options();
    o.candidates = {"pith", "softening"};
    o.max_effects = 1;
    const Diagnosis d = diagnose(model, data, kStart, o);
    REQUIRE(d.rounds.size() == 1);
    const auto pith = std::find_if(d.rounds[0].candidates.begin(), d.rounds[0].candidates.end(),
                                   [](const CandidateScore& c) { return c.effect == "pith"; });
    REQUIRE(pith != d.rounds[0].candidates.end());
    CHECK(pith->unabsorbed < 1e-6);  // the signature x is exactly the first parameter's direction
    CHECK(pith->p == 1.0);
    CHECK(std::find(d.found.begin(), d.found.end(), "pith") == d.found.end());
    // the fitted parameter took it: a = 110 within 4 of its standard errors here (the measured means
    // of 5 specimens scatter by about kSeedSd / sqrt(5) = 0.36 along x, i.e. about 0.6 in a)
    INFO("fitted a " << std::exp(d.initial.theta[0]) << " (110 with the hidden pith absorbed, 100 without)");
    CHECK(std::abs(std::exp(d.initial.theta[0]) - (100 + steps)) < 2.5);
}

TEST_CASE("candidates the data cannot tell apart are reported as look-alikes", "[diagnose]") {
    // Identity noise, one fitted direction x; signatures A = sin(3 pi x) (compliance), B = A + 0.1 cos(5 pi x)
    // (pith: nearly A), C = -A + 0.1 cos(7 pi x) (tool friction: nearly -A), D = cos(2 pi x) (seating:
    // unlike A). Reference: the correlation of the projected signatures (I - P_x) s, computed here
    // directly; the reported one is the same number to round-off. Residual +-2 A: compliance's score has
    // that sign; pith (one-sided) is an alternative only when it would take a positive size.
    const int n = 40;
    Eigen::MatrixXd J(n, 1), S(n, 4);
    Eigen::VectorXd a(n);
    for (int i = 0; i < n; ++i) {
        const double x = (i + 0.5) / n;
        J(i, 0) = x;
        S(i, 0) = std::sin(3 * M_PI * x);
        S(i, 1) = S(i, 0) + 0.1 * std::cos(5 * M_PI * x);
        S(i, 2) = -S(i, 0) + 0.1 * std::cos(7 * M_PI * x);
        S(i, 3) = std::cos(2 * M_PI * x);
        a(i) = 2 * S(i, 0) + 0.05 * std::sin(17.0 * i);  // deterministic small "noise"
    }
    const Eigen::MatrixXd P = Eigen::MatrixXd::Identity(n, n) - J * (J.transpose() * J).inverse() * J.transpose();
    auto corr = [&](int i, int j) {
        const Eigen::VectorXd u = P * S.col(i), v = P * S.col(j);
        return u.dot(v) / (u.norm() * v.norm());
    };
    const std::vector<EffectInfo> eff{effect_info("compliance"), effect_info("pith"), effect_info("tool_friction"),
                                      effect_info("seating")};
    REQUIRE(corr(0, 1) > 0.9);  // the construction: B is A plus a 10 % disturbance, C is -A plus one
    REQUIRE(corr(0, 2) < -0.9);
    REQUIRE(std::abs(corr(0, 3)) < 0.9);
    for (const double sign : {1.0, -1.0}) {
        INFO("residual " << sign << " x 2 A");
        const std::vector<CandidateScore> c = score_candidates(Eigen::MatrixXd::Identity(n, n), sign * a, J, S, eff, 1, 200);
        REQUIRE(c.size() == 4);
        auto reported = [&](const std::string& e, const std::string& o) {
            for (const CandidateScore& s : c)
                if (s.effect == e)
                    for (const auto& [name, v] : s.correlation)
                        if (name == o) return v;
            return std::nan("");
        };
        CHECK(reported("compliance", "pith") == Approx(corr(0, 1)).epsilon(1e-12));
        CHECK(reported("pith", "compliance") == Approx(corr(0, 1)).epsilon(1e-12));
        CHECK(reported("compliance", "tool_friction") == Approx(corr(0, 2)).epsilon(1e-12));
        CHECK(reported("compliance", "seating") == Approx(corr(0, 3)).margin(1e-12));
        std::vector<std::string> names;
        for (const auto& la : look_alikes(c, "compliance")) names.push_back(la.first);
        if (sign > 0) {
            // pith would take gamma > 0 (physical); tool friction a negative size (allowed: two-sided)
            REQUIRE(names.size() == 2);
            CHECK(std::find(names.begin(), names.end(), "pith") != names.end());
            CHECK(std::find(names.begin(), names.end(), "tool_friction") != names.end());
        } else {
            // pith would need gamma < 0: no alternative; tool friction still is
            REQUIRE(names.size() == 1);
            CHECK(names[0] == "tool_friction");
        }
        CHECK(look_alikes(c, "seating").empty());
    }
}

TEST_CASE("profiled effects that change the data alike are reported as look-alikes", "[diagnose]") {
    // The rule of look_alikes() on the profile (the diagnosis fills profile_change and profile_correlation):
    // listed when the profile correlation reaches kLookAlikeCorrelation and the other effect's own
    // profile removes at least kLookAlikeGainShare of the chosen one's gain; listed once when its
    // signature correlation qualifies too.
    auto cand = [](const std::string& e, bool profiled, double gain) {
        CandidateScore c;
        c.effect = e;
        c.z = 5;
        c.profiled = profiled;
        c.profile_gain = gain;
        return c;
    };
    std::vector<CandidateScore> c{cand("softening", true, 52), cand("bond_damping", true, 61), cand("seating", true, -3),
                                  cand("compliance", true, 40), cand("gravity", false, 0)};
    c[3].profile_gain = 20;  // compliance removes 20 of the 52: less than half, however alike (0.95)
    c[0].profile_correlation = {{"bond_damping", 0.93}, {"seating", 0.97}, {"compliance", 0.95}};
    c[0].correlation = {{"bond_damping", 0.43}, {"seating", 0.2}, {"compliance", 0.1}, {"gravity", 0.95}};
    std::vector<std::pair<std::string, double>> la = look_alikes(c, "softening");
    REQUIRE(la.size() == 2);
    CHECK(la[0].first == "gravity");  // by its signature (0.95), most correlated first
    CHECK(la[1].first == "bond_damping");
    CHECK(la[1].second == 0.93);
    // seating's profile removes nothing (gain -3): however alike its change, no alternative
    c[0].correlation[0].second = 0.91;  // bond damping qualifies by its signature as well: listed once
    la = look_alikes(c, "softening");
    CHECK(std::count_if(la.begin(), la.end(), [](const auto& p) { return p.first == "bond_damping"; }) == 1);
    CHECK(look_alike_note("softening", la).find("bond_damping (correlation 0.93)") != std::string::npos);
}

TEST_CASE("a hidden effect is ranked first, its size recovered, the error at least halved", "[diagnose]") {
    const DiagnosisModel model = synthetic_model();
    for (const auto& [name, size] : std::vector<std::pair<std::string, double>>{
             {"softening", 6.0}, {"compliance", 3e-5}, {"seating", 2e-3}, {"tool_friction", -0.25}}) {
        INFO("hidden effect " << name << " = " << size);
        const OutputRows data = synthetic_data({{name, size}}, 5);
        const Diagnosis d = diagnose(model, data, kStart, fast_options());
        REQUIRE(!d.rounds.empty());
        CHECK(d.rounds[0].candidates.front().effect == name);
        REQUIRE(!d.found.empty());
        CHECK(d.found.front() == name);
        REQUIRE(d.final.effects.size() >= 1);
        const double g = d.final.gamma[0], se = d.final.gamma_se[0];
        INFO("fitted " << g << " +- " << se);
        CHECK(se > 0);
        // the stated uncertainty must be informative, or the size check below says nothing: the hidden
        // sizes are several screening steps and their scores t > 10, so se ~ size / t (measured 0.6-7.6 %)
        CHECK(se < 0.1 * std::abs(size));
        CHECK(std::abs(g - size) < 4 * se + 0.05 * std::abs(size));
        CHECK(d.final.errors[0].error <= 0.5 * d.initial.errors[0].error);
        // the refit moved from its start (the profile's size with the base strengths): the strengths and the
        // size are fitted jointly, so it cannot already be at the optimum; the state records that it did
        CHECK(d.rounds[0].after.refit_iterations >= 1);
        CHECK(d.rounds[0].after.refit_step > 1e-3);
        CHECK(!d.rounds[0].after.refit_stayed());
        CHECK(d.calibrated.refit_iterations == -1);  // not a refit
    }
}

TEST_CASE("an effect the model fits as a parameter is not screened", "[diagnose]") {
    // lab_model with /calibration/fit_softening lists softening as fitted: the fitted value would
    // overwrite the effect's, so it must not be a candidate (here the analytic model says so)
    DiagnosisModel model = synthetic_model();
    model.fitted_effects = {"softening"};
    const OutputRows data = synthetic_data({{"compliance", 3e-5}}, 5);
    std::vector<std::string> said;
    const Diagnosis d = diagnose(model, data, kStart, fast_options(), [&](const std::string& s) { said.push_back(s); });
    REQUIRE(!d.rounds.empty());
    for (const DiagnosisRound& r : d.rounds)
        for (const CandidateScore& c : r.candidates) CHECK(c.effect != "softening");
    CHECK(d.rounds[0].candidates.size() == fast_options().candidates.size() - 1);
    CHECK(d.not_screened == std::vector<std::string>{"softening"});
    CHECK(to_json(d).at("not_screened_fitted") == nlohmann::json::array({"softening"}));
    CHECK(std::any_of(said.begin(), said.end(), [](const std::string& s) {
        return s.find("softening is a fitted parameter") != std::string::npos;
    }));
    REQUIRE(!d.found.empty());
    CHECK(d.found.front() == "compliance");  // the rest of the loop is unchanged
}

TEST_CASE("a refit that starts at the optimum says it stayed there", "[diagnose]") {
    // measured = the model's own seed mean at kStart with the common seeds: the polish (a refit of the
    // strengths on chi2) starts with a zero residual, up to the summation's round-off, so its gradient is
    // zero and no step can lower chi2
    const DiagnosisModel model = synthetic_model();
    DiagnoseOptions o = fast_options();
    o.candidates = {"compliance"};
    OutputRows rows = synthetic_data({}, 7);
    const Eigen::MatrixXd Y = model.run({ModelPoint{kStart, {}}}, o.seeds).front();
    for (Eigen::Index k = 0; k < Y.rows(); ++k) rows.measured[static_cast<std::size_t>(k)] = Y.row(k).mean();
    const Diagnosis d = diagnose(model, rows, kStart, o);
    INFO("polish: " << d.polished.refit_iterations << " iterations, " << d.polished.refit_status << ", step " << d.polished.refit_step);
    CHECK(d.polished.refit_iterations >= 0);
    CHECK(d.polished.refit_step < FitState::kRefitStayed);
    CHECK(d.polished.refit_stayed());
    CHECK(d.polished.refit_status == "no step lowered chi2");  // GSL: no progress in the first iteration
    CHECK(d.polished.chi2 < 1e-12);
    CHECK(d.found.empty());
}

TEST_CASE("a large effect whose linearisation looks like another is ranked first by its profile", "[diagnose]") {
    // Seating hidden at 4 screening steps with a curve that is mostly the compliance shape (16 x kSeatQuad =
    // 256 compliance steps) plus its own first-order signature (4 steps): at gamma = 0 the score ranks
    // compliance first (t 292 against 275; with kSeatQuad 1 or 3 seating is first anyway). The profile runs
    // the significant effects themselves at 0.5, 1 and 2 times their one-step estimates and ranks them by
    // the chi2 each removes (seating 24 500, compliance 8 400), so seating comes first, and the refit
    // recovers its size.
    const NonlinearSeatingCase nl;
    const DiagnosisModel& model = nl.model;
    const double size = nl.size;
    const OutputRows& data = nl.data;
    DiagnoseOptions o = nl.options();
    o.profile_points = 0;  // the premise: by the score alone the wrong effect comes first
    const Diagnosis by_score = diagnose(model, data, kStart, o);
    REQUIRE(!by_score.rounds.empty());
    INFO("by the score: first " << by_score.rounds[0].candidates[0].effect << " t " << by_score.rounds[0].candidates[0].t
                                << ", second " << by_score.rounds[0].candidates[1].effect << " t " << by_score.rounds[0].candidates[1].t);
    CHECK(by_score.rounds[0].candidates.front().effect == "compliance");
    CHECK(!by_score.rounds[0].candidates.front().profiled);
    o.profile_points = 3;
    const Diagnosis d = diagnose(model, data, kStart, o);
    REQUIRE(!d.rounds.empty());
    const std::vector<CandidateScore>& c = d.rounds[0].candidates;
    INFO("first " << c[0].effect << " (gain " << c[0].profile_gain << "), second " << c[1].effect << " (gain "
                  << c[1].profile_gain << ")");
    CHECK(c[0].effect == "seating");
    CHECK(c[0].profiled);
    CHECK(c[0].profile_gain > c[1].profile_gain);
    CHECK(c[0].rank == 1);
    // The profiled changes against each other. Seating's curve at its size is 256 compliance steps of the
    // compliance shape (16 x kSeatQuad) plus 4 steps of its own: their profiled changes correlate above the
    // look-alike threshold (0.977 when written), their first-order signatures below it (0.792). Compliance
    // cannot reach that size inside its bound (1e-4 m/N = 50 steps of 2e-6): at 50 of the 256 steps it
    // removes 1 - (1 - 50/256)^2 = 0.353 of what the full compliance part would (written: 8 400 against
    // seating's 24 500, 0.343; seating's own part and the projection account for the rest), less than
    // kLookAlikeGainShare, so it is no look-alike: inside its bound it explains a third.
    auto corr_of = [](const CandidateScore& s, const std::string& o, bool profile) {
        for (const auto& [name, v] : profile ? s.profile_correlation : s.correlation)
            if (name == o) return v;
        return std::nan("");
    };
    const CandidateScore& comp = c[1];
    REQUIRE(comp.effect == "compliance");
    const double r_seat = corr_of(c[0], "compliance", true);
    INFO("profile correlation " << r_seat << ", signature correlation " << corr_of(c[0], "compliance", false)
                                << ", gain ratio " << comp.profile_gain / c[0].profile_gain);
    CHECK(comp.profile_gamma == Approx(effect_info("compliance").upper));  // the profile ran up to the bound
    CHECK(comp.profile_gain / c[0].profile_gain == Approx(1 - std::pow(1 - 50.0 / 256.0, 2)).margin(0.05));
    CHECK(r_seat >= kLookAlikeCorrelation);
    CHECK(std::abs(corr_of(c[0], "compliance", false)) < kLookAlikeCorrelation);
    CHECK(comp.profile_gain < kLookAlikeGainShare * c[0].profile_gain);
    CHECK(d.rounds[0].chosen_look_alikes.empty());
    REQUIRE(d.found.size() == 1);
    CHECK(d.found[0] == "seating");
    // the refit starts at the profile's best size and is nonlinear: the size within 4 se (+5 %)
    INFO("seating " << d.final.gamma[0] << " +- " << d.final.gamma_se[0]);
    CHECK(d.final.gamma_se[0] < 0.1 * size);  // informative (as in the single-effect cases)
    CHECK(std::abs(d.final.gamma[0] - size) < 4 * d.final.gamma_se[0] + 0.05 * size);
    CHECK(d.final.errors[0].error <= 0.5 * d.initial.errors[0].error);
}

TEST_CASE("a near look-alike the profile waves leave out is profiled when its signature is nearly the leader's",
          "[diagnose]") {
    // The case above with one candidate per wave (profile_candidates 1): compliance leads by the score, its
    // own wave removes something, so the waves stop and the hidden seating is never profiled: the wrong
    // effect is chosen. The neighbour wave profiles every significant candidate whose first-order signature
    // correlates with the leader's at |r| >= profile_neighbour_correlation: seating's correlates 0.792
    // (above), so at 0.75 it is profiled, outbids compliance by its gain and is found; at 1 it is not.
    const NonlinearSeatingCase nl;
    DiagnoseOptions o = nl.options();
    o.profile_candidates = 1;
    auto find = [](const std::vector<CandidateScore>& c, const std::string& name) {
        return *std::find_if(c.begin(), c.end(), [&](const CandidateScore& s) { return s.effect == name; });
    };
    o.profile_neighbour_correlation = 1.0;
    const Diagnosis off = diagnose(nl.model, nl.data, kStart, o);
    o.profile_neighbour_correlation = 0.75;
    const Diagnosis on = diagnose(nl.model, nl.data, kStart, o);
    REQUIRE(!off.rounds.empty());
    REQUIRE(!on.rounds.empty());
    const CandidateScore seat_off = find(off.rounds[0].candidates, "seating");
    double r = 0;
    for (const auto& [name, v] : find(off.rounds[0].candidates, "compliance").correlation)
        if (name == "seating") r = v;
    INFO("signature correlation compliance-seating " << r << "; chosen without the wave " << off.rounds[0].chosen
                                                     << ", with it " << on.rounds[0].chosen);
    REQUIRE(std::abs(r) >= 0.75);  // the premise: seating is a neighbour at 0.75, not at 1
    REQUIRE(std::abs(r) < 1.0);
    REQUIRE(seat_off.p_adjusted < o.alpha);  // significant, so the wave may take it
    CHECK(!seat_off.profiled);
    CHECK(off.rounds[0].chosen == "compliance");
    const CandidateScore seat_on = find(on.rounds[0].candidates, "seating");
    CHECK(seat_on.profiled);
    CHECK(on.rounds[0].chosen == "seating");
    CHECK(seat_on.profile_gain > find(on.rounds[0].candidates, "compliance").profile_gain);
    REQUIRE(on.found.size() == 1);
    CHECK(on.found[0] == "seating");
}

TEST_CASE("a refused choice does not end the round: the next significant candidate is tried", "[diagnose]") {
    // The nonlinear-seating case ranked by the score alone (profile_points 0): compliance comes first (see
    // above), but here it saturates beyond one screening step, so its refit removes almost nothing of the
    // seating curve: refused (BIC). Without fallbacks the diagnosis ends there with nothing found; with one,
    // the round's next significant candidate, the hidden seating, is refitted and confirmed.
    const NonlinearSeatingCase nl;
    const FlagOn saturating{saturating_compliance};
    DiagnoseOptions o = nl.options();
    o.profile_points = 0;
    o.fallback_candidates = 0;
    const Diagnosis none = diagnose(nl.model, nl.data, kStart, o);
    REQUIRE(none.rounds.size() == 1);
    CHECK(none.rounds[0].chosen == "compliance");
    INFO("compliance refit: dBIC " << none.rounds[0].delta_bic << ", error improved " << none.rounds[0].error_improved);
    CHECK_FALSE(none.rounds[0].delta_bic < 0);  // refused by BIC: the saturated effect explains next to nothing
    CHECK_FALSE(none.rounds[0].confirmed);
    CHECK(none.found.empty());
    o.fallback_candidates = 1;
    const Diagnosis d = diagnose(nl.model, nl.data, kStart, o);
    REQUIRE(d.rounds.size() == 2);
    CHECK(d.rounds[0].chosen == "compliance");
    CHECK_FALSE(d.rounds[0].confirmed);
    CHECK(d.rounds[1].round == 1);
    CHECK(d.rounds[1].attempt == 2);
    CHECK(d.rounds[1].chosen == "seating");
    CHECK(d.rounds[1].candidates.size() == d.rounds[0].candidates.size());  // the same screening
    REQUIRE(d.found.size() == 1);
    CHECK(d.found[0] == "seating");
    INFO("seating " << d.final.gamma[0] << " +- " << d.final.gamma_se[0] << " (truth " << nl.size << ")");
    CHECK(d.final.gamma_se[0] < 0.1 * nl.size);  // as in the cases above
    CHECK(std::abs(d.final.gamma[0] - nl.size) < 4 * d.final.gamma_se[0] + 0.05 * nl.size);
    CHECK(d.final.errors[0].error <= 0.5 * d.initial.errors[0].error);
}

TEST_CASE("two hidden effects are both found", "[diagnose]") {
    const DiagnosisModel model = synthetic_model();
    const OutputRows data = synthetic_data({{"softening", 6.0}, {"seating", 2e-3}}, 8);
    const Diagnosis d = diagnose(model, data, kStart, fast_options());
    REQUIRE(d.found.size() == 2);
    CHECK(((d.found[0] == "softening" && d.found[1] == "seating") || (d.found[0] == "seating" && d.found[1] == "softening")));
    CHECK(d.final.errors[0].error <= 0.5 * d.initial.errors[0].error);
}

TEST_CASE("null data: the false-alarm rate of the whole loop is near alpha", "[diagnose]") {
    const DiagnosisModel model = synthetic_model();
    DiagnoseOptions o = fast_options();
    o.max_effects = 1;
    o.mc_draws = 1000;
    const int reps = 1000;
    int alarms = 0;
    for (int r = 0; r < reps; ++r) {
        o.noise_base_seed = 7000 + static_cast<std::uint64_t>(r);
        const Diagnosis d = diagnose(model, synthetic_data({}, 100 + static_cast<std::uint64_t>(r)), kStart, o);
        if (!d.rounds.empty() && !d.rounds[0].chosen.empty()) ++alarms;
    }
    const double rate = static_cast<double>(alarms) / reps;
    INFO("false alarms " << alarms << " of " << reps);
    // binomial sd at alpha = 0.05 over 1000 replicates: 0.0069; 3 sd either side (measured: 0.039)
    CHECK(rate <= 0.05 + 0.021);
    CHECK(rate >= 0.05 - 0.021);
}

TEST_CASE("an effect hidden at its detection limit is detected about half the time", "[diagnose]") {
    // Linear model y = J beta + gamma S_0 + e, e ~ N(0, I), three candidates. The detection limit of
    // candidate 0 is read from a null draw; hidden at that size, the family-wise test (p_adjusted <
    // alpha) must reject in about half of the draws: the expected score sits on the critical value.
    // Independent of the limit's formula: the rejection rate is counted. Estimated dispersion (dof
    // 95) and a t against a normal z move the exact rate a little below 1/2 (the score's mean is
    // on the critical value, its spread slightly above 1): 400 draws, binomial sd 0.025; bounds 0.38..0.60.
    const int n = 100, reps = 400;
    Eigen::MatrixXd J(n, 2), S(n, 3);
    for (int i = 0; i < n; ++i) {
        const double x = (i + 0.5) / n;
        J(i, 0) = 1;
        J(i, 1) = x;
        S(i, 0) = std::sin(2 * M_PI * x);   // compliance
        S(i, 1) = x * x;                    // seating (partly absorbed by J)
        S(i, 2) = std::cos(5 * M_PI * x);   // tool_friction, two-sided
    }
    const std::vector<EffectInfo> eff{effect_info("compliance"), effect_info("seating"), effect_info("tool_friction")};
    const Eigen::MatrixXd I = Eigen::MatrixXd::Identity(n, n);
    gsl_rng* rng = gsl_rng_alloc(gsl_rng_mt19937);
    gsl_rng_set(rng, 21);
    auto draw = [&](double gamma, std::uint64_t seed) {
        Eigen::VectorXd y = J * Eigen::Vector2d(1.0, 0.5) + gamma * S.col(0);
        for (int i = 0; i < n; ++i) y(i) += gsl_ran_gaussian(rng, 1);
        const Eigen::VectorXd beta = J.colPivHouseholderQr().solve(y);
        return score_candidates(I, y - J * beta, J, S, eff, seed, 2000, 0.05);
    };
    // the limit scales with the noise level estimated in each draw (sd sqrt(2/95) = 15 % in the
    // dispersion): its mean over 50 null draws (sd of the mean 1 %)
    double limit = 0;
    for (int r = 0; r < 50; ++r)
        for (const CandidateScore& c : draw(0.0, 1 + r))
            if (c.effect == "compliance") limit += c.detection_limit / 50;
    REQUIRE(std::isfinite(limit));
    REQUIRE(limit > 0);
    // the limit in closed form for this design: |w~| = |S_0 - P_J S_0| (Sigma = I), t_crit between the
    // one-sided Bonferroni-free quantile (1.66) and the Bonferroni one for 3 tests (2.15) at dof 95
    const Eigen::VectorXd w = S.col(0) - J * J.colPivHouseholderQr().solve(S.col(0));
    CHECK(limit * w.norm() > 1.5);
    CHECK(limit * w.norm() < 2.6);
    int found = 0;
    for (int r = 0; r < reps; ++r) {
        for (const CandidateScore& c : draw(limit, 100 + r))
            if (c.effect == "compliance" && c.p_adjusted < 0.05) ++found;
    }
    const double rate = static_cast<double>(found) / reps;
    CHECK(rate > 0.38);
    CHECK(rate < 0.60);
    // an absorbed signature has no limit, and none is inside bounds
    Eigen::MatrixXd S2 = S;
    S2.col(1) = J.col(1);
    for (const CandidateScore& c : score_candidates(I, Eigen::VectorXd::Ones(n), J, S2, eff, 1, 500))
        if (c.effect == "seating") {
            CHECK(!std::isfinite(c.detection_limit));
            CHECK(!detectable_in_bounds(c));
        }
    gsl_rng_free(rng);
}

TEST_CASE("the resolution of a finite-difference sensitivity: about 1 for reshuffled seeds, 1 + signal/noise otherwise",
          "[diagnose]") {
    // 3 common seeds, 2000 rows, identity metric. The perturbed run differs from the base by independent
    // noise of sd tau per row and seed (what a breakage sequence changed by the perturbation does), plus
    // optionally a systematic shift mu. E|mean D - mu|^2 = n tau^2 / 3, and the scatter estimate is unbiased
    // for it, so the ratio is 1 + |mu|^2 / (n tau^2 / 3). Its spread without a shift: the numerator's chi2 on
    // n dof and the denominator's on 2n, relative sd sqrt(2/n + 1/n) = 3.9 % at n = 2000; the margin 0.2 is 5 sd.
    const int n = 2000, ns = 3;
    const double tau = 0.7;
    auto identity = [](const Eigen::VectorXd& v) { return v; };
    Eigen::MatrixXd y0(n, ns), noise(n, ns);
    for (int r = 0; r < n; ++r)
        for (int s = 0; s < ns; ++s) {
            y0(r, s) = 10.0 + 3.0 * unit_normal(derive_seed(71, static_cast<std::uint64_t>(r * ns + s)));
            noise(r, s) = tau * unit_normal(derive_seed(72, static_cast<std::uint64_t>(r * ns + s)));
        }
    const double reshuffled = sensitivity_resolution(y0, y0 + noise, identity);
    CHECK(reshuffled == Approx(1.0).margin(0.2));
    CHECK(reshuffled < CandidateScore::kResolvedSensitivity);
    // a shift with |mu|^2 = 3 x the noise of the mean (mu^2 = tau^2 per row): expected ratio 4; relative sd
    // of the numerator sqrt((2/9 + 4/3) / n) / (4/3) = 2.1 %, of the denominator 2.2 %: about 0.12 on the
    // ratio, the margin 0.8 is over 6 sd
    Eigen::MatrixXd shift(n, ns);
    const double mu = std::sqrt(3.0 * tau * tau / ns);
    for (int r = 0; r < n; ++r) shift.row(r).setConstant(r % 2 ? mu : -mu);
    const double resolved = sensitivity_resolution(y0, y0 + noise + shift, identity);
    CHECK(resolved == Approx(4.0).margin(0.8));
    // every seed moved alike: no scatter but round-off, resolved beyond any threshold (exactly INFINITY for
    // an exactly zero scatter); one seed: undefined
    CHECK(sensitivity_resolution(y0, y0 + shift, identity) > 1e12);
    CHECK(std::isinf(sensitivity_resolution(Eigen::MatrixXd::Zero(n, ns), Eigen::MatrixXd::Constant(n, ns, 0.5), identity)));
    CHECK(std::isnan(sensitivity_resolution(y0.leftCols(1), (y0 + shift).leftCols(1), identity)));
    // the metric matters only through its weights: scaling every row by 5 leaves the ratio unchanged
    auto scaled = [](const Eigen::VectorXd& v) { return Eigen::VectorXd(5.0 * v); };
    CHECK(sensitivity_resolution(y0, y0 + noise + shift, scaled) == Approx(resolved).epsilon(1e-12));
}
