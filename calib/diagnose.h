// Closing the loop (issue 6): find the residual of a calibrated model against measured data, trace
// it to an effect of the library (calib/effects.h) the model lacks, add it, refit, and report the
// error before and after.
//
// Outputs y: the rows of the measured data, in order: bending curve points, compression curve points
// (loading then unloading), the cutting work. y_m measured; ybar(q) the model's seed-mean over the
// common seeds S (n_s seeds) at parameters q = (theta = log strengths [, log E], gamma of the active
// effects).
//
// Noise. The residual r = y_m - ybar(q) has covariance
//     Sigma = C (1/n_s + 1/n_m) + diag(max(0, sd_m^2/n_m - C_ii/n_m)) + diag(floor^2)
//   C     the model's seed-to-seed covariance of y, estimated from a separate ensemble of
//         `noise_members` seeds at the starting point and shrunk towards its diagonal with the
//         Schaefer-Strimmer intensity (N seeds << rows); the model's scatter stands for the
//         specimen-to-specimen scatter, of the model's mean (n_s seeds) and of the measured mean
//         (n_m specimens, set.json's n_specimens, 1 if absent);
//   sd_m  the measured per-point standard deviation across specimens (curve column *_sd, cutting sd):
//         the measured mean's pointwise variance is sd_m^2/n_m; the part the model's scatter does not
//         explain, e_i = max(0, sd_m^2/n_m - C_ii/n_m), is independent from row to row unless the curve
//         states a correlation length l (set.json's sd_correlation_length): then rows i, j of the same
//         test and branch share sqrt(e_i e_j) exp(-|x_i - x_j| / l) (specimen-to-specimen scatter is
//         smooth along a curve: a stiffer specimen is stiffer over the whole elastic range; taken as
//         independent, 200 rows of one curve count as 200 independent pieces of evidence against one
//         cutting work);
//   floor noise_floor x the largest |y_m| of the test (keeps Sigma positive definite).
// Whitening: Sigma = L L^T, z = L^-1 r; chi2 = z^T z. Per test: the same with that test's block.
//
// Screening (score / Lagrange-multiplier test at gamma_j = 0, one perturbed run per effect with the
// common seeds): s_j = (ybar(q; gamma_j = h_j) - ybar(q)) / h_j, w_j = L^-1 s_j; the directions the
// fitted parameters can absorb, X = L^-1 d ybar / d theta (forward differences, step theta_step), are
// projected out: w~_j = (I - X (X^T X)^-1 X^T) w_j. Z_j = w~_j^T z / |w~_j| is N(0,1) under "no
// effect" (given q minimises chi2) if Sigma is right; LM_j = Z_j^2. Sigma's shape comes from the
// model's seed covariance but its scale may be off (the model's scatter is not the real scatter), so
// the scale is estimated from the data: phi = |z^|^2/(n - p - m), z^ the residual left after the
// fitted directions (rank p) and the span of all m candidate signatures (rank m), and
// t_j = Z_j / sqrt(phi) ~ t(n - p - m) exactly under "no effect" (Z_j is independent of z^), also
// when other effects are present (a quasi-score test). Fewer than 5 dof: phi_j = (|z~|^2 - LM_j)/
// (n - p - 1), the residual after the fitted directions and the candidate alone. p: one-sided Q_t(t_j) when only gamma > 0 is physical, else two-sided. The family of m candidates of a round is tested at level alpha: p_adj
// is the probability under "no effect" that the smallest of the m p-values is at most p (the Z_j
// are jointly normal with correlations w~_i.w~_j / |w~_i||w~_j| and share phi, drawn as one
// chi2/dof per draw; mc_draws seeded draws). Unlike
// Bonferroni this stays exact when candidates look alike. Rank: by p (ties: by LM).
//
// Confirmation: the best candidate with p_adj < alpha is added; theta and all active gammas are
// refitted on z by a trust-region method (GSL multifit_nlinear, dogleg, unit scaling of offsets from
// the start, first step <= 0.3; forward-difference Jacobian with the screening steps, evaluated as
// one parallel batch), starting from gamma's
// one-step estimate w~^T z / w~^T w~. Information criteria with Sigma known up to its scale (the
// scale profiled out): BIC = n ln(chi2/n) + k ln n, AIC = n ln(chi2/n) + 2k (k fitted parameters,
// n rows). The effect is confirmed when BIC falls and the geometric mean of the per-test errors
// (NRMSE per curve, cutting z; each at least its standard error) over the tests the effect acts on
// does not rise: chi2 weights rows by
// the whitened noise, so a refit can lower BIC while moving the curves away from the data where the
// noise is large (seen with gravity). Rounds repeat
// while a significant candidate remains, up to max_effects; none significant: "no effect found".
// Uncertainty of gamma: sqrt of the diagonal of (J^T J)^-1 at the refit's optimum, times
// max(1, sqrt(chi2/(n-k))).
//
// Per-test errors (before/after): NRMSE of the seed-mean curve against the measured curve (RMS of
// the difference over the rows / peak |measured|), for cutting |mean - measured| / measured sd; each
// with a jackknife standard error over the common seeds.
#pragma once

