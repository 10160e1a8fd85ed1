#include "apps/config.h"

#include "core/validation.h"

#include <algorithm>
#include <fstream>
#include <limits>
#include <set>
#include <sstream>
#include <utility>
#include <vector>

namespace stalk {

using nlohmann::json;

namespace {

std::string what_of(const std::string& file, const std::string& path, const std::string& rule) {
    const std::string f = file.empty() ? "<defaults>" : file;
    if (path.empty()) return f + ": " + rule;
    return f + ": " + path + (rule.compare(0, 1, ":") == 0 ? "" : " ") + rule;
}

/// JSON pointer escaping of one reference token (RFC 6901).
std::string escape_token(const std::string& key) {
    std::string out;
    for (char ch : key) {
        if (ch == '~')
            out += "~0";
        else if (ch == '/')
            out += "~1";
        else
            out += ch;
    }
    return out;
}

std::string type_name(const json& v) {
    switch (v.type()) {
        case json::value_t::null: return "null";
        case json::value_t::boolean: return "a boolean";
        case json::value_t::number_integer:
        case json::value_t::number_unsigned: return "an integer";
        case json::value_t::number_float: return "a number";
        case json::value_t::string: return "a string";
        case json::value_t::array: return "an array";
        case json::value_t::object: return "an object";
        default: return "an unsupported value";
    }
}

/// "(got string "abc")" etc.: the type and a short rendering of the value.
std::string got(const json& v) {
    std::string shown = v.dump();
    if (shown.size() > 40) shown = shown.substr(0, 37) + "...";
    if (v.is_object() || v.is_array() || v.is_null()) return "(got " + type_name(v) + ")";
    return "(got " + type_name(v) + " " + shown + ")";
}

std::size_t edit_distance(const std::string& a, const std::string& b) {
    std::vector<std::size_t> prev(b.size() + 1), cur(b.size() + 1);
    for (std::size_t j = 0; j <= b.size(); ++j) prev[j] = j;
    for (std::size_t i = 1; i <= a.size(); ++i) {
        cur[0] = i;
        for (std::size_t j = 1; j <= b.size(); ++j)
            cur[j] = std::min({prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (a[i - 1] == b[j - 1] ? 0 : 1)});
        std::swap(prev, cur);
    }
    return prev[b.size()];
}

/// One JSON object of the configuration: typed reads of its keys, then a check for unknown keys.
/// An absent object (nullptr) reads as empty: every field keeps its default.
class Section {
   public:
    Section(const json* j, std::string path, const std::string& file) : j_(j), path_(std::move(path)), file_(file) {
        if (j_ && !j_->is_object())
            throw ConfigError(file_, path_.empty() ? "" : path_,
                              (path_.empty() ? "the document must be a JSON object " : "must be an object ") + got(*j_));
    }

    std::string path_of(const std::string& key) const { return path_ + "/" + escape_token(key); }

