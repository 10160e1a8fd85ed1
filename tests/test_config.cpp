// Study configuration (apps/config.h): JSON round trip, defaults, and the error messages for bad
// input (file name, JSON path and rule in every message). No simulation is run here.
#include <catch2/catch.hpp>

#include "apps/config.h"
#include "core/atomic_file.h"
#include "temp_dir.h"

#include <fstream>
#include <string>

#ifndef STALK_TEST_DATA_DIR
#error "STALK_TEST_DATA_DIR must be defined (CMake sets it to <source>/tests/data)"
#endif

namespace fs = std::filesystem;
using Catch::Matchers::Contains;
using nlohmann::json;
using namespace stalk;

namespace {

fs::path fixture(const std::string& name) { return fs::path(STALK_TEST_DATA_DIR) / "configs" / name; }

void write_text(const fs::path& p, const std::string& text) { std::ofstream(p, std::ios::binary) << text; }

/// Loading `file` must throw a ConfigError naming the file, `path` and containing `rule_words`.
void require_config_error(const fs::path& file, const std::string& path, const std::vector<std::string>& rule_words) {
    INFO("file " << file.string());
    try {
        (void)load_config(file);
        FAIL("expected a ConfigError");
    } catch (const ConfigError& e) {
        const std::string what = e.what();
        INFO("what(): " << what);
        CHECK(e.file == file.string());
        CHECK(e.path == path);
        CHECK_THAT(what, Contains(file.string() + ": " + path));
        for (const std::string& w : rule_words) {
            CHECK_THAT(what, Contains(w));
            CHECK_THAT(e.rule, Contains(w));
        }
    }
}

/// A configuration with every field changed from its default (to valid values).
StudyConfig all_changed() {
    StudyConfig c;
    c.specimen.diameter = 0.02;
    c.specimen.length = 0.15;
    c.specimen.mass = 0.04;
    c.specimen.moisture = 0.4;
    c.specimen.layout = SpecimenLayout::Hexagon18;
    c.specimen.ring_particles = 12;
    c.specimen.ring_bonds = false;
    c.specimen.axial_bonds = false;
    c.specimen.diagonal_bonds = true;
    c.specimen.pith_modulus_ratio = 0.06;
    c.specimen.transverse_modulus_ratio = 0.1;
    c.specimen.transverse_strength_ratio = 0.3;
    c.material.bond.youngs_modulus = 2.5e9;
    c.material.bond.poisson = 0.2;
    c.material.bond.radius_multiplier = 0.8;
    c.material.bond.shear_form_factor = 1.2;
    c.material.bond.damping_ratio = 0.05;
    c.material.bond.tension_criterion = TensionCriterion::ReferenceMinus;
    c.material.bond.softening = 0.5;
    c.material.strength.mean_compressive = 1e7;
    c.material.strength.mean_tensile = 2e7;
    c.material.strength.mean_shear = 3e7;
    c.material.strength.cov_compressive = 0.1;
    c.material.strength.cov_tensile = 0.2;
    c.material.strength.cov_shear = 0.3;
    c.material.strength.distribution = StrengthDistribution::Weibull;
    c.material.strength.nonpositive = NonPositiveRule::Clip;
    c.material.strength.clip_fraction = 0.05;
    c.material.particle = ContactMaterial{2e9, 0.25, 0.6, 0.4, 0.02};
    c.material.tool = ContactMaterial{200e9, 0.29, 0.7, 0.2, 0.03};
    c.bending = BendingProtocol{0.09, 0.006, 0.007, 0.3, 0.015, false, 2e-4};
    c.compression = CompressionProtocol{0.5, 0.3, false, 0.01};
    c.bending.machine_compliance = 1e-6;
    c.bending.seating_offset = 2e-4;
    c.bending.gravity = 9.81;
    c.compression.machine_compliance = 2e-6;
    c.compression.seating_offset = 3e-4;
    c.compression.gravity = 9.8;
    c.cutting.pendulum_mass = 4;
    c.cutting.arm_length = 0.45;
    c.cutting.pendulum_inertia = 1.1;
    c.cutting.release_angle_deg = 120;
    c.cutting.knife_thickness = 2e-3;
    c.cutting.knife_height = 0.04;
    c.cutting.knife_half_length = 0.02;
    c.cutting.support_span = 0.07;
    c.cutting.support_radius = 0.004;
    c.cutting.max_time = 0.02;
    c.cutting.sample_every = 1e-5;
    c.cutting.local_damping = 0.2;
    c.cutting.viscous_damping = 3.0;
    c.cutting.time_step_fraction = 0.1;
    c.bending.time_step_fraction = 0.4;
    c.run.simulation.time_step = 1e-7;
    c.run.simulation.time_step_fraction = 0.2;
    c.run.simulation.local_damping = 0.05;
    c.run.simulation.viscous_damping = 1.5;
    c.run.simulation.neighbour_skin = 1e-4;
    c.run.simulation.runaway_factor = 50;
    c.seed = 12345678901234567ULL;
    c.measurements = "measurements/other";
    c.covs = {0.1, 0.3, 0.5, 0.7, 0.9, 0.95};  // same lengths as the defaults: the leaf-by-leaf check below
    CalibrationOptions& k = c.calibration;
    k.objective.seeds = {7, 8, 9};
    k.objective.weight_bending = 2;
    k.objective.weight_compression = 0.5;
    k.objective.weight_cutting = 3;
    k.objective.penalty = 50;
    k.objective.compression_max_deflection = 0.6;
    k.space.strength_min = 2e6;
    k.space.strength_max = 300e6;
    k.space.fit_modulus = true;
    k.space.modulus_min = 0.5e9;
    k.space.modulus_max = 10e9;
    k.space.fit_softening = true;
    k.space.softening_min = 0.5;
    k.space.softening_max = 20;
    k.optimiser.global_algorithm = "GN_CRS2_LM";
    k.optimiser.global_evaluations = 10;
    k.optimiser.local_algorithm = "LN_BOBYQA";
    k.optimiser.local_evaluations = 20;
    k.optimiser.xtol_rel = 1e-2;
    k.optimiser.ftol_rel = 1e-3;
    k.optimiser.nlopt_seed = 99;
    DiagnoseOptions& g = c.diagnosis;
    g.seeds = {4, 5, 6};
    g.noise_members = 9;
    g.noise_base_seed = 77;
    g.alpha = 0.01;
    g.candidates = {"seating", "bond_damping", "softening", "pith", "tool_friction", "gravity", "compliance"};  // rotated
    g.max_effects = 1;
    g.refit_iterations = 3;
    g.theta_step = 0.08;
    g.polish = false;
    g.polish_tolerance = 2.5;
    g.continue_on_structure = false;
    g.holdout = false;
    g.fallback_candidates = 3;  // default 0
    g.min_error_gain = 0.5;     // default 1
    g.cutting_seeds = 4;        // default 1
    g.profile_points = 5;
    g.profile_candidates = 3;
    g.profile_expand = 1;  // default 2
    g.profile_neighbour_correlation = 0.7;
    g.noise_floor = 0.01;
    g.mc_draws = 500;
    g.mc_seed = 3;
    return c;
}

}  // namespace

