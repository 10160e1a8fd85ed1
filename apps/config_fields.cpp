// The map from the core's field names (the first word of every core validate() message) to the
// configuration's JSON pointers, and the translation of a core message into a ConfigError.
#include "apps/config.h"

#include <string>
#include <utility>
#include <vector>

namespace stalk {

using nlohmann::json;

/// Core field name -> JSON pointer. Core validate() messages start with the field name.
const std::vector<std::pair<std::string, std::string>>& core_field_table() {
    static const std::vector<std::pair<std::string, std::string>> table = [] {
        std::vector<std::pair<std::string, std::string>> t = {
            {"specimen", "/specimen"},
            {"specimen.diameter", "/specimen/diameter_m"},
            {"specimen.length", "/specimen/length_m"},
            {"specimen.mass", "/specimen/mass_kg"},
            {"specimen.moisture", "/specimen/moisture"},
            {"specimen.layout", "/specimen/layout"},
            {"specimen.ring_particles", "/specimen/ring_particles"},
            {"specimen.pith_modulus_ratio", "/specimen/pith_modulus_ratio"},
            {"specimen.transverse_modulus_ratio", "/specimen/transverse_modulus_ratio"},
            {"specimen.transverse_strength_ratio", "/specimen/transverse_strength_ratio"},
            {"material.bond.youngs_modulus", "/material/bond/youngs_modulus_Pa"},
            {"material.bond.poisson", "/material/bond/poisson"},
            {"material.bond.radius_multiplier", "/material/bond/radius_multiplier"},
            {"material.bond.shear_form_factor", "/material/bond/shear_form_factor"},
            {"material.bond.damping_ratio", "/material/bond/damping_ratio"},
            {"material.bond.tension_criterion", "/material/bond/tension_criterion"},
            {"material.bond.softening", "/material/bond/softening"},
            {"strength.mean_compressive", "/material/strength/mean_compressive_Pa"},
            {"strength.mean_tensile", "/material/strength/mean_tensile_Pa"},
            {"strength.mean_shear", "/material/strength/mean_shear_Pa"},
            {"strength.cov_compressive", "/material/strength/cov_compressive"},
            {"strength.cov_tensile", "/material/strength/cov_tensile"},
            {"strength.cov_shear", "/material/strength/cov_shear"},
            {"strength.clip_fraction", "/material/strength/clip_fraction"},
            {"strength.distribution", "/material/strength/distribution"},
            {"strength.nonpositive", "/material/strength/nonpositive"},
            {"tests.bending.span", "/tests/bending/span_m"},
            {"tests.bending.support_radius", "/tests/bending/support_radius_m"},
            {"tests.bending.anvil_radius", "/tests/bending/anvil_radius_m"},
            {"tests.bending.speed", "/tests/bending/speed_m_per_s"},
            {"tests.bending.end_displacement", "/tests/bending/end_displacement_m"},
            {"tests.bending.sample_every", "/tests/bending/sample_every_m"},
            {"tests.bending.machine_compliance", "/tests/bending/machine_compliance_m_per_N"},
            {"tests.bending.seating_offset", "/tests/bending/seating_offset_m"},
            {"tests.bending.gravity", "/tests/bending/gravity_m_per_s2"},
            {"tests.compression.end_deflection", "/tests/compression/end_deflection"},
            {"tests.compression.speed", "/tests/compression/speed_m_per_s"},
            {"tests.compression.sample_every", "/tests/compression/sample_every"},
            {"tests.compression.machine_compliance", "/tests/compression/machine_compliance_m_per_N"},
            {"tests.compression.seating_offset", "/tests/compression/seating_offset_m"},
            {"tests.compression.gravity", "/tests/compression/gravity_m_per_s2"},
            {"calibration.seeds", "/calibration/seeds"},
            {"calibration.covs", "/calibration/covs"},
            {"calibration.weights.bending", "/calibration/weights/bending"},
            {"calibration.weights.compression", "/calibration/weights/compression"},
            {"calibration.weights.cutting", "/calibration/weights/cutting"},
            {"calibration.penalty", "/calibration/penalty"},
            {"calibration.compression_max_deflection", "/calibration/compression_max_deflection"},
            {"calibration.strength_min_Pa", "/calibration/strength_min_Pa"},
            {"calibration.strength_max_Pa", "/calibration/strength_max_Pa"},
            {"calibration.modulus_min_Pa", "/calibration/modulus_min_Pa"},
            {"calibration.modulus_max_Pa", "/calibration/modulus_max_Pa"},
            {"calibration.softening_min", "/calibration/softening_min"},
            {"calibration.softening_max", "/calibration/softening_max"},
            {"calibration.global_algorithm", "/calibration/global_algorithm"},
            {"calibration.local_algorithm", "/calibration/local_algorithm"},
            {"calibration.global_evaluations", "/calibration/global_evaluations"},
            {"calibration.local_evaluations", "/calibration/local_evaluations"},
            {"calibration.xtol_rel", "/calibration/xtol_rel"},
            {"calibration.ftol_rel", "/calibration/ftol_rel"},
            {"diagnosis.seeds", "/diagnosis/seeds"},
            {"diagnosis.noise_members", "/diagnosis/noise_members"},
            {"diagnosis.alpha", "/diagnosis/alpha"},
            {"diagnosis.candidates", "/diagnosis/candidates"},
            {"diagnosis.max_effects", "/diagnosis/max_effects"},
            {"diagnosis.refit_iterations", "/diagnosis/refit_iterations"},
            {"diagnosis.theta_step", "/diagnosis/theta_step"},
            {"diagnosis.polish_tolerance", "/diagnosis/polish_tolerance"},
            {"diagnosis.profile_points", "/diagnosis/profile_points"},
            {"diagnosis.fallback_candidates", "/diagnosis/fallback_candidates"},
            {"diagnosis.min_error_gain", "/diagnosis/min_error_gain"},
            {"diagnosis.cutting_seeds", "/diagnosis/cutting_seeds"},
            {"diagnosis.profile_candidates", "/diagnosis/profile_candidates"},
            {"diagnosis.profile_expand", "/diagnosis/profile_expand"},
            {"diagnosis.profile_neighbour_correlation", "/diagnosis/profile_neighbour_correlation"},
            {"diagnosis.noise_floor", "/diagnosis/noise_floor"},
            {"diagnosis.mc_draws", "/diagnosis/mc_draws"},
            {"tests.cutting.pendulum_mass", "/tests/cutting/pendulum_mass_kg"},
            {"tests.cutting.arm_length", "/tests/cutting/arm_length_m"},
            {"tests.cutting.pendulum_inertia", "/tests/cutting/pendulum_inertia_kgm2"},
            {"tests.cutting.release_angle_deg", "/tests/cutting/release_angle_deg"},
            {"tests.cutting.knife_thickness", "/tests/cutting/knife_thickness_m"},
            {"tests.cutting.knife_height", "/tests/cutting/knife_height_m"},
            {"tests.cutting.knife_half_length", "/tests/cutting/knife_half_length_m"},
            {"tests.cutting.support_span", "/tests/cutting/support_span_m"},
            {"tests.cutting.support_radius", "/tests/cutting/support_radius_m"},
            {"tests.cutting.max_time", "/tests/cutting/max_time_s"},
            {"tests.cutting.sample_every", "/tests/cutting/sample_every_s"},
            {"tests.cutting.local_damping", "/tests/cutting/local_damping"},
            {"tests.cutting.viscous_damping", "/tests/cutting/viscous_damping"},
            {"tests.cutting.time_step_fraction", "/tests/cutting/time_step_fraction"},
            {"tests.bending.time_step_fraction", "/tests/bending/time_step_fraction"},
            {"simulation.time_step", "/simulation/time_step_s"},
            {"simulation.time_step_fraction", "/simulation/time_step_fraction"},
            {"simulation.local_damping", "/simulation/local_damping"},
            {"simulation.viscous_damping", "/simulation/viscous_damping"},
            {"simulation.neighbour_skin", "/simulation/neighbour_skin_m"},
            {"simulation.runaway_factor", "/simulation/runaway_factor"},
        };
        // contact materials: the particle material is also validated as the simulation's
        for (const auto& [core, js] : std::vector<std::pair<std::string, std::string>>{
                 {"youngs_modulus", "youngs_modulus_Pa"},
                 {"poisson", "poisson"},
                 {"restitution", "restitution"},
                 {"friction", "friction"},
                 {"rolling_friction", "rolling_friction"}}) {
            t.emplace_back("material.particle." + core, "/material/particle/" + js);
            t.emplace_back("simulation.particle_material." + core, "/material/particle/" + js);
            t.emplace_back("material.tool." + core, "/material/tool/" + js);
        }
        return t;
    }();
    return table;
}

std::string core_field_to_json_path(const std::string& core_field) {
    for (const auto& [core, js] : core_field_table())
        if (core == core_field) return js;
    return "";
}

ConfigError config_error_from_core(const std::string& file, const std::string& message, const StudyConfig& c) {
    // "<field> must be <rule> (got <v>)" or "<section>: <sentence>"
    const std::size_t sp = message.find(' ');
    if (sp == std::string::npos) return ConfigError(file, "", message);
    std::string field = message.substr(0, sp);
    std::string rule = message.substr(sp + 1);
    if (!field.empty() && field.back() == ':') {
        field.pop_back();
        rule = ": " + rule;
    }
    std::string path = core_field_to_json_path(field);
    if (path.empty()) return ConfigError(file, "", message);
    // a CoV set through the "cov" shorthand is reported there
    static const std::string cov_prefix = "/material/strength/cov_";
    if (path.compare(0, cov_prefix.size(), cov_prefix) == 0) {
        const json* strength = nullptr;
        if (c.raw.is_object() && c.raw.contains("material") && c.raw["material"].is_object() &&
            c.raw["material"].contains("strength"))
            strength = &c.raw["material"]["strength"];
        const std::string key = path.substr(std::string("/material/strength/").size());
        if (strength && strength->is_object() && !strength->contains(key) && strength->contains("cov"))
            path = "/material/strength/cov";
    }
    return ConfigError(file, path, rule);
}

}  // namespace stalk