    void number(const char* key, double& out) {
        if (const json* v = get(key)) {
            if (!v->is_number()) fail(key, "must be a number " + got(*v));
            out = v->get<double>();
        }
    }
    void integer(const char* key, int& out) {
        if (const json* v = get(key)) {
            if (!v->is_number_integer()) fail(key, "must be an integer " + got(*v));
            if (v->is_number_unsigned() ? v->get<std::uint64_t>() > static_cast<std::uint64_t>(std::numeric_limits<int>::max())
                                        : (v->get<std::int64_t>() < std::numeric_limits<int>::min() ||
                                           v->get<std::int64_t>() > std::numeric_limits<int>::max()))
                fail(key, "must fit a 32-bit integer " + got(*v));
            out = v->get<int>();
        }
    }
    void unsigned64(const char* key, std::uint64_t& out) {
        if (const json* v = get(key)) {
            if (!v->is_number_integer()) fail(key, "must be a non-negative integer " + got(*v));
            if (!v->is_number_unsigned() && v->get<std::int64_t>() < 0) fail(key, "must be >= 0 " + got(*v));
            out = v->get<std::uint64_t>();
        }
    }
    void boolean(const char* key, bool& out) {
        if (const json* v = get(key)) {
            if (!v->is_boolean()) fail(key, "must be true or false " + got(*v));
            out = v->get<bool>();
        }
    }
    void string(const char* key, std::string& out) {
        if (const json* v = get(key)) {
            if (!v->is_string()) fail(key, "must be a string " + got(*v));
            out = v->get<std::string>();
        }
    }
    void numbers(const char* key, std::vector<double>& out) {
        if (const json* v = get(key)) {
            if (!v->is_array()) fail(key, "must be an array of numbers " + got(*v));
            out.clear();
            for (const json& e : *v) {
                if (!e.is_number()) fail(key, "must hold only numbers " + got(e));
                out.push_back(e.get<double>());
            }
        }
    }
    void strings(const char* key, std::vector<std::string>& out) {
        if (const json* v = get(key)) {
            if (!v->is_array()) fail(key, "must be an array of strings " + got(*v));
            out.clear();
            for (const json& e : *v) {
                if (!e.is_string()) fail(key, "must hold only strings " + got(e));
                out.push_back(e.get<std::string>());
            }
        }
    }
    void unsigned_list(const char* key, std::vector<std::uint64_t>& out) {
        if (const json* v = get(key)) {
            if (!v->is_array()) fail(key, "must be an array of non-negative integers " + got(*v));
            out.clear();
            for (const json& e : *v) {
                if (!e.is_number_integer() || (!e.is_number_unsigned() && e.get<std::int64_t>() < 0))
                    fail(key, "must hold only non-negative integers " + got(e));
                out.push_back(e.get<std::uint64_t>());
            }
        }
    }
    /// A string naming one of `names`; `parse` is the core from_string function.
    template <class E, class Parse>
    void choice(const char* key, E& out, const std::vector<std::string>& names, Parse parse) {
        std::string s;
        string(key, s);
        if (s.empty() && !has(key)) return;
        if (std::find(names.begin(), names.end(), s) == names.end()) {
            std::string list;
            for (const std::string& n : names) list += (list.empty() ? "" : ", ") + n;
            fail(key, "must be one of " + list + " (got \"" + s + "\")");
        }
        out = parse(s);
    }
    bool has(const char* key) const { return j_ && j_->contains(key); }
    Section object(const char* key) {
        const json* v = get(key);
        return Section(v, path_of(key), file_);
    }
    /// Unknown keys are errors (with the closest known key as a hint).
    void finish() const {
        if (!j_) return;
        for (auto it = j_->begin(); it != j_->end(); ++it) {
            if (std::find(known_.begin(), known_.end(), it.key()) != known_.end()) continue;
            std::string best;
            std::size_t best_d = std::numeric_limits<std::size_t>::max();
            std::string list;
            for (const std::string& k : known_) {
                list += (list.empty() ? "" : ", ") + k;
                const std::size_t d = edit_distance(it.key(), k);
                if (d < best_d) best_d = d, best = k;
            }
            std::string rule = "is not a known key";
            if (!best.empty() && best_d <= std::max<std::size_t>(2, best.size() / 3))
                rule += " (did you mean \"" + best + "\"?)";
            rule += "; known keys here: " + list;
            throw ConfigError(file_, path_of(it.key()), rule);
        }
    }

   private:
    const json* get(const char* key) {
        known_.emplace_back(key);
        if (!j_) return nullptr;
        const auto it = j_->find(key);
        return it == j_->end() ? nullptr : &*it;
    }
    [[noreturn]] void fail(const char* key, const std::string& rule) const {
        throw ConfigError(file_, path_of(key), rule);
    }
    const json* j_;
    std::string path_;
    const std::string& file_;
    std::vector<std::string> known_;
};

void read_contact(Section s, ContactMaterial& m) {
    s.number("youngs_modulus_Pa", m.youngs_modulus);
    s.number("poisson", m.poisson);
    s.number("restitution", m.restitution);
    s.number("friction", m.friction);
    s.number("rolling_friction", m.rolling_friction);
    s.finish();
}

json contact_json(const ContactMaterial& m) {
    return {{"youngs_modulus_Pa", m.youngs_modulus},
            {"poisson", m.poisson},
            {"restitution", m.restitution},
            {"friction", m.friction},
            {"rolling_friction", m.rolling_friction}};
}

}  // namespace

namespace {

/// Checks duplicate keys while parsing (nlohmann would silently keep the last one).
struct DuplicateKeyCheck {
    struct Frame {
        bool array = false;
        std::size_t index = 0;
        std::set<std::string> keys;
        std::string token;  ///< key (object) or index (array) of the current element
    };
    std::vector<Frame> stack;
    std::string file;