TEST_CASE("config: defaults and round trip", "[config]") {
    const testing::TempDir tmp("config");
    const fs::path& d = tmp.path;
    SECTION("no file gives the defaults") {
        const StudyConfig c = load_config({});
        CHECK(to_json(c) == to_json(StudyConfig{}));
        CHECK(c.seed == 1);
        CHECK(c.measurements == "measurements/cornstalk");
        CHECK(c.bending.span == BendingProtocol{}.span);
    }
    SECTION("an empty object gives the defaults") {
        write_text(d / "empty.json", "{}");
        CHECK(to_json(load_config(d / "empty.json")) == to_json(StudyConfig{}));
    }
    SECTION("defaults: to_json -> file -> load_config") {
        const json j = to_json(StudyConfig{});
        write_text(d / "c.json", j.dump(2));
        const StudyConfig r = load_config(d / "c.json");
        CHECK(to_json(r) == j);
        CHECK(r.raw == j);
    }
    SECTION("every field changed: to_json -> file -> load_config reproduces it exactly") {
        const StudyConfig c = all_changed();
        const json j = to_json(c);
        CHECK(j != to_json(StudyConfig{}));
        // each leaf differs from the default (so the round trip really covers every field)
        const json def = to_json(StudyConfig{}).flatten(), chg = j.flatten();
        for (auto it = def.begin(); it != def.end(); ++it) {
            INFO(it.key());
            CHECK(chg.at(it.key()) != it.value());
        }
        write_text(d / "c.json", j.dump(2));
        const StudyConfig r = load_config(d / "c.json");
        CHECK(to_json(r) == j);
        CHECK(r.seed == 12345678901234567ULL);
        CHECK(r.material.strength.distribution == StrengthDistribution::Weibull);
        CHECK(r.run.simulation.particle_material.friction == 0.4);  // the simulation uses the particle material
        // a few members read directly (the round trip above compares to_json with itself: a field that
        // to_json and load_config both left out would pass it)
        CHECK(r.cutting.knife_height == 0.04);
        CHECK(r.cutting.release_angle_deg == 120);
        CHECK(r.compression.seating_offset == 3e-4);
        CHECK(r.bending.machine_compliance == 1e-6);
        CHECK(r.calibration.optimiser.local_algorithm == "LN_BOBYQA");
        CHECK(r.calibration.space.fit_modulus);
        CHECK(r.calibration.space.fit_softening);
        CHECK(r.calibration.space.softening_max == 20);
        CHECK(r.calibration.objective.seeds == std::vector<std::uint64_t>{7, 8, 9});
        CHECK(r.diagnosis.noise_members == 9);
        CHECK(r.diagnosis.profile_expand == 1);
        CHECK(r.diagnosis.profile_neighbour_correlation == 0.7);
        CHECK_FALSE(r.diagnosis.holdout);
        CHECK(r.diagnosis.fallback_candidates == 3);
        CHECK(r.diagnosis.min_error_gain == 0.5);
        CHECK(r.diagnosis.cutting_seeds == 4);
        CHECK(r.diagnosis.polish_tolerance == 2.5);
        CHECK(r.diagnosis.candidates.front() == "seating");
        CHECK(r.covs == std::vector<double>{0.1, 0.3, 0.5, 0.7, 0.9, 0.95});
    }
    SECTION("apps/default_config.json is exactly the default written by `stalk config`") {
        const fs::path shipped = fs::path(STALK_TEST_DATA_DIR) / ".." / ".." / "apps" / "default_config.json";
        CHECK(read_file(shipped) == to_json(StudyConfig{}).dump(2) + "\n");
        CHECK(to_json(load_config(shipped)) == to_json(StudyConfig{}));
    }
}

