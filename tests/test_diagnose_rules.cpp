// The confirmation rules of the residual loop (calib/diagnose.h), on hand-made fit states with known
// numbers: the polish tolerance, BIC with the per-test error rule and its minimum gain, the size rule,
// the refitted point without the effect as the reference, and the held-out seeds.
#include "calib/diagnose.h"

#include <catch2/catch.hpp>

#include <cmath>
#include <string>
#include <utility>
#include <vector>

using namespace stalk;

TEST_CASE("a polish that raises the geometric error more than the tolerance is refused", "[diagnose]") {
    auto state = [](double e_bend, double e_comp, double e_cut, double se_cut = 0) {
        FitState s;
        s.errors = {TestError{"bending", e_bend}, TestError{"compression", e_comp}, TestError{"cutting", e_cut, se_cut}};
        return s;
    };
    // The session-7 cases, numbers as measured. Compliance + seating hidden: (0.41 0.58 0.54)^(1/3) = 0.5045
    // against (0.52 0.59 9.10)^(1/3) = 1.4081, a factor 2.791: refused at 1.5.
    const FitState cal = state(0.41, 0.58, 0.54), bad = state(0.52, 0.59, 9.10);
    CHECK(bad.geometric_error() / cal.geometric_error() == Approx(2.791).epsilon(1e-3));
    CHECK_FALSE(keep_polish(cal, bad, 1.5));
    CHECK(keep_polish(cal, bad, 3.0));
    // Compliance + pith core: (0.205 0.585 0.597)^(1/3) = 0.4152 against (0.200 0.569 1.039)^(1/3) = 0.4909,
    // a factor 1.18 through a cutting z inside the measured sd: kept at 1.5, refused by "must not rise".
    const FitState cal2 = state(0.205, 0.585, 0.597), pol2 = state(0.200, 0.569, 1.039);
    CHECK(keep_polish(cal2, pol2, 1.5));
    CHECK_FALSE(keep_polish(cal2, pol2, 1.0));
    // Errors count at no less than their standard error: a cutting z of 0.01 with se 0.5 counts as 0.5,
    // so a polish moving it to 0.4 is no rise at all.
    CHECK(keep_polish(state(0.3, 0.3, 0.01, 0.5), state(0.3, 0.3, 0.4, 0.5), 1.0));
    // An improvement is always kept.
    CHECK(keep_polish(bad, cal, 1.0));
}

