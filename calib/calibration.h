// Recalibration of the mean bond strengths for one CoV against all three tests (issue 4).
//
// theta = natural logs of (S_C, S_T, S_S [, E] [, s]); bounds in log space (ParameterSpace). objective(theta):
//   for each enabled test and each seed of a FIXED seed set (common random numbers):
//       build specimen(seed) -> run the virtual test -> simulated curve / cutting work
//   e_bending, e_compression = NRMSE of the seed-mean curve on the measured grid (curve_metrics.h)
//   e_cutting = |mean simulated work - measured mean| / measured sd
//   J = sum_t w_t e_t^2
// A simulation that blows up makes the evaluation "failed": J = penalty, the reason is logged.
// NLopt: a global stage (default GN_DIRECT_L: deterministic, bounded, good with a small budget on
// a noisy landscape) then a local derivative-free stage from the best point (default LN_SBPLX:
// Subplex, robust to the small discontinuities that bond breakage puts into J).
#pragma once

#include "calib/curve_metrics.h"
#include "calib/measured_data.h"
#include "core/lab.h"

#include <nlohmann/json.hpp>

#include <array>
#include <atomic>
#include <filesystem>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

namespace stalk {

/// Everything that defines the virtual laboratory of a calibration (the CoV is set per run).
struct LabSetup {
    SpecimenSpec specimen;
    MaterialSpec material;
    BendingProtocol bending;
    CompressionProtocol compression;
    CuttingProtocol cutting;
    RunOptions run;  ///< progress/vtk are ignored inside the calibration
};

/// Set the protocols' end displacement/deflection to the measured curves' range (recorded in results).
void align_protocols(LabSetup& lab, const MeasuredSet& meas);

struct ObjectiveOptions {
    std::vector<std::uint64_t> seeds{1, 2, 3};  ///< common random numbers: the same seeds at every evaluation
    double weight_bending = 1.0;      ///< w_t [-]
    double weight_compression = 1.0;  ///< w_t [-]
    double weight_cutting = 1.0;      ///< w_t [-]
    double penalty = 1e3;             ///< J of a failed (blown-up) evaluation
    /// Compression rows (both branches) above this deflection [fraction of D] are left out of the
    /// error. A ring of rigid spheres cannot flatten below two wall thicknesses (ring18: 4 sphere radii,
    /// 29.6 % of D), so beyond 1 - 4r/D = 70.4 % the model force is overlap of stacked spheres, not
    /// tissue (it reaches tens of kN where the stalk shows hundreds of N). Default 0.65; 1 = all rows.
    double compression_max_deflection = 0.65;
};

/// The measured set the objective compares with: `meas` without the compression rows above
/// o.compression_max_deflection (the protocols are aligned to the full set, so the press still travels
/// to the measured end deflection and unloads from there).
MeasuredSet fit_window(const MeasuredSet& meas, const ObjectiveOptions& o);

struct ParameterSpace {
    double strength_min = 1e6;    ///< lower bound of S_C, S_T, S_S [Pa]
    double strength_max = 500e6;  ///< upper bound [Pa] (rind tensile strength 80-178 MPa, physics.md §5)
    bool fit_modulus = false;     ///< also fit the bond Young's modulus E
    double modulus_min = 0.2e9, modulus_max = 20e9;  ///< bounds of E [Pa] (rind 0.98-16 GPa)
    /// also fit the bonds' softening s (/material/bond/softening: damage after the strength, fracture
    /// energy (1 + s) x the brittle bond's), on a log scale between these bounds [-]
    bool fit_softening = false;
    double softening_min = 0.1, softening_max = 30.0;