TEST_CASE("config: a partial file keeps the other defaults", "[config]") {
    const StudyConfig c = load_config(fixture("partial.json"));
    CHECK(c.seed == 7);
    CHECK(c.specimen.layout == SpecimenLayout::Hexagon18);
    CHECK(c.specimen.diagonal_bonds);
    CHECK(c.specimen.diameter == SpecimenSpec{}.diameter);
    // "cov" sets all three CoVs, an individual key overrides it
    CHECK(c.material.strength.cov_compressive == 0.5);
    CHECK(c.material.strength.cov_tensile == 0.5);
    CHECK(c.material.strength.cov_shear == 0.25);
    CHECK(c.material.strength.distribution == StrengthDistribution::Weibull);
    CHECK(c.material.bond.tension_criterion == TensionCriterion::ReferenceMinus);
    CHECK(c.material.bond.youngs_modulus == MaterialSpec{}.bond.youngs_modulus);
    CHECK(c.bending.span == 0.08);
    CHECK_FALSE(c.bending.unload);
    CHECK(c.bending.speed == BendingProtocol{}.speed);
    CHECK(c.run.simulation.local_damping == 0.1);
    CHECK(c.run.simulation.time_step_fraction == RunOptions{}.simulation.time_step_fraction);
    // the full form has the three cov_* keys, not the shorthand
    const json j = to_json(c);
    CHECK_FALSE(j["material"]["strength"].contains("cov"));
    CHECK(j["material"]["strength"]["cov_shear"] == 0.25);
}