TEST_CASE("an effect is confirmed only when the error falls by more than its standard error", "[diagnose]") {
    // compliance acts on bending and compression; both errors known to 5 % (jackknife se over the seeds)
    auto state = [](double bic, double e_bend, double e_comp) {
        FitState s;
        s.bic = bic;
        s.errors = {TestError{"bending", e_bend, 0.05 * e_bend}, TestError{"compression", e_comp, 0.05 * e_comp},
                    TestError{"cutting", 2.0, 0.5}};
        return s;
    };
    DiagnosisRound r;
    r.chosen = "compliance";
    r.before = state(100.0, 0.30, 0.40);
    const std::string on = effect_info("compliance").acts_on;
    // ln G = (ln e_b + ln e_c) / 2: se = sqrt(0.05^2 + 0.05^2) / 2 (the cutting row is not among them)
    CHECK(r.before.log_error_se(on) == Approx(0.05 * std::sqrt(2.0) / 2).epsilon(1e-12));
    // all three tests: sqrt(0.05^2 + 0.05^2 + 0.25^2) / 3
    CHECK(r.before.log_error_se() == Approx(std::sqrt(0.0025 + 0.0025 + 0.0625) / 3).epsilon(1e-12));
    // an error below its se counts at the se in geometric_error: ln se at both ends, no noise of its own
    FitState tiny;
    tiny.errors = {TestError{"bending", 0.01, 0.02}, TestError{"compression", 0.2, 0.02}};
    CHECK(tiny.log_error_se() == Approx(0.1 / 2).epsilon(1e-12));
    // BIC falls by 10 and the errors by 0.1 % (session 14's bundled seating: 0.433 -> 0.4325): no gain
    r.after = state(90.0, 0.2997, 0.3996);
    confirm(r, 0.05, 1.0);
    CHECK(r.error_gain == Approx(std::log(1 / 0.999)).epsilon(1e-9));
    CHECK(r.error_gain_required == Approx(0.0353553).epsilon(1e-5));
    CHECK_FALSE(r.error_improved);
    CHECK_FALSE(r.confirmed);
    confirm(r, 0.05, 0.0);  // min_error_gain 0: "must not rise", the rule before session 15
    CHECK(r.error_improved);
    CHECK(r.confirmed);
    // 0.30 -> 0.29 and 0.40 -> 0.38: gain (ln(30/29) + ln(40/38)) / 2 = 0.0426, 1.2 se
    r.after = state(90.0, 0.29, 0.38);
    confirm(r, 0.05, 1.0);
    CHECK(r.error_gain == Approx(0.5 * (std::log(30.0 / 29) + std::log(40.0 / 38))).epsilon(1e-12));
    CHECK(r.error_improved);
    CHECK(r.confirmed);
    confirm(r, 0.05, 1.5);  // 1.2 se is not 1.5
    CHECK_FALSE(r.error_improved);
    // without seeds to jackknife (se 0) the rule is "must fall": an unchanged error does not pass (since
    // session 17; before, "must not rise" let it), any fall does; with min_error_gain 0 "must not rise"
    DiagnosisRound q;
    q.before.bic = 100;
    q.before.errors = {TestError{"bending", 0.3}};
    q.after = q.before;
    q.after.bic = 90;
    confirm(q, 0.05, 1.0);
    CHECK(q.error_gain_required == 0.0);
    CHECK_FALSE(q.error_improved);
    confirm(q, 0.05, 0.0);
    CHECK(q.error_improved);
    q.after.errors[0].error = 0.299;
    confirm(q, 0.05, 1.0);
    CHECK(q.error_improved);
}

