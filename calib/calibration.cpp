#include "calib/calibration.h"

#include "core/atomic_file.h"
#include "core/validation.h"

#include <nlopt.hpp>
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>

namespace stalk {

void validate(const ObjectiveOptions& o) {
    if (o.seeds.empty()) throw std::invalid_argument("calibration.seeds must hold at least 1 seed (got 0)");
    require_at_least("calibration.weights.bending", o.weight_bending, 0.0);
    require_at_least("calibration.weights.compression", o.weight_compression, 0.0);
    require_at_least("calibration.weights.cutting", o.weight_cutting, 0.0);
    require_positive("calibration.penalty", o.penalty);
    if (!(o.compression_max_deflection > 0.0 && o.compression_max_deflection <= 1.0))
        fail_field("calibration.compression_max_deflection", "in (0, 1]", o.compression_max_deflection);
}

MeasuredSet fit_window(const MeasuredSet& meas, const ObjectiveOptions& o) {
    MeasuredSet w = meas;
    if (!meas.compression || o.compression_max_deflection >= 1.0) return w;
    const MeasuredCurve& c = *meas.compression;
    const std::vector<double> frac = measured_curve(c, meas.specimen.diameter_m).x;  // fraction of D
    MeasuredCurve k = c;
    k.x.clear();
    k.y.clear();
    k.y_sd.clear();
    k.branch.clear();
    for (std::size_t i = 0; i < c.x.size(); ++i) {
        if (frac[i] > o.compression_max_deflection) continue;
        k.x.push_back(c.x[i]);
        k.y.push_back(c.y[i]);
        if (!c.y_sd.empty()) k.y_sd.push_back(c.y_sd[i]);
        if (!c.branch.empty()) k.branch.push_back(c.branch[i]);
    }
    if (k.x.size() < 2) {
        const std::string of = c.source_file.empty() ? std::string("the compression curve") : c.source_file;
        fail_field("calibration.compression_max_deflection", "to keep at least 2 rows of " + of, o.compression_max_deflection);
    }
    w.compression = std::move(k);
    return w;
}

void validate(const ParameterSpace& p) {
    require_positive("calibration.strength_min_Pa", p.strength_min);
    if (!(p.strength_max > p.strength_min)) fail_field("calibration.strength_max_Pa", "> strength_min_Pa", p.strength_max);
    require_positive("calibration.modulus_min_Pa", p.modulus_min);
    if (!(p.modulus_max > p.modulus_min)) fail_field("calibration.modulus_max_Pa", "> modulus_min_Pa", p.modulus_max);
    // log scale: s = 0 (brittle) is not a point of it; 0.1 is brittle to 10 % of the fracture energy
    require_positive("calibration.softening_min", p.softening_min);
    if (!(p.softening_max > p.softening_min && std::isfinite(p.softening_max)))
        fail_field("calibration.softening_max", "> softening_min and finite", p.softening_max);
}

std::vector<std::string> ParameterSpace::symbols() const {
    std::vector<std::string> n{"S_C", "S_T", "S_S"};
    if (fit_modulus) n.push_back("E");
    if (fit_softening) n.push_back("softening");
    return n;
}

std::vector<std::string> ParameterSpace::names() const {
    std::vector<std::string> n = symbols();
    for (std::string& x : n)
        if (x != "softening") x += "_Pa";
    return n;
}

std::vector<double> ParameterSpace::lower() const {
    std::vector<double> v(3, std::log(strength_min));
    if (fit_modulus) v.push_back(std::log(modulus_min));
    if (fit_softening) v.push_back(std::log(softening_min));
    return v;
}

std::vector<double> ParameterSpace::upper() const {
    std::vector<double> v(3, std::log(strength_max));
    if (fit_modulus) v.push_back(std::log(modulus_max));
    if (fit_softening) v.push_back(std::log(softening_max));
    return v;
}

nlohmann::json parameters_json(const ParameterSpace& space, const std::vector<double>& params) {
    const std::vector<std::string> n = space.names();
    if (params.size() != n.size())
        throw std::invalid_argument("parameters_json: " + std::to_string(params.size()) + " values for " +
                                    std::to_string(n.size()) + " parameters");
    nlohmann::json j = nlohmann::json::object();
    for (std::size_t k = 0; k < n.size(); ++k) j[n[k]] = params[k];
    return j;
}

ParameterSpace parameter_layout(const nlohmann::json& parameters, const std::string& where) {
    if (!parameters.is_object()) throw std::invalid_argument(where + ": must be an object of parameters");
    ParameterSpace s;
    s.fit_modulus = parameters.contains("E_Pa");
    s.fit_softening = parameters.contains("softening");
    const std::vector<std::string> n = s.names();
    for (const auto& item : parameters.items())
        if (std::find(n.begin(), n.end(), item.key()) == n.end())
            throw std::invalid_argument(where + "/" + item.key() + ": not a calibrated parameter (known: S_C_Pa, S_T_Pa, S_S_Pa, E_Pa, softening)");
    return s;
}

std::vector<double> parameters_from_json(const nlohmann::json& parameters, const ParameterSpace& layout,
                                         const std::string& where) {
    std::vector<double> v;
    for (const std::string& n : layout.names()) {
        if (!parameters.contains(n))
            throw std::invalid_argument(where + "/" + n + ": missing (" + std::to_string(layout.size()) +
                                        " parameters expected, as /calibration/fit_modulus and fit_softening say)");
        const nlohmann::json& x = parameters.at(n);
        if (!x.is_number() || !(x.get<double>() > 0) || !std::isfinite(x.get<double>()))
            throw std::invalid_argument(where + "/" + n + ": must be a number > 0 (got " + x.dump() + ")");
        v.push_back(x.get<double>());
    }
    if (parameters.size() != v.size())
        throw std::invalid_argument(where + ": holds " + std::to_string(parameters.size()) + " parameters but the configuration fits " +
                                    std::to_string(v.size()) + " (/calibration/fit_modulus, fit_softening)");
    return v;
}

void validate(const OptimiserOptions& o) {
    for (const auto& [field, name] : {std::pair{"calibration.global_algorithm", o.global_algorithm},
                                      std::pair{"calibration.local_algorithm", o.local_algorithm}}) {
        if (name.empty()) continue;
        if (nlopt_algorithm_from_string(name.c_str()) < 0)
            throw std::invalid_argument(std::string(field) + " must be an NLopt algorithm name such as GN_DIRECT_L or LN_SBPLX (got '" + name + "')");
    }
    if (o.global_algorithm.empty() && o.local_algorithm.empty())
        throw std::invalid_argument("calibration: at least one of global_algorithm, local_algorithm must be set");
    require_at_least("calibration.global_evaluations", o.global_evaluations, 0);
    require_at_least("calibration.local_evaluations", o.local_evaluations, 0);
    require_positive("calibration.xtol_rel", o.xtol_rel);
    require_at_least("calibration.ftol_rel", o.ftol_rel, 0.0);
}

void align_protocols(LabSetup& lab, const MeasuredSet& meas) {
    auto max_loading_x = [](const MeasuredCurve& c) {
        double m = 0;
        for (std::size_t k = 0; k < c.x.size(); ++k)
            if (c.branch.empty() || c.branch[k] == 0) m = std::max(m, c.x[k]);
        return m;
    };
    if (meas.bending) lab.bending.end_displacement = max_loading_x(*meas.bending);
    if (meas.compression) {
        double m = max_loading_x(*meas.compression);
        if (meas.compression->x_unit == "m") m /= lab.specimen.diameter;
        lab.compression.end_deflection = m;
        lab.compression.unload = std::any_of(meas.compression->branch.begin(), meas.compression->branch.end(),
                                             [](int b) { return b == 1; });
    }
    if (meas.bending)
        lab.bending.unload = std::any_of(meas.bending->branch.begin(), meas.bending->branch.end(), [](int b) { return b == 1; });
}

MaterialSpec material_at(const LabSetup& lab, const std::vector<double>& params, double cov, const ParameterSpace& space) {
    if (params.size() != space.size())
        throw std::invalid_argument("material_at: " + std::to_string(params.size()) + " parameters for a space of " +
                                    std::to_string(space.size()));
    MaterialSpec m = lab.material;
    m.strength.mean_compressive = params[0];
    m.strength.mean_tensile = params[1];
    m.strength.mean_shear = params[2];
    m.strength.cov_compressive = m.strength.cov_tensile = m.strength.cov_shear = cov;
    if (const int k = space.modulus_index(); k >= 0) {
        m.bond.youngs_modulus = params[static_cast<std::size_t>(k)];
        m.particle.youngs_modulus = params[static_cast<std::size_t>(k)];
    }
    if (const int k = space.softening_index(); k >= 0) m.bond.softening = params[static_cast<std::size_t>(k)];
    return m;
}

MaterialSpec material_at(const LabSetup& lab, const std::vector<double>& params, double cov) {
    if (params.size() != 3 && params.size() != 4)
        throw std::invalid_argument("material_at: S_C, S_T, S_S [, E] expected (got " + std::to_string(params.size()) +
                                    " values; with a softening give the ParameterSpace)");
    ParameterSpace s;
    s.fit_modulus = params.size() == 4;
    return material_at(lab, params, cov, s);
}

std::array<int, 3> tests_longest_first(const LabSetup& lab) {
    auto travel_time = [](double travel, double speed, bool unload) { return travel / speed * (unload ? 2 : 1); };
    const double t_bend = travel_time(lab.bending.end_displacement, lab.bending.speed, lab.bending.unload);
    const double t_comp = travel_time(lab.compression.end_deflection * lab.specimen.diameter, lab.compression.speed,
                                      lab.compression.unload);
    if (t_bend >= t_comp) return {0, 1, 2};
    return {1, 0, 2};
}

ModelRuns run_model(const LabSetup& lab, const MaterialSpec& mat, const std::vector<std::uint64_t>& seeds,
                    bool bending, bool compression, bool cutting) {
    ModelRuns out;
    const int ns = static_cast<int>(seeds.size());
    out.bending.resize(bending ? ns : 0);
    out.compression.resize(compression ? ns : 0);
    out.cutting.resize(cutting ? ns : 0);
    // (test, seed index), longest tests first (LPT) so that short runs fill the tail of the dynamic
    // schedule instead of a long bending run starting last. Results are stored by index.
    const bool on[3] = {bending, compression, cutting};
    std::vector<std::pair<int, int>> tasks;
    for (int test : tests_longest_first(lab))
        if (on[test])
            for (int s = 0; s < ns; ++s) tasks.emplace_back(test, s);
    std::vector<std::string> failures(tasks.size());
    std::vector<std::exception_ptr> errors(tasks.size());  // anything else (Cancelled, bad input): rethrown below
    RunOptions opt = lab.run;
    opt.progress = nullptr;
    opt.vtk_dir.clear();
    // Independent simulations in parallel; each one runs single-threaded inside (nested regions are
    // serial), so the result does not depend on the number of threads.
#pragma omp parallel for schedule(dynamic, 1)
    for (std::ptrdiff_t k = 0; k < static_cast<std::ptrdiff_t>(tasks.size()); ++k) {
        const auto [test, s] = tasks[k];
        try {
            if (test == 0) out.bending[s] = run_bending(lab.specimen, mat, lab.bending, seeds[s], opt);
            if (test == 1) out.compression[s] = run_compression(lab.specimen, mat, lab.compression, seeds[s], opt);
            if (test == 2) out.cutting[s] = run_cutting(lab.specimen, mat, lab.cutting, seeds[s], opt);
        } catch (const SimulationBlowUp& e) {
            failures[k] = std::string(test == 0 ? "bending" : test == 1 ? "compression" : "cutting") + " seed " +
                          std::to_string(seeds[s]) + ": " + e.what();
        } catch (...) {
            errors[k] = std::current_exception();
        }
    }
    rethrow_task_errors(errors);
    for (const std::string& f : failures)
        if (!f.empty()) out.failure += (out.failure.empty() ? "" : "; ") + f;
    return out;
}

Curve to_curve(const TestRun& run) {
    Curve c;
    for (const CurveSample& s : run.curve) {
        c.x.push_back(s.x);
        c.force.push_back(s.force);
        c.branch.push_back(s.branch);
    }
    return c;
}

Curve measured_curve(const MeasuredCurve& m, double diameter) {
    Curve c;
    c.x = m.x;
    for (double& x : c.x) x = measured_curve_length(m, x, diameter);
    c.force = m.y;
    c.branch = m.branch;
    return c;
}

double measured_curve_length(const MeasuredCurve& m, double length, double diameter) {
    return m.x_unit == "m" && m.test == "compression" ? length / diameter : length;
}

namespace {

void score_curve(const std::vector<TestRun>& runs, const MeasuredCurve& m, double diameter, TestOutcome& out) {
    out.enabled = true;
    const Curve meas = measured_curve(m, diameter);
    std::vector<Curve> sims;
    for (const TestRun& r : runs) sims.push_back(to_curve(r));
    out.mean_force = mean_on_grid(sims, meas);
    Curve mean_curve;
    mean_curve.x = meas.x;
    mean_curve.force = out.mean_force;
    mean_curve.branch = meas.branch;
    out.curve = compare_curves(mean_curve, meas);
    out.error = out.curve.nrmse;
}
}  // namespace

Evaluation score(const ModelRuns& runs, const MeasuredSet& meas, const ObjectiveOptions& o) {
    Evaluation e;
    const double D = meas.specimen.diameter_m;
    if (!runs.failure.empty()) {
        e.status = "failed: " + runs.failure;
        e.objective = o.penalty;
        return e;
    }
    double J = 0;
    if (!runs.bending.empty() && meas.bending) {
        score_curve(runs.bending, *meas.bending, D, e.bending);
        J += o.weight_bending * e.bending.error * e.bending.error;
    }
    if (!runs.compression.empty() && meas.compression) {
        score_curve(runs.compression, *meas.compression, D, e.compression);
        J += o.weight_compression * e.compression.error * e.compression.error;
    }
    if (!runs.cutting.empty() && meas.cutting_work) {
        double sum = 0, sum2 = 0;
        for (const TestRun& r : runs.cutting) sum += r.cutting_work, sum2 += r.cutting_work * r.cutting_work;
        const double n = static_cast<double>(runs.cutting.size());
        e.cutting.enabled = true;
        e.cutting.work_mean = sum / n;
        e.cutting.work_sd = n > 1 ? std::sqrt(std::max(0.0, (sum2 - sum * sum / n) / (n - 1))) : 0.0;
        e.cutting.error = std::abs(e.cutting.work_mean - meas.cutting_work->mean) / meas.cutting_work->sd;
        J += o.weight_cutting * e.cutting.error * e.cutting.error;
    }
    e.objective = J;
    return e;
}

namespace {
nlohmann::json outcome_json(const TestOutcome& t) {
    if (!t.enabled) return nullptr;
    return {{"error", t.error},
            {"nrmse", t.curve.nrmse},
            {"peak_rel", t.curve.peak},
            {"x_at_peak_rel", t.curve.x_at_peak},
            {"area_rel", t.curve.area},
            {"drops", t.curve.drops},
            {"tv_ratio", t.curve.tv_ratio},
            {"work_mean_J", t.work_mean},
            {"work_sd_J", t.work_sd}};
}
TestOutcome outcome_from(const nlohmann::json& j) {
    TestOutcome t;
    if (j.is_null()) return t;
    t.enabled = true;
    t.error = j.at("error");
    t.curve.nrmse = j.at("nrmse");
    t.curve.peak = j.at("peak_rel");
    t.curve.x_at_peak = j.at("x_at_peak_rel");
    t.curve.area = j.at("area_rel");
    t.curve.drops = j.at("drops");
    t.curve.tv_ratio = j.at("tv_ratio");
    t.work_mean = j.at("work_mean_J");
    t.work_sd = j.at("work_sd_J");
    return t;
}
/// Exact key of a parameter vector (bit patterns), for replaying a history.
std::string theta_key(const std::vector<double>& theta) {
    std::ostringstream os;
    for (double v : theta) {
        std::uint64_t bits;
        std::memcpy(&bits, &v, sizeof bits);
        os << std::hex << bits << ':';
    }
    return os.str();
}
}  // namespace

nlohmann::json to_json(const Evaluation& e) {
    return {{"index", e.index},       {"theta", e.theta},         {"params_Pa", e.params},
            {"objective", e.objective}, {"status", e.status},     {"stage", e.stage},
            {"seconds", e.seconds},   {"bending", outcome_json(e.bending)},
            {"compression", outcome_json(e.compression)}, {"cutting", outcome_json(e.cutting)}};
}

Evaluation evaluation_from_json(const nlohmann::json& j) {
    Evaluation e;
    e.index = j.at("index");
    e.theta = j.at("theta").get<std::vector<double>>();
    e.params = j.at("params_Pa").get<std::vector<double>>();
    e.objective = j.at("objective");
    e.status = j.at("status");
    e.stage = j.at("stage");
    e.seconds = j.at("seconds");
    e.bending = outcome_from(j.at("bending"));
    e.compression = outcome_from(j.at("compression"));
    e.cutting = outcome_from(j.at("cutting"));
    return e;
}

std::string fingerprint(const nlohmann::json& j) {
    std::uint64_t h = 14695981039346656037ull;  // FNV-1a offset basis
    for (const unsigned char c : j.dump()) {
        h ^= c;
        h *= 1099511628211ull;  // FNV prime
    }
    char buf[17];
    std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
    return buf;
}

EvaluationLog::EvaluationLog(std::filesystem::path file, bool resume, std::string inputs)
    : file_(std::move(file)), inputs_(std::move(inputs)) {
    if (!resume) {
        std::filesystem::remove(file_);
        return;
    }
    std::error_code ec;
    if (!std::filesystem::exists(file_, ec)) return;
    std::ifstream in(file_, std::ios::binary);
    // an unreadable history taken for an empty one would get every evaluation again
    if (!in) throw std::runtime_error("cannot read the evaluation history " + file_.string());
    read(in, [this](const nlohmann::json&, const Evaluation& e) { cache_[theta_key(e.theta)] = e; });
    in.close();
    // a last line cut by a crash (skipped by read) is ended, so that the next line appended is not glued to it
    end_last_line(file_, "evaluation history");
}

void EvaluationLog::read(std::istream& in, const std::function<void(const nlohmann::json&, const Evaluation&)>& take) {
    std::string line;
    while (std::getline(in, line)) {
        if (line.empty()) continue;
        nlohmann::json j;
        Evaluation e;
        try {  // a line cut by a crash is not valid JSON: ignore it (it is the last one)
            j = nlohmann::json::parse(line);
            e = evaluation_from_json(j);
        } catch (const std::exception&) {
            continue;
        }
        const auto it = j.find("inputs");
        if (!inputs_.empty() && it != j.end() && !(it->is_string() && it->get<std::string>() == inputs_)) {
            ++stale_;  // made with another configuration, data or CoV: run again
            continue;
        }
        if (!inputs_.empty() && it == j.end()) ++unverified_;
        take(j, e);
    }
}

std::size_t EvaluationLog::import(const std::filesystem::path& other) {
    std::ifstream in(other);
    if (!in) throw std::runtime_error("cannot read the evaluation history " + other.string());
    std::size_t n = 0;
    read(in, [&](const nlohmann::json& j, const Evaluation& e) {
        if (cache_.count(theta_key(e.theta))) return;
        write_line(j, e);  // as it was: a line without a fingerprint stays unverified for a later --resume
        ++n;
    });
    return n;
}

void EvaluationLog::append(const Evaluation& e) {
    nlohmann::json j = to_json(e);
    if (!inputs_.empty()) j["inputs"] = inputs_;
    write_line(j, e);
}

void EvaluationLog::write_line(const nlohmann::json& j, const Evaluation& e) {
    append_line_synced(file_, j.dump(), "evaluation history");  // a part-written line is cut off again
    cache_[theta_key(e.theta)] = e;
}

std::optional<Evaluation> EvaluationLog::lookup(const std::vector<double>& theta) const {
    const auto it = cache_.find(theta_key(theta));
    if (it == cache_.end()) return std::nullopt;
    return it->second;
}

CalibrationResult calibrate(const LabSetup& lab_in, const MeasuredSet& meas, const CalibrationOptions& opt,
                            EvaluationLog* log) {
    require_closed_interval("calibration.cov", opt.cov, 0.0, 1.0);
    validate(opt.objective);
    validate(opt.space);
    validate(opt.optimiser);
    LabSetup lab = lab_in;
    align_protocols(lab, meas);
    const MeasuredSet fit = fit_window(meas, opt.objective);
    const auto t0 = std::chrono::steady_clock::now();
    CalibrationResult res;
    const unsigned n = static_cast<unsigned>(opt.space.size());
    const std::vector<double> lo = opt.space.lower(), hi = opt.space.upper();
    bool have_best = false;
    std::string stage;
    const bool bend = meas.bending.has_value(), comp = meas.compression.has_value(), cut = meas.cutting_work.has_value();

    auto objective = [&](const std::vector<double>& theta) -> double {
        Evaluation e;
        if (const auto cached = log ? log->lookup(theta) : std::nullopt) {
            e = *cached;
            e.from_cache = true;
            ++res.replayed;
        } else {
            const auto ts = std::chrono::steady_clock::now();
            std::vector<double> params(theta.size());
            for (std::size_t k = 0; k < theta.size(); ++k) params[k] = std::exp(theta[k]);
            const ModelRuns runs = run_model(lab, material_at(lab, params, opt.cov, opt.space), opt.objective.seeds, bend, comp, cut);
            e = score(runs, fit, opt.objective);
            e.theta = theta;
            e.params = params;
            e.stage = stage;
            e.index = static_cast<int>(res.history.size());
            e.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - ts).count();
            if (log) log->append(e);
            ++res.evaluations;
        }
        res.history.push_back(e);
        if (!have_best || e.objective < res.best.objective) {
            res.best = e;
            have_best = true;
        }
        if (opt.progress) opt.progress(e, res.best, static_cast<int>(res.history.size()));
        return e.objective;
    };