    /// The parameter vector: S_C, S_T, S_S [Pa], then E [Pa] if fit_modulus, then s [-] if fit_softening.
    std::size_t size() const { return 3u + (fit_modulus ? 1u : 0u) + (fit_softening ? 1u : 0u); }
    int modulus_index() const { return fit_modulus ? 3 : -1; }
    int softening_index() const { return fit_softening ? (fit_modulus ? 4 : 3) : -1; }
    /// the parameters' symbols: S_C, S_T, S_S [, E] [, softening]; all but the softening in Pa
    std::vector<std::string> symbols() const;
    /// names as results.json writes them: the symbols with their unit, S_C_Pa, ... [, E_Pa] [, softening]
    std::vector<std::string> names() const;
    /// log-parameter bounds, in the order of the vector
    std::vector<double> lower() const;
    std::vector<double> upper() const;
};

/// {name: value} of a parameter vector laid out as `space` says (results.json's /best/parameters).
nlohmann::json parameters_json(const ParameterSpace& space, const std::vector<double>& params);
/// The layout of a /best/parameters object (E_Pa and softening present or not; the bounds are the
/// defaults'); unknown keys are refused, naming `where`. parameters_from_json: its vector in that
/// layout; a missing key, an extra one or a value that is not a number > 0 is refused, naming `where`.
ParameterSpace parameter_layout(const nlohmann::json& parameters, const std::string& where);
std::vector<double> parameters_from_json(const nlohmann::json& parameters, const ParameterSpace& layout,
                                         const std::string& where);

struct OptimiserOptions {
    std::string global_algorithm = "GN_DIRECT_L";  ///< NLopt name; "" = no global stage
    int global_evaluations = 20;                   ///< budget of the global stage
    std::string local_algorithm = "LN_SBPLX";      ///< NLopt name; "" = no local stage
    int local_evaluations = 28;                    ///< budget of the local stage
    double xtol_rel = 1e-3;                        ///< local stage: relative tolerance on theta
    double ftol_rel = 1e-4;                        ///< local stage: relative tolerance on J
    std::uint64_t nlopt_seed = 1;                  ///< nlopt_srand seed (stochastic algorithms)
};
void validate(const ObjectiveOptions& o);
void validate(const ParameterSpace& p);
void validate(const OptimiserOptions& o);

/// Per-test outcome of one evaluation.
struct TestOutcome {
    bool enabled = false;
    double error = 0;              ///< e_t
    CurveErrors curve;             ///< curve tests
    double work_mean = 0, work_sd = 0;  ///< cutting: over the seeds [J]
    std::vector<double> mean_force;     ///< seed-mean force on the measured grid [N]
};

struct Evaluation {
    int index = 0;
    std::vector<double> theta;    ///< log parameters
    std::vector<double> params;   ///< S_C, S_T, S_S [Pa] [, E [Pa]] [, softening [-]] (ParameterSpace::names)
    double objective = 0;
    TestOutcome bending, compression, cutting;
    std::string status = "ok";    ///< "ok" or the reason of failure
    std::string stage;            ///< "global", "local" or "start"
    double seconds = 0;
    bool from_cache = false;      ///< replayed from a previous run's history (--resume)
};
nlohmann::json to_json(const Evaluation& e);
Evaluation evaluation_from_json(const nlohmann::json& j);

/// Model outputs at given material parameters for the seed set (used by calibration and ensembles).
struct ModelRuns {
    std::vector<TestRun> bending, compression, cutting;  ///< one per seed
    std::string failure;  ///< empty, or why a simulation failed
};
ModelRuns run_model(const LabSetup& lab, const MaterialSpec& mat, const std::vector<std::uint64_t>& seeds,
                    bool bending, bool compression, bool cutting);
/// The three tests (0 bending, 1 compression, 2 cutting) longest first, for a longest-processing-time
/// schedule of independent runs: the two curve tests ordered by their simulated loading time (travel /
/// speed, doubled when they unload; the same time step), the short cutting test last.
std::array<int, 3> tests_longest_first(const LabSetup& lab);

/// Convert a test run to a Curve in the measurement's abscissa units.
Curve to_curve(const TestRun& run);
/// A measured curve as a Curve in the simulation's abscissa units (compression given in m is divided
/// by `diameter`: fraction of D).
Curve measured_curve(const MeasuredCurve& m, double diameter);
/// A length along measured curve m (its sd_correlation_length, say) in measured_curve's abscissa: a
/// compression curve given over metres is over fractions of the diameter there.
double measured_curve_length(const MeasuredCurve& m, double length, double diameter);

/// Score model runs against the measurements.
Evaluation score(const ModelRuns& runs, const MeasuredSet& meas, const ObjectiveOptions& o);

/// A short fingerprint of a JSON value: FNV-1a (64 bit) of its compact dump, 16 hex digits. Objects
/// dump with their keys sorted, so the order they were built in does not matter.
std::string fingerprint(const nlohmann::json& j);

/// Append-only evaluation history (JSON lines, flushed and fsynced per line) used for --resume.
/// `inputs` fingerprints what an evaluation depends on besides theta (configuration, measured data,
/// CoV: the caller's choice; "" = not checked). Each line is written with it (key "inputs"); on resume
/// a line with another fingerprint was made with other inputs and is not replayed (stale()), and a line
/// without one (a history written before session 20) is replayed unchecked (unverified()).
class EvaluationLog {
   public:
    /// resume: the file's lines with this fingerprint are cached (a missing file is an empty history; one
    /// that exists but cannot be read throws std::runtime_error naming it); a last line cut by a crash is
    /// ended with a newline so that appended lines stay lines. !resume: the file is removed.
    explicit EvaluationLog(std::filesystem::path file, bool resume, std::string inputs = "");
    /// Another run's history (e.g. a diagnose folder's calibration_history.jsonl): its lines with this
    /// log's fingerprint (or none, counted in unverified()) that are not cached yet are appended to this
    /// log's file and cached, so that a later --resume of this folder replays them too. Lines with another
    /// fingerprint are counted in stale(). Returns the number imported. A missing or unreadable file
    /// throws std::runtime_error naming it.
    std::size_t import(const std::filesystem::path& other);
    void append(const Evaluation& e);
    std::optional<Evaluation> lookup(const std::vector<double>& theta) const;
    std::size_t cached() const { return cache_.size(); }
    std::size_t stale() const { return stale_; }
    std::size_t unverified() const { return unverified_; }
    const std::filesystem::path& path() const { return file_; }