TEST_CASE("an effect is confirmed only when BIC falls and the per-test error does not rise", "[diagnose]") {
    auto state = [](double bic, double e_bend, double e_comp, double e_cut) {
        FitState s;
        s.bic = bic;
        s.aic = bic - 1;
        s.errors = {TestError{"bending", e_bend}, TestError{"compression", e_comp}, TestError{"cutting", e_cut}};
        return s;
    };
    DiagnosisRound r;
    r.before = state(100.0, 0.30, 0.40, 3.0);  // geometric mean (0.3 * 0.4 * 3)^(1/3) = 0.7114
    r.after = state(90.0, 0.10, 0.20, 2.0);
    confirm(r);
    CHECK(r.delta_bic == -10.0);
    CHECK(r.error_improved);
    CHECK(r.confirmed);
    // both curves 2x closer, the cutting work 2x further (in z): the geometric mean falls; the RMS
    // of the rule before (dominated by the cutting z) would have rejected it, 1.756 -> 3.47.
    r.after = state(90.0, 0.15, 0.19, 6.0);  // (0.15 * 0.19 * 6)^(1/3) = 0.5550
    confirm(r);
    CHECK(r.error_improved);
    CHECK(r.confirmed);
    // BIC falls but one test moves away from the data more than the others come closer:
    // (0.29 * 0.39 * 6.3)^(1/3) = 0.8932 > 0.7114
    r.after = state(90.0, 0.29, 0.39, 6.3);
    confirm(r);
    CHECK_FALSE(r.error_improved);
    CHECK_FALSE(r.confirmed);
    // the error falls but BIC does not (the extra parameter costs more than it explains)
    r.after = state(100.5, 0.29, 0.39, 2.9);
    confirm(r);
    CHECK(r.error_improved);
    CHECK_FALSE(r.confirmed);
    CHECK(r.before.geometric_error() == Approx(std::cbrt(0.3 * 0.4 * 3.0)).epsilon(1e-14));
    // over the tests the chosen effect acts on: compliance acts on bending and compression, so a cutting
    // z that the refitted strengths moved from 3 to 30 does not veto it; named, it would
    r.after = state(90.0, 0.15, 0.20, 30.0);  // all tests: (0.15 * 0.2 * 30)^(1/3) = 0.965 > 0.711
    confirm(r);
    CHECK_FALSE(r.confirmed);
    r.chosen = "compliance";  // bending, compression: sqrt(0.15 * 0.2) = 0.173 < sqrt(0.3 * 0.4) = 0.346
    confirm(r);
    CHECK(r.error_improved);
    CHECK(r.confirmed);
    CHECK(r.after.geometric_error(effect_info("compliance").acts_on) == Approx(std::sqrt(0.15 * 0.2)).epsilon(1e-14));
    // the fitted size must be resolved: one-sided (compliance) |gamma| > 1.645 se at alpha 0.05
    r.after.effects = {"compliance"};
    r.after.gamma = {3.0};
    r.after.gamma_se = {1.9};  // 1.58 se
    confirm(r, 0.05);
    CHECK(r.error_improved);
    CHECK(r.delta_bic < 0);
    CHECK_FALSE(r.size_resolved);
    CHECK_FALSE(r.confirmed);
    r.after.gamma_se = {1.8};  // 1.67 se
    confirm(r, 0.05);
    CHECK(r.size_resolved);
    CHECK(r.confirmed);
    // two-sided (tool friction may be negative): |gamma| > 1.96 se
    r.chosen = "tool_friction";
    r.after.effects = {"tool_friction"};
    r.after.gamma = {-0.19};
    r.after.gamma_se = {0.1};
    confirm(r, 0.05);
    CHECK_FALSE(r.size_resolved);
    r.after.gamma = {-0.2};
    confirm(r, 0.05);
    CHECK(r.size_resolved);
    r.chosen = "compliance";
    r.after.effects.clear();
    r.after.gamma.clear();
    r.after.gamma_se.clear();
    // an error below its own standard error counts as its standard error
    r.before.errors[2].error_se = 5.0;
    CHECK(r.before.geometric_error() == Approx(std::cbrt(0.3 * 0.4 * 5.0)).epsilon(1e-14));
}

TEST_CASE("an effect is judged against its refitted point without it when that fits better", "[diagnose]") {
    auto state = [](double chi2, double bic, double e_bend, double e_comp, double e_cut) {
        FitState s;
        s.chi2 = chi2;
        s.bic = bic;
        s.aic = bic - 1;
        s.errors = {TestError{"bending", e_bend}, TestError{"compression", e_comp}, TestError{"cutting", e_cut}};
        return s;
    };
    DiagnosisRound r;
    r.chosen = "tool_friction";
    r.before = state(76.2, 100.0, 0.10, 0.10, 1.0);
    r.after = state(10.3, 60.0, 0.08, 0.08, 0.9);  // BIC -40 against before
    r.after.effects = {"tool_friction"};
    r.after.gamma = {0.12};
    r.after.gamma_se = {0.05};
    confirm(r);
    CHECK(r.confirmed);
    CHECK(&r.reference() == &r.before);  // not run
    // without the effect the refitted point has chi2 10.6 (BIC 58): the gain was the old parameters'
    // convergence, and the effect's parameter no longer pays (+2)
    r.base_refitted = state(10.6, 58.0, 0.08, 0.09, 0.9);
    r.base_refitted_run = true;
    confirm(r);
    CHECK(&r.reference() == &r.base_refitted);
    CHECK(r.delta_bic == 2.0);
    CHECK_FALSE(r.confirmed);
    // a refitted point that is worse without the effect (the effect carries the gain) is not the reference
    r.base_refitted = state(90.0, 105.0, 0.2, 0.2, 2.0);
    confirm(r);
    CHECK(&r.reference() == &r.before);
    CHECK(r.delta_bic == -40.0);
    CHECK(r.confirmed);
    // the error rule is judged against the reference too: (0.05 0.05 0.5)^(1/3) = 0.1357 is below
    // after's (0.08 0.08 0.9)^(1/3) = 0.1931
    r.base_refitted = state(20.0, 55.0, 0.05, 0.05, 0.5);
    confirm(r);
    CHECK(r.delta_bic == 5.0);
    CHECK_FALSE(r.error_improved);
    CHECK_FALSE(r.confirmed);
    // lower chi2 but curves further from the data, (0.2 0.2 1.5)^(1/3) = 0.3915 against before's
    // (0.1 0.1 1)^(1/3) = 0.2154: not the reference (it would loosen the error rule)
    r.base_refitted = state(20.0, 55.0, 0.2, 0.2, 1.5);
    confirm(r);
    CHECK(&r.reference() == &r.before);
    CHECK(r.delta_bic == -40.0);
    CHECK(r.confirmed);
}