TEST_CASE("config: bad input names the file, the JSON path and the rule", "[config]") {
    SECTION("unknown keys (typos) are errors, with a hint") {
        require_config_error(fixture("unknown_key.json"), "/tests/bending/spam_m",
                             {"is not a known key", "did you mean \"span_m\"", "known keys here: span_m"});
        require_config_error(fixture("unknown_section.json"), "/materials", {"is not a known key", "\"material\""});
    }
    SECTION("wrong types") {
        require_config_error(fixture("wrong_type.json"), "/tests/bending/span_m",
                             {"must be a number", "(got a string \"0.1\")"});
        require_config_error(fixture("wrong_type_bool.json"), "/specimen/ring_bonds", {"must be true or false"});
        require_config_error(fixture("wrong_type_int.json"), "/specimen/ring_particles",
                             {"must be an integer", "18.5"});
        require_config_error(fixture("negative_seed.json"), "/seed", {"must be >= 0", "-3"});
        require_config_error(fixture("section_not_object.json"), "/tests", {"must be an object", "(got an integer 5)"});
        require_config_error(fixture("not_object.json"), "", {"the document must be a JSON object", "(got an array)"});
    }
    SECTION("values outside the rules of the core validate()") {
        require_config_error(fixture("negative_span.json"), "/tests/bending/span_m", {"must be > 0", "(got -0.1)"});
        require_config_error(fixture("cov_shorthand_out_of_range.json"), "/material/strength/cov",
                             {"must be <= 3", "(got 3.5)"});
        require_config_error(fixture("cov_tensile_negative.json"), "/material/strength/cov_tensile",
                             {"must be >= 0", "(got -0.2)"});
        require_config_error(fixture("bad_restitution.json"), "/material/particle/restitution",
                             {"must be in (0, 1]", "(got 1.5)"});
        require_config_error(fixture("bad_compression_window.json"), "/calibration/compression_max_deflection",
                             {"must be in (0, 1]", "(got 1.5)"});
        require_config_error(fixture("bad_softening_min.json"), "/calibration/softening_min", {"must be > 0", "(got 0)"});
        require_config_error(fixture("bad_time_step_fraction.json"), "/simulation/time_step_fraction",
                             {"must be in (0, 1]", "(got 0)"});
        require_config_error(fixture("bad_transverse_ratio.json"), "/specimen/transverse_modulus_ratio",
                             {"must be > 0", "(got -0.1)"});
        require_config_error(fixture("no_bonds.json"), "/specimen",
                             {"at least one of ring_bonds, axial_bonds, diagonal_bonds must be true"});
    }
    SECTION("unknown names of a choice") {
        require_config_error(fixture("bad_layout.json"), "/specimen/layout",
                             {"must be one of ring18, hexagon18", "(got \"ring12\")"});
        require_config_error(fixture("bad_tension_criterion.json"), "/material/bond/tension_criterion",
                             {"must be one of outer_fibre, reference_minus", "inner_fibre"});
    }
    SECTION("the diagnosis section") {
        require_config_error(fixture("bad_diagnosis_alpha.json"), "/diagnosis/alpha", {"must lie in (0, 1)", "(got 1.5)"});
        require_config_error(fixture("bad_diagnosis_fallback.json"), "/diagnosis/fallback_candidates", {"must lie in [0, 8]", "(got -1)"});
        require_config_error(fixture("bad_diagnosis_min_gain.json"), "/diagnosis/min_error_gain", {"must lie in [0, 10]", "(got -0.5)"});
        require_config_error(fixture("bad_diagnosis_cutting_seeds.json"), "/diagnosis/cutting_seeds", {"must lie in [1, 64]", "(got 0)"});
        require_config_error(fixture("bad_diagnosis_candidate.json"), "/diagnosis/candidates",
                             {"must name effects of the library", "unknown effect \"magic\"", "known: compliance, seating"});
    }
    SECTION("files that are not configurations") {
        require_config_error(fixture("not_json.json"), "", {"is not valid JSON", "line 3"});
        require_config_error(fixture("duplicate_key.json"), "/seed", {"is given more than once"});
        require_config_error(fixture("does_not_exist.json"), "", {"cannot open file", "does not exist"});
    }
}

TEST_CASE("config: core messages are mapped to JSON paths", "[config]") {
    SECTION("every core field maps to a key of the full configuration") {
        const json full = to_json(StudyConfig{});
        for (const auto& [core, path] : core_field_table()) {
            INFO(core << " -> " << path);
            CHECK(full.contains(json::json_pointer(path)));
        }
    }
    SECTION("run-time checks of the laboratory are reported the same way") {
        const StudyConfig c;
        const ConfigError e =
            config_error_from_core("study.json", "tests.bending.span must be < the specimen length (got 0.2)", c);
        CHECK(std::string(e.what()) == "study.json: /tests/bending/span_m must be < the specimen length (got 0.2)");
        const ConfigError f = config_error_from_core("study.json", "something else went wrong", c);
        CHECK(std::string(f.what()) == "study.json: something else went wrong");
        CHECK(core_field_to_json_path("simulation.particle_material.friction") == "/material/particle/friction");
        CHECK(core_field_to_json_path("strength.mean_shear") == "/material/strength/mean_shear_Pa");
        CHECK(core_field_to_json_path("no.such.field").empty());
    }
    SECTION("validate_config checks values set in code") {
        StudyConfig c;
        c.compression.end_deflection = 0.99;
        try {
            validate_config(c, "x.json");
            FAIL("expected a ConfigError");
        } catch (const ConfigError& e) {
            CHECK(std::string(e.what()) == "x.json: /tests/compression/end_deflection must be in (0, 0.95) (got 0.99)");
        }
        c = StudyConfig{};
        c.measurements.clear();
        CHECK_THROWS_WITH(validate_config(c, "x.json"), Contains("x.json: /measurements must not be empty"));
    }
}