   private:
    std::filesystem::path file_;
    std::string inputs_;
    std::map<std::string, Evaluation> cache_;
    std::size_t stale_ = 0, unverified_ = 0;
    /// Calls `take` with each valid line of `in` whose fingerprint matches (counting stale and unverified).
    void read(std::istream& in, const std::function<void(const nlohmann::json&, const Evaluation&)>& take);
    void write_line(const nlohmann::json& j, const Evaluation& e);  ///< append one line (fsynced) and cache it
};

struct CalibrationOptions {
    double cov = 0.8;  ///< zeta for all three strengths [-], in [0, 1]
    ObjectiveOptions objective;
    ParameterSpace space;
    OptimiserOptions optimiser;
    std::function<void(const Evaluation& e, const Evaluation& best, int count)> progress;
    const std::atomic<bool>* stop = nullptr;  ///< set from a signal handler: stop gracefully
};

struct CalibrationResult {
    int nlopt_code = 0;           ///< NLopt result code of the last stage
    std::string nlopt_message;    ///< its name
    bool interrupted = false;
    Evaluation best;
    std::vector<Evaluation> history;  ///< every evaluation in order
    int evaluations = 0;          ///< simulations-sets run (new, not replayed)
    int replayed = 0;             ///< evaluations replayed from the history file
    double wall_seconds = 0;
    MaterialSpec best_material;   ///< the calibrated material
    std::vector<double> start;    ///< the search's start, laid out as the ParameterSpace says [Pa; s -]
    /// symbols (ParameterSpace::symbols) of the configured start values that lay outside the bounds and were
    /// clamped into them (a brittle start, softening 0, starting at softening_min is not listed)
    std::vector<std::string> start_clamped;
};

CalibrationResult calibrate(const LabSetup& lab, const MeasuredSet& meas, const CalibrationOptions& opt,
                            EvaluationLog* log);

/// Material with the parameters applied (and the CoV): params laid out as `space` says.
MaterialSpec material_at(const LabSetup& lab, const std::vector<double>& params, double cov, const ParameterSpace& space);
/// The same with params = S_C, S_T, S_S [, E] (no softening).
MaterialSpec material_at(const LabSetup& lab, const std::vector<double>& params, double cov);

}  // namespace stalk