TEST_CASE("an effect is confirmed only if its gain holds on the held-out seeds", "[diagnose]") {
    DiagnosisRound r;
    r.chosen = "tool_friction";
    r.before.n = 31;
    r.before.k = 4;
    r.before.bic = 100;
    r.before.errors = {TestError{"bending", 0.1}};
    r.after = r.before;
    r.after.k = 5;
    r.after.bic = 88;
    r.after.errors = {TestError{"bending", 0.08}};
    r.after.effects = {"tool_friction"};
    r.after.gamma = {0.12};
    r.after.gamma_se = {0.05};
    confirm(r);
    REQUIRE(r.confirmed);
    // held out: chi2 30 -> 27, BIC 31 ln(27/30) + ln 31 = -3.266 + 3.434 = +0.168: the gain of 3 does not
    // pay for the parameter (it needs chi2 below 30 / 31^(1/31) = 26.82)
    r.holdout_run = true;
    r.holdout_chi2_reference = 30;
    r.holdout_chi2_after = 27;
    confirm(r);
    CHECK(r.holdout_delta_bic == Approx(31 * std::log(0.9) + std::log(31.0)).epsilon(1e-12));
    CHECK(r.holdout_delta_bic > 0);
    CHECK_FALSE(r.holdout_passed);
    CHECK_FALSE(r.confirmed);
    r.holdout_chi2_after = 26.7;
    confirm(r);
    CHECK(r.holdout_passed);
    CHECK(r.confirmed);
    // a held-out run that failed (blew up) does not confirm
    r.holdout_failed = true;
    confirm(r);
    CHECK_FALSE(r.holdout_passed);
    CHECK(std::isnan(r.holdout_delta_bic));
    CHECK_FALSE(r.confirmed);
}

namespace {
/// A round choosing `effect` between two states with the given BICs and per-test errors.
DiagnosisRound round_between(const std::string& effect, double bic_before, std::vector<TestError> before,
                             double bic_after, std::vector<TestError> after) {
    DiagnosisRound r;
    r.chosen = effect;
    r.before.bic = bic_before;
    r.before.errors = std::move(before);
    r.after = r.before;
    r.after.bic = bic_after;
    r.after.errors = std::move(after);
    return r;
}
}  // namespace