    nlopt::srand(opt.optimiser.nlopt_seed);
    // start point: the configured strengths, clamped into the bounds
    std::vector<double> x(n);
    x[0] = std::log(lab.material.strength.mean_compressive);
    x[1] = std::log(lab.material.strength.mean_tensile);
    x[2] = std::log(lab.material.strength.mean_shear);
    if (const int k = opt.space.modulus_index(); k >= 0) x[static_cast<std::size_t>(k)] = std::log(lab.material.bond.youngs_modulus);
    // a brittle start (s = 0) starts at the lower bound
    if (const int k = opt.space.softening_index(); k >= 0)
        x[static_cast<std::size_t>(k)] = std::log(std::max(lab.material.bond.softening, opt.space.softening_min));
    const std::vector<std::string> symbols = opt.space.symbols();
    for (unsigned k = 0; k < n; ++k) {
        const double c = std::clamp(x[k], lo[k], hi[k]);
        const bool brittle_start = static_cast<int>(k) == opt.space.softening_index() && lab.material.bond.softening == 0;
        if (c != x[k] && !brittle_start) res.start_clamped.push_back(symbols[k]);
        x[k] = c;
        res.start.push_back(std::exp(c));
    }

    auto run_stage = [&](const std::string& name, const std::string& algo, int budget, bool local) {
        if (algo.empty() || budget <= 0) return;
        stage = name;
        nlopt::opt o(algo.c_str(), n);
        o.set_lower_bounds(lo);
        o.set_upper_bounds(hi);
        o.set_maxeval(budget);
        if (local) {
            o.set_xtol_rel(opt.optimiser.xtol_rel);
            o.set_ftol_rel(opt.optimiser.ftol_rel);
            // initial step: a tenth of the log range
            std::vector<double> step(n);
            for (unsigned k = 0; k < n; ++k) step[k] = 0.1 * (hi[k] - lo[k]);
            o.set_initial_step(step);
        }
        struct Ctx {
            decltype(objective)* f;
            const std::atomic<bool>* stop;
            nlopt::opt* o;
        } ctx{&objective, opt.stop, &o};
        o.set_min_objective(
            [](const std::vector<double>& th, std::vector<double>&, void* data) {
                auto* c = static_cast<Ctx*>(data);
                if (c->stop && c->stop->load()) throw nlopt::forced_stop();
                try {
                    return (*c->f)(th);
                } catch (const Cancelled&) {  // cancelled inside the evaluation: it is not logged
                    throw nlopt::forced_stop();
                }
            },
            &ctx);
        double fx = 0;
        try {
            res.nlopt_code = static_cast<int>(o.optimize(x, fx));
        } catch (const nlopt::forced_stop&) {
            res.nlopt_code = static_cast<int>(nlopt::FORCED_STOP);
            res.interrupted = true;
        } catch (const nlopt::roundoff_limited&) {
            res.nlopt_code = static_cast<int>(nlopt::ROUNDOFF_LIMITED);
        }
        res.nlopt_message = nlopt_result_to_string(static_cast<nlopt_result>(res.nlopt_code));
        x = res.best.theta;  // continue from the best point seen so far
    };
    run_stage("global", opt.optimiser.global_algorithm, opt.optimiser.global_evaluations, false);
    if (!res.interrupted) run_stage("local", opt.optimiser.local_algorithm, opt.optimiser.local_evaluations, true);
    if (!have_best) throw Cancelled{};  // cancelled inside the first evaluation: nothing to report or keep
    res.best_material = material_at(lab, res.best.params, opt.cov, opt.space);
    res.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return res;
}

}  // namespace stalk