    std::string path() const {
        std::string p;
        for (const Frame& f : stack) p += "/" + escape_token(f.token);
        return p;
    }
    void element_in_array() {
        if (!stack.empty() && stack.back().array) stack.back().token = std::to_string(stack.back().index++);
    }
    bool operator()(int /*depth*/, json::parse_event_t ev, json& parsed) {
        switch (ev) {
            case json::parse_event_t::object_start:
            case json::parse_event_t::array_start:
                element_in_array();
                stack.push_back(Frame{ev == json::parse_event_t::array_start, 0, {}, {}});
                break;
            case json::parse_event_t::object_end:
            case json::parse_event_t::array_end:
                if (!stack.empty()) stack.pop_back();
                break;
            case json::parse_event_t::key: {
                Frame& f = stack.back();
                const std::string k = parsed.get<std::string>();
                f.token = k;
                if (!f.keys.insert(k).second) throw ConfigError(file, path(), "is given more than once");
                break;
            }
            case json::parse_event_t::value: element_in_array(); break;
        }
        return true;
    }
};

}  // namespace

ConfigError::ConfigError(std::string file_, std::string path_, std::string rule_)
    : std::runtime_error(what_of(file_, path_, rule_)),
      file(std::move(file_)),
      path(std::move(path_)),
      rule(std::move(rule_)) {}

void validate_config(const StudyConfig& c, const std::string& file) {
    try {
        validate(c.specimen);
        validate(c.material);
        validate(c.bending, c.specimen.diameter);
        validate(c.compression);
        validate(c.cutting, c.specimen.diameter);
        SimulationOptions so = c.run.simulation;
        so.particle_material = c.material.particle;
        validate(so);
        validate(c.calibration.objective);
        validate(c.calibration.space);
        validate(c.calibration.optimiser);
        validate(c.diagnosis);
        if (c.covs.empty()) throw std::invalid_argument("calibration.covs must hold at least one CoV (got none)");
        for (double v : c.covs)
            if (!(v >= 0 && v <= 1)) throw std::invalid_argument("calibration.covs must hold CoVs in [0, 1] (got " + format_value(v) + ")");
    } catch (const std::invalid_argument& e) {
        throw config_error_from_core(file, e.what(), c);
    }
    if (c.measurements.empty()) throw ConfigError(file, "/measurements", "must not be empty (got \"\")");
}

StudyConfig config_from_json(const json& j, const std::string& file) {
    StudyConfig c;
    c.raw = j;
    if (j.is_null()) {  // no document: defaults
        validate_config(c, file);
        return c;
    }
    Section top(&j, "", file);
    {
        Section s = top.object("specimen");
        SpecimenSpec& p = c.specimen;
        s.number("diameter_m", p.diameter);
        s.number("length_m", p.length);
        s.number("mass_kg", p.mass);
        s.number("moisture", p.moisture);
        s.choice("layout", p.layout, {"ring18", "hexagon18"}, specimen_layout_from_string);
        s.integer("ring_particles", p.ring_particles);
        s.boolean("ring_bonds", p.ring_bonds);
        s.boolean("axial_bonds", p.axial_bonds);
        s.boolean("diagonal_bonds", p.diagonal_bonds);
        s.number("pith_modulus_ratio", p.pith_modulus_ratio);
        s.number("transverse_modulus_ratio", p.transverse_modulus_ratio);
        s.number("transverse_strength_ratio", p.transverse_strength_ratio);
        s.finish();
    }
    {
        Section m = top.object("material");
        {
            Section s = m.object("bond");
            BondMaterial& b = c.material.bond;
            s.number("youngs_modulus_Pa", b.youngs_modulus);
            s.number("poisson", b.poisson);
            s.number("radius_multiplier", b.radius_multiplier);
            s.number("shear_form_factor", b.shear_form_factor);
            s.number("damping_ratio", b.damping_ratio);
            s.choice("tension_criterion", b.tension_criterion, {"outer_fibre", "reference_minus"},
                     tension_criterion_from_string);
            s.number("softening", b.softening);
            s.finish();
        }
        {
            Section s = m.object("strength");
            StrengthSpec& st = c.material.strength;
            s.number("mean_compressive_Pa", st.mean_compressive);
            s.number("mean_tensile_Pa", st.mean_tensile);
            s.number("mean_shear_Pa", st.mean_shear);
            double cov = -1;
            if (s.has("cov")) {
                s.number("cov", cov);
                st.cov_compressive = st.cov_tensile = st.cov_shear = cov;
            } else {
                s.number("cov", cov);  // registers the key as known
            }
            s.number("cov_compressive", st.cov_compressive);
            s.number("cov_tensile", st.cov_tensile);
            s.number("cov_shear", st.cov_shear);
            s.choice("distribution", st.distribution, {"normal", "weibull"}, strength_distribution_from_string);
            s.choice("nonpositive", st.nonpositive, {"broken_from_start", "resample", "clip"},
                     nonpositive_rule_from_string);
            s.number("clip_fraction", st.clip_fraction);
            s.finish();
        }
        read_contact(m.object("particle"), c.material.particle);
        read_contact(m.object("tool"), c.material.tool);
        m.finish();
    }
    {
        Section t = top.object("tests");
        {
            Section s = t.object("bending");
            BendingProtocol& p = c.bending;
            s.number("span_m", p.span);
            s.number("support_radius_m", p.support_radius);
            s.number("anvil_radius_m", p.anvil_radius);
            s.number("speed_m_per_s", p.speed);
            s.number("end_displacement_m", p.end_displacement);
            s.boolean("unload", p.unload);
            s.number("sample_every_m", p.sample_every);
            s.number("machine_compliance_m_per_N", p.machine_compliance);
            s.number("seating_offset_m", p.seating_offset);
            s.number("gravity_m_per_s2", p.gravity);
            s.number("time_step_fraction", p.time_step_fraction);
            s.finish();
        }
        {
            Section s = t.object("compression");
            CompressionProtocol& p = c.compression;
            s.number("end_deflection", p.end_deflection);
            s.number("speed_m_per_s", p.speed);
            s.boolean("unload", p.unload);
            s.number("sample_every", p.sample_every);
            s.number("machine_compliance_m_per_N", p.machine_compliance);
            s.number("seating_offset_m", p.seating_offset);
            s.number("gravity_m_per_s2", p.gravity);
            s.finish();
        }
        {
            Section s = t.object("cutting");
            CuttingProtocol& p = c.cutting;
            s.number("pendulum_mass_kg", p.pendulum_mass);
            s.number("arm_length_m", p.arm_length);
            s.number("pendulum_inertia_kgm2", p.pendulum_inertia);
            s.number("release_angle_deg", p.release_angle_deg);
            s.number("knife_thickness_m", p.knife_thickness);
            s.number("knife_height_m", p.knife_height);
            s.number("knife_half_length_m", p.knife_half_length);
            s.number("support_span_m", p.support_span);
            s.number("support_radius_m", p.support_radius);
            s.number("max_time_s", p.max_time);
            s.number("sample_every_s", p.sample_every);
            s.number("local_damping", p.local_damping);
            s.number("viscous_damping", p.viscous_damping);
            s.number("time_step_fraction", p.time_step_fraction);
            s.finish();
        }
        t.finish();
    }
    {
        Section s = top.object("simulation");
        SimulationOptions& o = c.run.simulation;
        s.number("time_step_s", o.time_step);
        s.number("time_step_fraction", o.time_step_fraction);
        s.number("local_damping", o.local_damping);
        s.number("viscous_damping", o.viscous_damping);
        s.number("neighbour_skin_m", o.neighbour_skin);
        s.number("runaway_factor", o.runaway_factor);
        s.finish();
    }
    {
        Section s = top.object("calibration");
        CalibrationOptions& o = c.calibration;
        s.numbers("covs", c.covs);
        s.unsigned_list("seeds", o.objective.seeds);
        {
            Section w = s.object("weights");
            w.number("bending", o.objective.weight_bending);
            w.number("compression", o.objective.weight_compression);
            w.number("cutting", o.objective.weight_cutting);
            w.finish();
        }
        s.number("penalty", o.objective.penalty);
        s.number("compression_max_deflection", o.objective.compression_max_deflection);
        s.number("strength_min_Pa", o.space.strength_min);
        s.number("strength_max_Pa", o.space.strength_max);
        s.boolean("fit_modulus", o.space.fit_modulus);
        s.number("modulus_min_Pa", o.space.modulus_min);
        s.number("modulus_max_Pa", o.space.modulus_max);
        s.boolean("fit_softening", o.space.fit_softening);
        s.number("softening_min", o.space.softening_min);
        s.number("softening_max", o.space.softening_max);
        s.string("global_algorithm", o.optimiser.global_algorithm);
        s.integer("global_evaluations", o.optimiser.global_evaluations);
        s.string("local_algorithm", o.optimiser.local_algorithm);
        s.integer("local_evaluations", o.optimiser.local_evaluations);
        s.number("xtol_rel", o.optimiser.xtol_rel);
        s.number("ftol_rel", o.optimiser.ftol_rel);
        s.unsigned64("nlopt_seed", o.optimiser.nlopt_seed);
        s.finish();
    }
    {
        Section s = top.object("diagnosis");
        DiagnoseOptions& o = c.diagnosis;
        s.unsigned_list("seeds", o.seeds);
        s.integer("noise_members", o.noise_members);
        s.unsigned64("noise_base_seed", o.noise_base_seed);
        s.number("alpha", o.alpha);
        s.strings("candidates", o.candidates);
        s.integer("max_effects", o.max_effects);
        s.integer("refit_iterations", o.refit_iterations);
        s.number("theta_step", o.theta_step);
        s.boolean("polish", o.polish);
        s.number("polish_tolerance", o.polish_tolerance);
        s.boolean("continue_on_structure", o.continue_on_structure);
        s.boolean("holdout", o.holdout);
        s.integer("fallback_candidates", o.fallback_candidates);
        s.number("min_error_gain", o.min_error_gain);
        s.integer("cutting_seeds", o.cutting_seeds);
        s.integer("profile_points", o.profile_points);
        s.integer("profile_candidates", o.profile_candidates);
        s.integer("profile_expand", o.profile_expand);
        s.number("profile_neighbour_correlation", o.profile_neighbour_correlation);
        s.number("noise_floor", o.noise_floor);
        s.integer("mc_draws", o.mc_draws);
        s.unsigned64("mc_seed", o.mc_seed);
        s.finish();
    }
    top.unsigned64("seed", c.seed);
    top.string("measurements", c.measurements);
    top.finish();
    c.run.simulation.particle_material = c.material.particle;
    validate_config(c, file);
    return c;
}

LabSetup lab_setup(const StudyConfig& c) {
    LabSetup lab;
    lab.specimen = c.specimen;
    lab.material = c.material;
    lab.bending = c.bending;
    lab.compression = c.compression;
    lab.cutting = c.cutting;
    lab.run = c.run;
    return lab;
}

StudyConfig load_config(const std::filesystem::path& file) {
    if (file.empty()) return config_from_json(json(), "");
    const std::string label = file.string();
    std::error_code ec;
    if (!std::filesystem::exists(file, ec)) throw ConfigError(label, "", "cannot open file (it does not exist)");
    if (std::filesystem::is_directory(file, ec)) throw ConfigError(label, "", "cannot open file (it is a directory)");
    std::ifstream in(file, std::ios::binary);
    if (!in) throw ConfigError(label, "", "cannot open file");
    std::ostringstream text;
    text << in.rdbuf();
    if (in.bad()) throw ConfigError(label, "", "cannot read file");
    json j;
    try {
        DuplicateKeyCheck dup;
        dup.file = label;
        j = json::parse(text.str(), std::ref(dup));
    } catch (const json::parse_error& e) {
        // e.what(): "[json.exception.parse_error.101] parse error at line 3, column 5: syntax error ..."
        std::string w = e.what();
        const std::size_t p = w.find("parse error");
        throw ConfigError(label, "", "is not valid JSON: " + (p == std::string::npos ? w : w.substr(p)));
    }
    return config_from_json(j, label);
}

json to_json(const StudyConfig& c) {
    const SpecimenSpec& sp = c.specimen;
    const MaterialSpec& m = c.material;
    const StrengthSpec& st = m.strength;
    const SimulationOptions& o = c.run.simulation;
    json j;
    j["specimen"] = {{"diameter_m", sp.diameter},
                     {"length_m", sp.length},
                     {"mass_kg", sp.mass},
                     {"moisture", sp.moisture},
                     {"layout", to_string(sp.layout)},
                     {"ring_particles", sp.ring_particles},
                     {"ring_bonds", sp.ring_bonds},
                     {"axial_bonds", sp.axial_bonds},
                     {"diagonal_bonds", sp.diagonal_bonds},
                     {"pith_modulus_ratio", sp.pith_modulus_ratio},
                     {"transverse_modulus_ratio", sp.transverse_modulus_ratio},
                     {"transverse_strength_ratio", sp.transverse_strength_ratio}};
    j["material"]["bond"] = {{"youngs_modulus_Pa", m.bond.youngs_modulus},
                             {"poisson", m.bond.poisson},
                             {"radius_multiplier", m.bond.radius_multiplier},
                             {"shear_form_factor", m.bond.shear_form_factor},
                             {"damping_ratio", m.bond.damping_ratio},
                             {"tension_criterion", to_string(m.bond.tension_criterion)},
                             {"softening", m.bond.softening}};
    j["material"]["strength"] = {{"mean_compressive_Pa", st.mean_compressive},
                                 {"mean_tensile_Pa", st.mean_tensile},
                                 {"mean_shear_Pa", st.mean_shear},
                                 {"cov_compressive", st.cov_compressive},
                                 {"cov_tensile", st.cov_tensile},
                                 {"cov_shear", st.cov_shear},
                                 {"distribution", to_string(st.distribution)},
                                 {"nonpositive", to_string(st.nonpositive)},
                                 {"clip_fraction", st.clip_fraction}};
    j["material"]["particle"] = contact_json(m.particle);
    j["material"]["tool"] = contact_json(m.tool);
    const BendingProtocol& b = c.bending;
    j["tests"]["bending"] = {{"span_m", b.span},
                             {"support_radius_m", b.support_radius},
                             {"anvil_radius_m", b.anvil_radius},
                             {"speed_m_per_s", b.speed},
                             {"end_displacement_m", b.end_displacement},
                             {"unload", b.unload},
                             {"sample_every_m", b.sample_every},
                             {"machine_compliance_m_per_N", b.machine_compliance},
                             {"seating_offset_m", b.seating_offset},
                             {"time_step_fraction", b.time_step_fraction},
                             {"gravity_m_per_s2", b.gravity}};
    const CompressionProtocol& cp = c.compression;
    j["tests"]["compression"] = {{"end_deflection", cp.end_deflection},
                                 {"speed_m_per_s", cp.speed},
                                 {"unload", cp.unload},
                                 {"sample_every", cp.sample_every},
                                 {"machine_compliance_m_per_N", cp.machine_compliance},
                                 {"seating_offset_m", cp.seating_offset},
                                 {"gravity_m_per_s2", cp.gravity}};
    const CuttingProtocol& cu = c.cutting;
    j["tests"]["cutting"] = {{"pendulum_mass_kg", cu.pendulum_mass},
                             {"arm_length_m", cu.arm_length},
                             {"pendulum_inertia_kgm2", cu.pendulum_inertia},
                             {"release_angle_deg", cu.release_angle_deg},
                             {"knife_thickness_m", cu.knife_thickness},
                             {"knife_height_m", cu.knife_height},
                             {"knife_half_length_m", cu.knife_half_length},
                             {"support_span_m", cu.support_span},
                             {"support_radius_m", cu.support_radius},
                             {"max_time_s", cu.max_time},
                             {"sample_every_s", cu.sample_every},
                             {"local_damping", cu.local_damping},
                             {"viscous_damping", cu.viscous_damping},
                             {"time_step_fraction", cu.time_step_fraction}};
    j["simulation"] = {{"time_step_s", o.time_step},
                       {"time_step_fraction", o.time_step_fraction},
                       {"local_damping", o.local_damping},
                       {"viscous_damping", o.viscous_damping},
                       {"neighbour_skin_m", o.neighbour_skin},
                       {"runaway_factor", o.runaway_factor}};
    const CalibrationOptions& ca = c.calibration;
    j["calibration"] = {{"covs", c.covs},
                        {"seeds", ca.objective.seeds},
                        {"weights", {{"bending", ca.objective.weight_bending},
                                     {"compression", ca.objective.weight_compression},
                                     {"cutting", ca.objective.weight_cutting}}},
                        {"penalty", ca.objective.penalty},
                        {"compression_max_deflection", ca.objective.compression_max_deflection},
                        {"strength_min_Pa", ca.space.strength_min},
                        {"strength_max_Pa", ca.space.strength_max},
                        {"fit_modulus", ca.space.fit_modulus},
                        {"modulus_min_Pa", ca.space.modulus_min},
                        {"modulus_max_Pa", ca.space.modulus_max},
                        {"fit_softening", ca.space.fit_softening},
                        {"softening_min", ca.space.softening_min},
                        {"softening_max", ca.space.softening_max},
                        {"global_algorithm", ca.optimiser.global_algorithm},
                        {"global_evaluations", ca.optimiser.global_evaluations},
                        {"local_algorithm", ca.optimiser.local_algorithm},
                        {"local_evaluations", ca.optimiser.local_evaluations},
                        {"xtol_rel", ca.optimiser.xtol_rel},
                        {"ftol_rel", ca.optimiser.ftol_rel},
                        {"nlopt_seed", ca.optimiser.nlopt_seed}};
    j["diagnosis"] = to_json(c.diagnosis);
    j["seed"] = c.seed;
    j["measurements"] = c.measurements;
    return j;
}

}  // namespace stalk