#include "calib/scatter_correlation.h"

#include "calib/calibration.h"
#include "calib/effects.h"
#include "calib/residual.h"

#include <Eigen/Dense>
#include <nlohmann/json.hpp>

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace stalk {

class RunCache;

/// The rows of y (see the file comment).
struct OutputRows {
    std::vector<std::string> test;    ///< "bending", "compression", "cutting" per row
    std::vector<double> x;            ///< abscissa (bending m, compression fraction of D, cutting 0)
    std::vector<int> branch;          ///< 0 loading, 1 unloading
    std::vector<double> measured;     ///< y_m
    std::vector<double> measured_sd;  ///< sd_m across specimens (0 if the data give none)
    std::vector<double> n_measured;   ///< n_m: specimens behind the measured mean (>= 1)
    /// correlation length of sd_m along the test's curve, in the unit of x (MeasuredCurve::sd_correlation_length;
    /// 0 = independent, the cutting row)
    std::vector<double> sd_correlation_length;
    /// per row, the single specimens' values there [N] when the curve was given as specimen files and
    /// set.json states no length for it; empty otherwise (or empty altogether). noise_covariance then
    /// estimates the correlation of the measured scatter's excess over the model's own from them.
    std::vector<std::vector<double>> specimen_values;
    std::size_t size() const { return measured.size(); }
    std::vector<std::size_t> rows_of(const std::string& t) const;
    bool has(const std::string& t) const { return !rows_of(t).empty(); }
};
OutputRows output_rows(const MeasuredSet& meas);

/// A point of parameter space: log parameters and the active effects with their sizes.
struct ModelPoint {
    std::vector<double> theta;
    std::vector<std::pair<std::string, double>> effects;
};

/// The model as the diagnosis sees it: per-seed outputs (rows x seeds) for a batch of points.
/// run() throws std::runtime_error if a simulation fails (the message says which and why), and
/// stalk::Cancelled when the lab's RunOptions::cancel is set.
struct DiagnosisModel {
    std::vector<std::string> theta_names;
    std::vector<double> theta_lower, theta_upper;  ///< bounds of theta (log)
    std::function<std::vector<Eigen::MatrixXd>(const std::vector<ModelPoint>&, const std::vector<std::uint64_t>&)> run;
    /// Cutting specimens per seed the model runs (lab_model's cutting_seeds); diagnose() refuses options
    /// whose DiagnoseOptions::cutting_seeds differ, so that diagnosis.json states what was run.
    int cutting_seeds = 1;
    /// Effects of the library that a parameter of theta already is (lab_model: softening when the
    /// calibration fits it): not screened, since the fitted value would overwrite the effect's.
    std::vector<std::string> fitted_effects;
};

/// The virtual laboratory as a DiagnosisModel: theta = log(S_C, S_T, S_S [, E] [, s]) at `cov`; all
/// points x tests x seeds of a batch run in one OpenMP loop, each simulation single-threaded.
/// cutting_seeds (DiagnoseOptions::cutting_seeds): each seed's cutting work is the mean over that many
/// specimens, cutting_specimen_seed(seed, k) for k = 0 .. cutting_seeds - 1, summed in that order.
/// cache: simulations found there (same inputs, test, seed, cutting specimen, theta and effects, to the
/// bit) are not run again; every simulation run is appended to it as soon as it ends (calib/run_cache.h).
/// The caller fingerprints the inputs (lab, measured grids, CoV, space); the outputs are the same bits
/// either way, so the diagnosis is the same with or without the cache.
DiagnosisModel lab_model(const LabSetup& lab, const MeasuredSet& meas, const OutputRows& rows, double cov,
                         const ParameterSpace& space, int cutting_seeds = 1, std::shared_ptr<RunCache> cache = nullptr);
/// A start theta0 the model can take: one value per theta name, each inside [theta_lower, theta_upper]
/// (the refit moves inside the bounds). Throws std::invalid_argument naming the parameter, its value and
/// the bounds; diagnose() calls it first.
void check_start(const DiagnosisModel& model, const std::vector<double>& theta0);
/// The k-th cutting specimen of a model seed: the seed itself for k = 0, derive_seed(seed, "cut", k) after.
std::uint64_t cutting_specimen_seed(std::uint64_t seed, int k);

/// |first-order correlation| with the leader of the profile at or above which a significant candidate the
/// profile waves left out is profiled as well (one more wave), so that the profile can rank it and the
/// look-alike check can compare it (session 13: a hidden softer ring, whose signature correlates -0.886 with
/// compliance, was never profiled because compliance's wave already removed something).
inline constexpr double kProfileNeighbourCorrelation = 0.8;

struct DiagnoseOptions {
    std::vector<std::uint64_t> seeds{1, 2, 3};  ///< common seeds of model means and sensitivities
    int noise_members = 12;                     ///< seeds of the covariance ensemble (>= 3)
    std::uint64_t noise_base_seed = 7000;       ///< its seeds: derive_seed(noise_base_seed, k)
    double alpha = 0.05;                        ///< family-wise significance level of a round
    std::vector<std::string> candidates{"compliance", "seating", "bond_damping", "softening",
                                        "pith", "tool_friction", "gravity"};  ///< effects screened (empty = all)
    int max_effects = 2;                        ///< rounds at most
    int refit_iterations = 6;                   ///< trust-region iterations per refit
    double theta_step = 0.1;                    ///< forward-difference step of theta (log) [-]; 0.05 stalled the refit (rough seed mean)
    bool polish = true;                         ///< refit theta on chi2 before the first screening
    double polish_tolerance = 1.5;              ///< the polished point is kept unless its geometric error exceeds this x the calibrated one
    int profile_points = 3;                     ///< sizes per significant candidate in the profile (0 = rank by the score alone)
    int profile_candidates = 2;                 ///< significant candidates profiled at a time (best p first; more only while none removes anything)
    int profile_expand = 2;                     ///< doublings of a candidate's size while its best is the outermost
    /// |first-order correlation| with the profile's leader from which a significant candidate the waves
    /// left out is profiled too (one more wave; kProfileNeighbourCorrelation); 1 = only exact copies, in [0, 1]
    double profile_neighbour_correlation = kProfileNeighbourCorrelation;
    double noise_floor = 1e-3;                  ///< sd floor, fraction of the test's largest |y_m|
    /// After a confirmed effect, a round whose score tests find nothing still tries its best candidate
    /// when the remainder (what no candidate signature explains, chi2 test on its dof) is significant
    /// at alpha: the first effect's nonlinear misfit inflates the noise level the scores are tested
    /// against and can hide a second effect. The refit, BIC and error rules decide as in any round.
    bool continue_on_structure = true;
    /// Confirm an effect only if its gain holds on fresh seeds: the base and the refitted point run
    /// again on as many seeds as `seeds`, none of them used in the fit (derive_seed(noise_base_seed, k,
    /// holdout tag)), and BIC must fall there too. A refit over the common seeds can buy chi2 with an
    /// effect that only reshuffles their breakage (its screening run flagged "not resolved"); on other
    /// seeds that gain is gone. Costs two model points per confirmed round.
    bool holdout = true;
    /// Significant candidates tried after the round's choice is refused, in rank order (each one refit;
    /// 0 = a refused choice ends the diagnosis). A candidate the profile ran and found to remove nothing
    /// is not tried; a structure-driven round tries its top candidate only. Session 13: the ring at its
    /// bound outbid compliance, was refused, and the hidden seating behind it was never refitted.
    /// Default 0: on the bundled data 1 confirms seating after the refused compliance and goes on to a
    /// second round, past the 30-minute budget (README, session 14).
    int fallback_candidates = 0;
    /// How far the error must fall for a confirmation, in standard errors of the reference's log
    /// geometric error (FitState::log_error_se; the errors' jackknife over the common seeds): ln G_ref -
    /// ln G_after >= min_error_gain x se. 0 = "must not rise" (the rule before session 15). Session 14,
    /// the bundled data with a fallback: a seating offset was confirmed at 0.433 -> 0.4325 (0.1 %).
    double min_error_gain = 1.0;
    /// Specimens per seed in the cutting test (the model's cutting work for a seed is their mean; 1 = one
    /// specimen per seed, as the curves). The cutting work is one row with a large seed scatter: over the
    /// 3 common seeds the model mean's noise makes that row weigh little in chi2. A cut costs about a
    /// tenth of a bending test. In [1, 64].
    int cutting_seeds = 1;
    int mc_draws = 20000;                       ///< draws of the family-wise adjustment
    std::uint64_t mc_seed = 1;                  ///< its generator seed (round r uses derive_seed(mc_seed, r))
};
void validate(const DiagnoseOptions& o);
nlohmann::json to_json(const DiagnoseOptions& o);

struct TestError {
    std::string test;
    double error = 0;     ///< NRMSE (curves) or |mean - measured|/sd (cutting)
    double error_se = 0;  ///< jackknife standard error over the common seeds
    /// The error the noise alone gives (same metric): curves sqrt(mean Sigma_ii over the test's rows) / peak,
    /// cutting sqrt(Sigma_ii) / measured sd, with Sigma the seed-plus-measurement covariance chi2 is whitened
    /// by. The confirmation rule counts an error at no less than this: within the noise "closer" is no gain
    /// and "further" no loss.
    double noise_error = 0;
    double chi2 = 0;      ///< with this test's block of Sigma
    int points = 0;
};

/// The model at one parameter point, against the data.
struct FitState {
    std::vector<double> theta;
    std::vector<std::string> effects;
    std::vector<double> gamma, gamma_se;
    std::vector<double> mean, mean_se;  ///< seed-mean per row and its standard error sqrt(C_ii/n_s)
    std::vector<double> residual;       ///< y_m - mean
    std::vector<double> whitened;       ///< z = L^-1 r
    double chi2 = 0, bic = 0, aic = 0;
    int n = 0, k = 0;
    int evaluations = 0;                ///< model points run to reach this state
    /// How the refit that produced this state went (refit_iterations -1: not a refit). refit_step: the
    /// length of the move of the state's point (clamped to the bounds) from the refit's start, in the
    /// refit's scaled coordinates (log strengths, effects in their screening steps); below kRefitStayed the refit stayed at its start (the start was the best
    /// point it found, e.g. a profile's best size, or no step was accepted). refit_status: GSL's, as text.
    int refit_iterations = -1;
    double refit_step = 0;
    std::string refit_status;
    static constexpr double kRefitStayed = 1e-6;  ///< a move of 1e-6 in ln strength is 1e-4 %: none
    bool refit_stayed() const { return refit_iterations >= 0 && refit_step < kRefitStayed; }
    std::vector<TestError> errors;
    std::vector<ResidualStats> residual_stats;  ///< per test, pointwise-whitened (sigma = sqrt(Sigma_ii))
    double total_error() const;                 ///< RMS of the per-test errors
    /// Geometric mean of the per-test errors (each at least error_floor) over the tests named in
    /// `acts_on` (a list such as EffectInfo::acts_on; empty = all): the confirmation rule's measure.
    /// `paired`: the state this one is compared with, whose floors count too (the same floor at both ends).
    double geometric_error(const std::string& acts_on = "", const FitState* paired = nullptr) const;
    /// The level below which test t's error is not resolved: the larger of its jackknife se and its noise
    /// floor, and of the paired state's for the same test.
    double error_floor(std::size_t t, const FitState* paired = nullptr) const;
    /// Standard error of ln geometric_error(acts_on) from the per-test jackknife errors, tests taken as
    /// independent: sqrt(sum (se_i / e_i)^2) / n, a term counted at its floor (error_floor, with `paired`)
    /// adding 0 (0 without seeds to jackknife). Unpaired in the seeds: with common seeds the gain of a
    /// refit is less noisy than this.
    double log_error_se(const std::string& acts_on = "", const FitState* paired = nullptr) const;
};

struct CandidateScore {
    std::string effect;
    double step = 0;
    double z = 0, lm = 0;          ///< score against the nominal Sigma, and its square
    double dispersion = 1, t = 0;  ///< noise level estimated from the residual (see score_candidates), t = z / sqrt(dispersion)
    double dof = 0;                ///< degrees of freedom of t
    double p = 1, p_adjusted = 1;
    int rank = 0;
    double unabsorbed = 0;    ///< |w~| / |w|: the part of the signature the strengths cannot absorb
    double gamma_linear = 0;  ///< one-step estimate of gamma [effect unit]
    /// Detection limit: the size whose expected score, to first order at gamma = 0, just reaches the
    /// round's family-wise critical value at alpha (detected about half the time) against this round's
    /// noise level: t_crit sqrt(dispersion) / |w~|, in the effect's unit and sign (+ for a one-sided
    /// effect). INFINITY for an absorbed candidate. Beyond the effect's bounds: these tests, at this
    /// noise, cannot see it at any physical size.
    double detection_limit = INFINITY;
    /// How well the screening run resolves the sensitivity above the seed noise (sensitivity_resolution()):
    /// about 1 when the perturbed run only reshuffled the breakage sequence, 1 + |signal|^2 / |noise|^2 in
    /// general. Below kResolvedSensitivity the direction, and with it the detection limit, is mostly noise.
    double resolution = NAN;
    bool resolved() const { return !(resolution < kResolvedSensitivity); }
    static constexpr double kResolvedSensitivity = 4.0;  ///< signal at least sqrt(3) x the noise in norm
    // The profile (significant candidates only, DiagnoseOptions::profile_points > 0): the model run with
    // the effect itself at a few sizes around gamma_linear (doubled while the outermost is best), the fitted
    // directions projected out linearly.
    bool profiled = false;
    double profile_gamma = 0;  ///< the size run with the smallest projected chi2 [effect unit]
    double profile_gain = 0;   ///< projected chi2 at gamma = 0 minus at profile_gamma: what the effect removes
    /// The profile's best change of the whitened residual with the fitted directions projected out,
    /// P L^-1 (ybar(profile_gamma) - ybar(0)) (profiled candidates only; not written out), and its
    /// correlation with every other profiled candidate's (0 where either is zero). The first-order
    /// correlation below misses effects whose linearisations differ but whose effects at the profiled
    /// sizes do the same to the data (laboratory, hidden softening: the signatures of bond damping and
    /// softening correlated at 0.43 while their profiles removed 61 and 52 of chi2).
    std::vector<double> profile_change;
    std::vector<std::pair<std::string, double>> profile_correlation;
    std::vector<double> sensitivity;  ///< d ybar / d gamma per row
    /// Correlation of this candidate's projected whitened signature w~ with every other candidate's of the
    /// round, w~_i.w~_j / (|w~_i||w~_j|) (0 for an absorbed one): near +-1 the data cannot tell the two
    /// effects apart (their scores are then near-duplicates, which the family-wise adjustment accounts for).
    std::vector<std::pair<std::string, double>> correlation;
};

/// Whether the candidate's detection limit lies inside its effect's physical bounds (EffectInfo).
bool detectable_in_bounds(const CandidateScore& c);

/// |correlation| at or above which two candidates are reported as look-alikes: the data cannot tell them
/// apart (at 0.9 the part of one signature the other does not explain is sqrt(1 - 0.81) = 44 % of it).
inline constexpr double kLookAlikeCorrelation = 0.9;
/// Share of the chosen effect's profile gain another profiled effect must remove to be its look-alike: at
/// least half of what the chosen one explains (the seed noise of the common-seed means makes gains that
/// close unreliable: hidden softening, 52, was outbid by bond damping, 61).
inline constexpr double kLookAlikeGainShare = 0.5;
/// The candidates of `c` that `effect` cannot be told from: (1) whose profile correlation with it is at
/// least kLookAlikeCorrelation and whose own profile removes at least kLookAlikeGainShare of its gain:
/// the two effects, each at its best profiled size, change the data alike; (2) whose signature correlation with `effect`
/// is at least kLookAlikeCorrelation in
/// magnitude and that could explain the residual with a physical size (a one-sided effect only where
/// correlation x score > 0: a stiffening pith is no alternative to a softening compliance however
/// anti-correlated; first order, so no gain enters). Each once (the profile's correlation where both
/// hold), most correlated first.
std::vector<std::pair<std::string, double>> look_alikes(const std::vector<CandidateScore>& c, const std::string& effect);
/// The sentence the log, the summary and the report print for a chosen effect and its look-alikes.
std::string look_alike_note(const std::string& chosen, const std::vector<std::pair<std::string, double>>& look_alikes);

/// The polish rule: the polished base model is kept unless its geometric error (all tests) exceeds
/// `tolerance` times the calibrated model's.
bool keep_polish(const FitState& calibrated, const FitState& polished, double tolerance);

/// The confirmation rule: BIC falls, the per-test error does not rise and the fitted size is resolved
/// (|gamma| > z_alpha se, one-sided where only gamma > 0 is physical); sets the round's flags.
struct DiagnosisRound;
void confirm(DiagnosisRound& r, double alpha = 0.05, double min_error_gain = 1.0);

struct DiagnosisRound {
    int round = 1;    ///< the screening round (1-based); attempts after a refusal share it
    int attempt = 1;  ///< 1: the round's choice; 2, ...: the next significant candidates after refusals (DiagnoseOptions::fallback_candidates)
    FitState before;
    std::vector<CandidateScore> candidates;  ///< in rank order (an attempt after the first repeats its round's)
    std::string chosen;                      ///< "" = nothing significant
    /// Candidates the data cannot tell apart from the chosen one (look_alikes): the round found an effect
    /// of this group, and which member it is rests on the model's form, not on these data.
    std::vector<std::pair<std::string, double>> chosen_look_alikes;
    /// The round went on although no score was significant (DiagnoseOptions::continue_on_structure):
    /// the remainder's chi2 test, remainder_p < alpha, decided.
    bool structure_driven = false;
    double remainder_p = 1;    ///< chi2 test of the remainder (shared dispersion x dof on dof) [-]
    /// The refit that won started from the split point (earlier effects halved, this one doubled), not
    /// from the earlier effects' sizes (rounds after the first run both).
    bool split_start = false;
    /// The refitted point without the new effect (its other parameters as refitted, one model point):
    /// part of a refit's gain can be the old parameters' own convergence (hidden softening, sanitizer
    /// build: compliance refitted to 6.8e-8 +- 7.8e-8 m/N, nothing, while chi2 fell 76 -> 10 through the
    /// strengths and softening), and that part is not the new effect's. reference() is what the round is
    /// judged against; an effect not confirmed against a better base_refitted leaves that as the base.
    FitState base_refitted;
    bool base_refitted_run = false;
    /// base_refitted when it was run and is better than before in chi2 and in the error rule's measure
    /// (geometric error over the chosen effect's tests): a point that buys chi2 with curves further from
    /// the data would loosen the error rule, and as the base it would be a polish keep_polish refuses.
    const FitState& reference() const;
    /// DiagnoseOptions::holdout: chi2 of reference() and after on the held-out seeds, and their BIC difference
    bool holdout_run = false;
    double holdout_chi2_reference = 0, holdout_chi2_after = 0, holdout_delta_bic = 0;
    bool holdout_failed = false;  ///< a held-out run failed (blew up): not confirmed, the chi2s are NaN
    bool holdout_passed = true;  ///< not run, or run and holdout_delta_bic < 0
    bool confirmed = false;    ///< against reference(): delta_bic < 0, error_improved, size_resolved and holdout_passed
    /// geometric_error over the chosen effect's tests falls by at least min_error_gain x the reference's
    /// log_error_se (error_gain >= error_gain_required), and with min_error_gain > 0 falls at all
    /// (error_gain > 0: not when every error is at its floor at both ends)
    bool error_improved = false;
    double error_gain = 0;           ///< ln(G_reference / G_after) over the chosen effect's tests
    double error_gain_required = 0;  ///< min_error_gain x reference().log_error_se
    bool size_resolved = false;   ///< |gamma| / gamma_se beyond the normal quantile of alpha
    double delta_bic = 0, delta_aic = 0;
    FitState after;
};

struct Diagnosis {
    std::vector<std::string> theta_names;  ///< the model's (DiagnosisModel::theta_names): log_S_C, ... [, log_E] [, log_softening]
    std::vector<std::string> not_screened;  ///< candidates left out because the model fits them (DiagnosisModel::fitted_effects)
    OutputRows rows;
    DiagnoseOptions options;
    Eigen::MatrixXd sigma;     ///< noise covariance Sigma
    /// per test given as specimen files: the correlation length of the measured scatter's excess over the
    /// model's, estimated by noise_covariance [unit of rows.x]
    std::map<std::string, CorrelationLength> excess_correlation;
    double shrinkage = 0;      ///< Schaefer-Strimmer intensity of C
    std::vector<std::uint64_t> noise_seeds;
    std::vector<std::uint64_t> holdout_seeds;  ///< DiagnoseOptions::holdout
    FitState calibrated;       ///< at theta0: the calibrated model, as given
    FitState polished;         ///< the polish refit (DiagnoseOptions::polish), accepted or not
    bool polish_accepted = false;  ///< the polished point became the base model (geometric error <= polish_tolerance x the calibrated one)
    FitState initial;          ///< the base model: the polished point if accepted, else the calibrated one
    std::vector<DiagnosisRound> rounds;
    FitState final;
    std::vector<std::string> found;  ///< confirmed effects in order
    std::string conclusion;          ///< "no effect found" or "found: a (gamma +- se), ..."
    int evaluations = 0;             ///< model points run in all
    double wall_seconds = 0;
};

/// Run the loop. theta0: the calibrated log parameters. progress (optional) gets a line per step.
Diagnosis diagnose(const DiagnosisModel& model, const OutputRows& rows, const std::vector<double>& theta0,
                   const DiagnoseOptions& opt, const std::function<void(const std::string&)>& progress = {});

nlohmann::json to_json(const Diagnosis& d);

// Building blocks (tested on their own)
/// Sample covariance of the columns of `samples` (rows x N) shrunk to its diagonal with the
/// Schaefer-Strimmer intensity; returns the intensity in `lambda`.
Eigen::MatrixXd shrunk_covariance(const Eigen::MatrixXd& samples, double& lambda);
/// Sigma of the file comment. rows.sd_correlation_length may be empty (every row independent) or hold one
/// value per row; otherwise std::invalid_argument. Rows with specimen_values (a test whose curve came as
/// specimen files without a stated length) take the excess's correlation length from them instead: the
/// specimens' sample covariance less the model's per-seed covariance seed_cov, normalised by the excess
/// variances (each pair's value clamped to [-1, 1]), walked out to 1/e as calib/scatter_correlation.h does
/// (0 when it never has pairs); it is returned per test in `estimated` (if given). `seed_cov_sample`, if
/// given, is the unshrunk sample covariance used for that estimate (a shrunk covariance's off-diagonals
/// are too small and would leave a spurious correlated excess); else seed_cov.
Eigen::MatrixXd noise_covariance(const OutputRows& rows, const Eigen::MatrixXd& seed_cov, int n_seeds,
                                 double noise_floor, std::map<std::string, CorrelationLength>* estimated = nullptr,
                                 const Eigen::MatrixXd* seed_cov_sample = nullptr);
/// How many independent rows a block of Sigma is worth: m^2 / |R|_F^2 with R its correlation matrix (the
/// participation ratio of R's eigenvalues; Bretherton et al. 1999): m for m independent rows, 1 for m fully
/// correlated ones, whatever their variances (rows of zero variance left out); 0 for a zero block.
double effective_rows(const Eigen::MatrixXd& block);
/// Score statistics of the candidate signatures S (rows x m, per unit gamma) against residual r,
/// with the columns of J (rows x p) projected out, under covariance Sigma; alpha: the family-wise level
/// the detection limits refer to.
/// Resolution of a finite-difference sensitivity run with common seeds (columns of y0 and y1: the same
/// seeds at gamma = 0 and at the screening step; rows: the measured grid): with the per-seed differences
/// D_s = y1_s - y0_s and their mean D, both whitened by `whiten` (the metric of the score),
///   |W D|^2 / (sum_s |W (D_s - D)|^2 / (n_s (n_s - 1))).
/// The denominator estimates E|W (D - E D)|^2 without bias, so the ratio is about 1 when D is noise alone
/// (a perturbation that only reshuffles which bonds break) and 1 + |W E D|^2 / E|W (D - E D)|^2 in general.
/// NAN with fewer than two seeds; INFINITY when every seed moved alike (no scatter).
double sensitivity_resolution(const Eigen::MatrixXd& y0, const Eigen::MatrixXd& y1,
                              const std::function<Eigen::VectorXd(const Eigen::VectorXd&)>& whiten);

std::vector<CandidateScore> score_candidates(const Eigen::MatrixXd& sigma, const Eigen::VectorXd& r,
                                             const Eigen::MatrixXd& J, const Eigen::MatrixXd& S,
                                             const std::vector<EffectInfo>& effects, std::uint64_t mc_seed = 1,
                                             int mc_draws = 20000, double alpha = 0.05);

}  // namespace stalk