TEST_CASE("errors inside the noise count at a floor common to the two states compared", "[diagnose]") {
    // TestError{test, error, jackknife se, noise error}: the noise error is the error the noise alone gives
    FitState lone;
    lone.errors = {TestError{"bending", 0.3, 0.01, 0.1}, TestError{"cutting", 0.1, 0.2, 0.57}};
    CHECK(lone.geometric_error() == Approx(std::sqrt(0.3 * 0.57)).epsilon(1e-14));
    CHECK(lone.error_floor(1) == 0.57);
    // Numbers from the session-17 two-effect lab case (compliance found, then pith; rounded from its log,
    // the compression se made smaller here): every test closer or inside its noise, chi2 269 -> 38. Each
    // state's own floor would count the cutting z at 0.57 before and at the after-state's jackknife se
    // 0.64 after: a rise.
    // (the pith acts on all three tests)
    DiagnosisRound r = round_between(
        "pith", 100,
        {TestError{"bending", 0.092, 0.01, 0.13}, TestError{"compression", 0.0706, 0.002, 0.048}, TestError{"cutting", 0.48, 0.30, 0.57}},
        40,
        {TestError{"bending", 0.069, 0.01, 0.13}, TestError{"compression", 0.0654, 0.002, 0.048}, TestError{"cutting", 0.10, 0.64, 0.57}});
    const double unpaired = std::log(r.before.geometric_error() / r.after.geometric_error());
    CHECK(unpaired == Approx(std::log(0.0706 / 0.0654 * 0.57 / 0.64) / 3).epsilon(1e-12));  // < 0: a "rise"
    CHECK(unpaired < 0);
    confirm(r, 0.05, 1.0);
    // paired: bending at 0.13 and cutting at 0.64 at both ends; compression falls 0.0706 -> 0.0654
    CHECK(r.error_gain == Approx(std::log(0.0706 / 0.0654) / 3).epsilon(1e-12));
    // only the compression term has noise of its own: (0.002 / 0.0706) / 3
    CHECK(r.error_gain_required == Approx(0.002 / 0.0706 / 3).epsilon(1e-12));
    CHECK(r.error_improved);
    CHECK(r.confirmed);
    // and a test that leaves its noise counts in full: the cutting z to 1.41 (2.5 noise floors) vetoes it
    r.after.errors[2] = TestError{"cutting", 1.41, 0.30, 0.57};
    confirm(r, 0.05, 1.0);
    CHECK(r.error_gain == Approx(std::log(0.0706 / 0.0654 * 0.57 / 1.41) / 3).epsilon(1e-12));
    CHECK_FALSE(r.error_improved);
    CHECK_FALSE(r.confirmed);
}

TEST_CASE("an effect is not confirmed when every error is inside its noise at both ends", "[diagnose]") {
    // The session-17 example study, hidden bond damping, round 2 (numbers rounded from its log): every test
    // at its floor before and after (bending 0.11 -> 0.049 against a noise error of 0.11, compression 0.066
    // -> 0.048 against 0.12, cutting z 1.3 -> 0.33 against 2.7): G unchanged, gain 0, and chi2 22.4 -> 11.3
    // is all the evidence; it confirmed a 6 % softer ring before the rule asked for a gain above 0.
    // (the bending noise error printed as 0.11; G's equality there says it was at least 0.1106: 0.112 here)
    DiagnosisRound r = round_between(
        "transverse_stiffness", 100,
        {TestError{"bending", 0.1106, 0.02, 0.112}, TestError{"compression", 0.0658, 0.01, 0.12}, TestError{"cutting", 1.305, 0.5, 2.7}},
        82,
        {TestError{"bending", 0.0486, 0.02, 0.112}, TestError{"compression", 0.0475, 0.01, 0.12}, TestError{"cutting", 0.3255, 0.5, 2.7}});
    const std::string on = effect_info("transverse_stiffness").acts_on;
    CHECK(r.before.geometric_error(on, &r.after) == Approx(r.after.geometric_error(on, &r.before)).epsilon(1e-15));
    confirm(r, 0.05, 1.0);
    CHECK(r.error_gain == 0.0);
    CHECK(r.error_gain_required == 0.0);
    CHECK_FALSE(r.error_improved);
    CHECK_FALSE(r.confirmed);
    // one test resolvably above its noise before (bending 0.25 against 0.112) and at it after: confirmed
    r.before.errors[0].error = 0.25;
    confirm(r, 0.05, 1.0);
    CHECK(r.error_gain == Approx(std::log(0.25 / 0.112) / 3).epsilon(1e-12));
    CHECK(r.error_improved);
}
