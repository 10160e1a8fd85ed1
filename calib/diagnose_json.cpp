// diagnosis.json: the JSON form of a Diagnosis (calib/diagnose.h).
#include "calib/diagnose.h"

#include <cmath>

namespace stalk {

nlohmann::json to_json(const DiagnoseOptions& o) {
    return {{"seeds", o.seeds},
            {"noise_members", o.noise_members},
            {"noise_base_seed", o.noise_base_seed},
            {"alpha", o.alpha},
            {"candidates", o.candidates},
            {"max_effects", o.max_effects},
            {"refit_iterations", o.refit_iterations},
            {"theta_step", o.theta_step},
            {"polish", o.polish},
            {"polish_tolerance", o.polish_tolerance},
            {"continue_on_structure", o.continue_on_structure},
            {"holdout", o.holdout},
            {"fallback_candidates", o.fallback_candidates},
            {"min_error_gain", o.min_error_gain},
            {"cutting_seeds", o.cutting_seeds},
            {"profile_points", o.profile_points},
            {"profile_candidates", o.profile_candidates},
            {"profile_expand", o.profile_expand},
            {"profile_neighbour_correlation", o.profile_neighbour_correlation},
            {"noise_floor", o.noise_floor},
            {"mc_draws", o.mc_draws},
            {"mc_seed", o.mc_seed}};
}


namespace {
nlohmann::json state_json(const FitState& s, const std::vector<std::string>& theta_names) {
    nlohmann::json th = nlohmann::json::object();
    for (std::size_t i = 0; i < s.theta.size(); ++i) {
        th[i < theta_names.size() ? theta_names[i] : "theta" + std::to_string(i)] = s.theta[i];
    }
    nlohmann::json eff = nlohmann::json::array();
    for (std::size_t j = 0; j < s.effects.size(); ++j)
        eff.push_back({{"effect", s.effects[j]}, {"gamma", s.gamma[j]}, {"gamma_se", s.gamma_se[j]}, {"unit", effect_info(s.effects[j]).unit}});
    nlohmann::json errs = nlohmann::json::object();
    for (const TestError& e : s.errors)
        errs[e.test] = {{"error", e.error}, {"error_se", e.error_se}, {"noise_error", e.noise_error}, {"chi2", e.chi2}, {"points", e.points},
                        {"metric", e.test == "cutting" ? "|mean - measured| / measured sd" : "NRMSE of the seed-mean curve"}};
    nlohmann::json res = nlohmann::json::object();
    for (const ResidualStats& r : s.residual_stats) {
        nlohmann::json regions = nlohmann::json::array();
        for (const ResidualRegion& g : r.regions)
            regions.push_back({{"name", g.name}, {"points", g.points}, {"rms_whitened", g.rms_whitened}, {"mean_whitened", g.mean_whitened}});
        // the noise tests' input: the block's innovations when the caller gave them (always in diagnose; equal
        // to the pointwise z when the test's rows are independent), else the pointwise z
        res[r.test] = {{"whitening", r.decorrelated.empty() ? "pointwise" : "test block (innovations)"},
                       {"chi2", r.chi2},                {"chi2_p", r.chi2_p},           {"lag1_autocorrelation", r.lag1_autocorrelation},
                       {"ljung_box_q", r.ljung_box_q},  {"ljung_box_p", r.ljung_box_p}, {"ljung_box_lags", r.ljung_box_lags},
                       {"runs", r.runs},                {"runs_z", r.runs_z},           {"runs_p", r.runs_p},
                       {"structured", r.structured},    {"regions", regions}};
    }
    std::vector<double> parameters;  // exp(theta): the strengths [Pa], then E [Pa] and the softening [-] when fitted
    for (double t : s.theta) parameters.push_back(std::exp(t));
    return {{"theta", th},         {"parameters", parameters}, {"effects", eff},   {"chi2", s.chi2},
            {"rows", s.n},         {"fitted_parameters", s.k}, {"bic", s.bic},     {"aic", s.aic},
            {"errors", errs},      {"total_error", s.total_error()}, {"geometric_error", s.geometric_error()}, {"residual", res}, {"model_mean", s.mean},
            {"model_mean_se", s.mean_se}, {"whitened_residual", s.whitened},
            {"refit", s.refit_iterations < 0 ? nlohmann::json(nullptr)
                                             : nlohmann::json{{"iterations", s.refit_iterations}, {"step", s.refit_step},
                                                              {"stayed_at_start", s.refit_stayed()}, {"status", s.refit_status}}}};
}
}  // namespace

nlohmann::json to_json(const Diagnosis& d) {
    const std::vector<std::string>& names = d.theta_names;  // the model's
    nlohmann::json rounds = nlohmann::json::array();
    for (const DiagnosisRound& r : d.rounds) {
        nlohmann::json cands = nlohmann::json::array();
        for (const CandidateScore& c : r.candidates)
            cands.push_back({{"effect", c.effect}, {"rank", c.rank},       {"score_z", c.z}, {"score_t", c.t},
                             {"dispersion", c.dispersion}, {"dof", c.dof},
                             {"lm", c.lm},         {"p", c.p},             {"p_adjusted", c.p_adjusted},
                             {"unabsorbed", c.unabsorbed}, {"gamma_linear", c.gamma_linear}, {"step", c.step},
                             {"detection_limit", std::isfinite(c.detection_limit) ? nlohmann::json(c.detection_limit) : nlohmann::json()},
                             {"detectable_in_bounds", detectable_in_bounds(c)},
                             {"sensitivity_resolution", std::isfinite(c.resolution) ? nlohmann::json(c.resolution) : nlohmann::json()},
                             {"sensitivity_resolved", c.resolved()},
                             {"unit", effect_info(c.effect).unit}, {"one_sided", effect_info(c.effect).one_sided()},
                             {"sensitivity", c.sensitivity}});
        for (std::size_t i = 0; i < r.candidates.size(); ++i) {
            nlohmann::json corr = nlohmann::json::object();
            for (const auto& [name, v] : r.candidates[i].correlation) corr[name] = v;
            cands[i]["correlation"] = corr;
            if (r.candidates[i].profiled) {
                cands[i]["profile_gamma"] = r.candidates[i].profile_gamma;
                cands[i]["profile_gain"] = r.candidates[i].profile_gain;
                nlohmann::json pc = nlohmann::json::object();
                for (const auto& [name, v] : r.candidates[i].profile_correlation) pc[name] = v;
                cands[i]["profile_correlation"] = pc;
            }
        }
        nlohmann::json jr = {{"round", r.round}, {"attempt", r.attempt},
                             {"before", state_json(r.before, names)}, {"candidates", cands}, {"chosen", r.chosen},
                             {"remainder_p", r.remainder_p}, {"structure_driven", r.structure_driven}};
        if (!r.chosen.empty()) {
            nlohmann::json la = nlohmann::json::array();
            for (const auto& [name, v] : r.chosen_look_alikes) la.push_back({{"effect", name}, {"correlation", v}});
            jr["look_alikes"] = la;
            jr["after"] = state_json(r.after, names);
            if (r.base_refitted_run) {
                jr["base_refitted"] = state_json(r.base_refitted, names);
                jr["reference"] = &r.reference() == &r.base_refitted ? "base_refitted" : "before";
            }
            if (r.holdout_run)
                jr["holdout"] = {{"chi2_reference", r.holdout_failed ? nlohmann::json() : nlohmann::json(r.holdout_chi2_reference)},
                                 {"chi2_after", r.holdout_failed ? nlohmann::json() : nlohmann::json(r.holdout_chi2_after)},
                                 {"delta_bic", r.holdout_failed ? nlohmann::json() : nlohmann::json(r.holdout_delta_bic)},
                                 {"failed", r.holdout_failed}, {"passed", r.holdout_passed}};
            jr["delta_bic"] = r.delta_bic;
            jr["delta_aic"] = r.delta_aic;
            jr["confirmed"] = r.confirmed;
            jr["error_improved"] = r.error_improved;
            jr["error_gain"] = r.error_gain;
            jr["error_gain_required"] = r.error_gain_required;
            jr["size_resolved"] = r.size_resolved;
            jr["split_start"] = r.split_start;
        }
        rounds.push_back(jr);
    }
    nlohmann::json rows = {{"test", d.rows.test},       {"x", d.rows.x},
                           {"branch", d.rows.branch},   {"measured", d.rows.measured},
                           {"measured_sd", d.rows.measured_sd}, {"n_measured", d.rows.n_measured}};
    if (!d.rows.sd_correlation_length.empty()) rows["sd_correlation_length"] = d.rows.sd_correlation_length;
    // what each test's rows are worth as independent evidence under Sigma (effective_rows of its block)
    nlohmann::json eff = nlohmann::json::object();
    for (const std::string t : {"bending", "compression", "cutting"}) {
        const std::vector<std::size_t> idx = d.rows.rows_of(t);
        if (idx.empty() || d.sigma.rows() != static_cast<Eigen::Index>(d.rows.size())) continue;
        eff[t] = {{"rows", idx.size()}, {"effective_rows", effective_rows(d.sigma(idx, idx))}};
        if (const auto it = d.excess_correlation.find(t); it != d.excess_correlation.end())
            eff[t]["excess_correlation_length"] = {
                {"value", std::isfinite(it->second.length) ? nlohmann::json(it->second.length) : nlohmann::json(nullptr)},
                {"unit", t == "compression" ? "1" : "m"}, {"reached", it->second.reached}, {"pairs", it->second.pairs},
                {"from", "specimen files less the model's seed covariance"}};
    }
    std::vector<double> sig;
    for (Eigen::Index i = 0; i < d.sigma.rows(); ++i) sig.push_back(std::sqrt(d.sigma(i, i)));
    rows["sigma"] = sig;
    nlohmann::json lib = nlohmann::json::array();
    for (const EffectInfo& e : effect_library())
        lib.push_back({{"effect", e.name}, {"unit", e.unit}, {"phenomenon", e.phenomenon}, {"acts_on", e.acts_on},
                       {"signature", e.signature}, {"step", e.step}, {"lower", e.lower}, {"upper", e.upper}});
    nlohmann::json polish = nullptr;  // null when /diagnosis/polish is off
    if (d.options.polish)
        polish = {{"accepted", d.polish_accepted},
                  {"chi2", d.polished.chi2},
                  // paired: each test's floor common to the two (FitState::geometric_error)
                  {"geometric_error", d.polished.geometric_error("", &d.calibrated)},
                  {"calibrated_geometric_error", d.calibrated.geometric_error("", &d.polished)},
                  {"state", state_json(d.polished, names)}};
    return {{"options", to_json(d.options)},
            {"polish", polish},
            {"holdout_seeds", d.holdout_seeds},
            {"not_screened_fitted", d.not_screened},
            {"noise", {{"seeds", d.noise_seeds}, {"shrinkage", d.shrinkage},
                       {"model", "Sigma = C (1/n_s + 1/n_m) + E + diag(floor^2), E_ij = sqrt(e_i e_j) exp(-|x_i - x_j| / l) "
                                 "within a test and branch (i = j only when l = 0), e_i = max(0, sd_m^2/n_m - C_ii/n_m)"},
                       {"tests", eff}}},
            {"rows", rows},
            {"calibrated", state_json(d.calibrated, names)},
            {"initial", state_json(d.initial, names)},
            {"rounds", rounds},
            {"final", state_json(d.final, names)},
            {"found", d.found},
            {"conclusion", d.conclusion},
            {"evaluations", d.evaluations},
            {"wall_seconds", d.wall_seconds},
            {"effect_library", lib}};
}

}  // namespace stalk
