#include "core/lab_detail.h"
#include "core/validation.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace stalk {

MaterialSpec::MaterialSpec() {
    // Bond beam: silage-maize rind E = 983 MPa, G = 388 MPa (Liu et al. 2022) -> nu = E/(2G) - 1 = 0.27.
    bond.youngs_modulus = 0.983e9;
    bond.poisson = 0.27;
    // Contact of rind particles: same modulus; straw-straw friction 0.227, restitution 0.48 (wheat straw proxy).
    particle.youngs_modulus = 0.983e9;
    particle.poisson = 0.27;
    particle.restitution = 0.48;
    particle.friction = 0.227;
    particle.rolling_friction = 0.01;
    // Steel tools; straw-steel friction 0.271 (proxy).
    tool.youngs_modulus = 210e9;
    tool.poisson = 0.3;
    tool.restitution = 0.48;
    tool.friction = 0.271;
    tool.rolling_friction = 0.01;
}

void validate(const MaterialSpec& m) {
    validate(m.bond, "material.bond");
    validate(m.strength);
    validate(m.particle, "material.particle");
    validate(m.tool, "material.tool");
}

RunOptions::RunOptions() {
    simulation.time_step_fraction = 0.39;
    // Cundall local damping, the usual quasi-static DEM choice (0.7 is the value of Cundall's and
    // PFC's quasi-static practice): it removes the elastic ringing that a constant-speed anvil
    // excites, so the press tests are quasi-static at 0.25-0.5 m/s (README: convergence study). It
    // acts on the net force of a particle, so a particle in equilibrium or in free flight is not
    // damped. Not applied to the cutting impact (CuttingProtocol::local_damping).
    simulation.local_damping = 0.7;
}

void validate(const BendingProtocol& p, double diameter) {
    require_positive("tests.bending.span", p.span);
    require_positive("tests.bending.support_radius", p.support_radius);
    require_positive("tests.bending.anvil_radius", p.anvil_radius);
    require_positive("tests.bending.speed", p.speed);
    require_positive("tests.bending.end_displacement", p.end_displacement);
    if (p.end_displacement > 5 * diameter)
        fail_field("tests.bending.end_displacement", "<= 5 diameters", p.end_displacement);
    require_positive("tests.bending.sample_every", p.sample_every);
    if (!(p.span > 2 * p.support_radius))
        fail_field("tests.bending.span", "> 2 support_radius (otherwise the two support cylinders overlap)", p.span);
    require_at_least("tests.bending.machine_compliance", p.machine_compliance, 0.0);
    require_at_least("tests.bending.seating_offset", p.seating_offset, 0.0);
    if (!(p.time_step_fraction > 0 && p.time_step_fraction <= 1))
        fail_field("tests.bending.time_step_fraction", "in (0, 1]", p.time_step_fraction);
    require_at_least("tests.bending.gravity", p.gravity, 0.0);
}

void validate(const CompressionProtocol& p) {
    if (!(p.end_deflection > 0 && p.end_deflection < 0.95))
        fail_field("tests.compression.end_deflection", "in (0, 0.95)", p.end_deflection);
    require_positive("tests.compression.speed", p.speed);
    require_positive("tests.compression.sample_every", p.sample_every);
    require_at_least("tests.compression.machine_compliance", p.machine_compliance, 0.0);
    require_at_least("tests.compression.seating_offset", p.seating_offset, 0.0);
    require_at_least("tests.compression.gravity", p.gravity, 0.0);
}

void validate(const CuttingProtocol& p, double diameter) {
    require_positive("tests.cutting.pendulum_mass", p.pendulum_mass);
    require_positive("tests.cutting.arm_length", p.arm_length);
    require_at_least("tests.cutting.pendulum_inertia", p.pendulum_inertia, 0.0);
    if (!(p.release_angle_deg > 5 && p.release_angle_deg <= 180))
        fail_field("tests.cutting.release_angle_deg", "in (5, 180]", p.release_angle_deg);
    require_positive("tests.cutting.knife_thickness", p.knife_thickness);
    require_positive("tests.cutting.knife_height", p.knife_height);
    if (!(p.knife_half_length > 0.5 * diameter))
        fail_field("tests.cutting.knife_half_length", "> half the specimen diameter", p.knife_half_length);
    require_positive("tests.cutting.support_span", p.support_span);
    require_positive("tests.cutting.support_radius", p.support_radius);
    require_positive("tests.cutting.max_time", p.max_time);
    require_positive("tests.cutting.sample_every", p.sample_every);
    if (!(p.local_damping >= 0 && p.local_damping < 1)) fail_field("tests.cutting.local_damping", "in [0, 1)", p.local_damping);
    require_at_least("tests.cutting.viscous_damping", p.viscous_damping, 0.0);
    if (!(p.time_step_fraction > 0 && p.time_step_fraction <= 1))
        fail_field("tests.cutting.time_step_fraction", "in (0, 1]", p.time_step_fraction);
    if (!(p.support_span > 2 * p.support_radius + p.knife_thickness))
        fail_field("tests.cutting.support_span", "> 2 support_radius + knife_thickness (otherwise supports and knife overlap)",
                   p.support_span);
}

namespace detail {

Simulation make_specimen_simulation(const SpecimenSpec& spec, const MaterialSpec& mat, std::uint64_t seed,
                                    const RunOptions& opt, SpecimenInfo& info) {
    validate(mat);
    Simulation sim;
    sim.options = opt.simulation;
    sim.options.particle_material = mat.particle;
    info = build_specimen(spec, mat.bond, mat.strength, seed, sim);
    return sim;
}

void add_bending_tools(Simulation& sim, const SpecimenSpec& spec, const MaterialSpec& mat, const BendingProtocol& p) {
    if (p.gravity > 0) sim.options.gravity = Vec3(0, 0, -p.gravity);
    const double zb = bottom_surface(sim.state), zt = top_surface(sim.state);
    const double half = spec.diameter;  // cylinders are longer than the specimen is wide
    // Support axis heights: each support is raised until it touches the nearest sphere, so the specimen
    // rests on it from the start, with or without gravity. (Before session 6 the supports sat at the
    // specimen's lowest point without gravity and touched only under gravity: where a support falls
    // between two rings that left a gap, 0.1 mm for the 40 mm test specimen on a 30 mm span and 2.6 um
    // for the default one, i.e. a zero-force toe in today's model, and the gravity effect switched the
    // geometry instead of adding the weight.)
    auto support_z = [&](double xs) {
        double z = INFINITY;  // rising from below, the support first touches the sphere with the lowest contact height
        for (std::size_t k = 0; k < sim.state.size(); ++k) {
            const double reach = sim.state.radius[k] + p.support_radius, dx = sim.state.x[k].x() - xs;
            if (std::abs(dx) < reach) z = std::min(z, sim.state.x[k].z() - std::sqrt(reach * reach - dx * dx));
        }
        return std::isfinite(z) ? z : zb - p.support_radius;
    };
    sim.tools.push_back(make_cylinder("support_left", Vec3(-0.5 * p.span, 0, support_z(-0.5 * p.span)), Vec3::UnitY(),
                                      p.support_radius, half, mat.tool));
    sim.tools.push_back(make_cylinder("support_right", Vec3(0.5 * p.span, 0, support_z(0.5 * p.span)), Vec3::UnitY(),
                                      p.support_radius, half, mat.tool));
    sim.tools.push_back(make_cylinder("anvil", Vec3(0, 0, zt + p.anvil_radius + p.seating_offset), Vec3::UnitY(),
                                      p.anvil_radius, half, mat.tool));
}

SectionShape section_shape(const ParticleState& s, int group) {
    double ymin = INFINITY, ymax = -INFINITY, zmin = INFINITY, zmax = -INFINITY, zsum = 0, r = 0;
    int n = 0;
    for (std::size_t p = 0; p < s.size(); ++p) {
        if (s.group[p] != group) continue;
        ymin = std::min(ymin, s.x[p].y());
        ymax = std::max(ymax, s.x[p].y());
        zmin = std::min(zmin, s.x[p].z());
        zmax = std::max(zmax, s.x[p].z());
        zsum += s.x[p].z();
        r = s.radius[p];
        ++n;
    }
    SectionShape out;
    if (n == 0) return out;
    out.height = zmax - zmin + 2 * r;
    out.width = ymax - ymin + 2 * r;
    out.centroid_z = zsum / n;
    return out;
}

double top_surface(const ParticleState& s) {
    double z = -INFINITY;
    for (std::size_t p = 0; p < s.size(); ++p) z = std::max(z, s.x[p].z() + s.radius[p]);
    return z;
}
double bottom_surface(const ParticleState& s) {
    double z = INFINITY;
    for (std::size_t p = 0; p < s.size(); ++p) z = std::min(z, s.x[p].z() - s.radius[p]);
    return z;
}

VtkRecorder::VtkRecorder(const std::filesystem::path& dir, std::size_t every) : dir_(dir), every_(every) {
    if (dir_.empty() || every_ == 0) return;
    std::filesystem::create_directories(dir_);
    particles_ = std::make_unique<PvdSeries>(dir_ / "particles.pvd");
    bonds_ = std::make_unique<PvdSeries>(dir_ / "bonds.pvd");
}

void VtkRecorder::maybe_write(const Simulation& sim, bool force) {
    if (!particles_) return;
    if (sim.steps() == last_step_) return;
    if (!force && sim.steps() % every_ != 0) return;
    last_step_ = sim.steps();
    char name[64];
    std::snprintf(name, sizeof name, "particles_%05zu.vtp", frame_);
    write_particles_vtp(dir_ / name, sim.state, sim.bonds.particle_damage(sim.state.size()));
    particles_->add(sim.time(), name);
    std::vector<VtkBondLine> lines;
    lines.reserve(sim.bonds.size());
    for (std::size_t b = 0; b < sim.bonds.size(); ++b)
        if (sim.bonds.intact[b])
            lines.push_back(VtkBondLine{sim.bonds.pi[b], sim.bonds.pj[b], sim.bonds.stress_ratio(b), 0, 0});
    std::snprintf(name, sizeof name, "bonds_%05zu.vtp", frame_);
    write_bonds_vtp(dir_ / name, sim.state, lines);
    bonds_->add(sim.time(), name);
    ++frame_;
}

void RunTracker::sample(Simulation& sim, double x, double force, int branch) {
    const EnergyAccount& e = sim.update_energy();
    CurveSample c;
    c.x = x;
    c.force = force;
    c.branch = branch;
    c.time = sim.time();
    c.kinetic_ratio = e.kinetic_to_strain_ratio();
    c.broken = sim.bonds.size() - sim.bonds.intact_count();
    run.curve.push_back(c);
}

void RunTracker::finish(Simulation& sim) {
    run.energy = sim.update_energy();
    run.breaks = sim.bonds.breaks;
    run.steps = sim.steps();
    run.dt = sim.dt();
    double peak = -INFINITY;
    for (const CurveSample& c : run.curve)
        if (c.branch == 0 && c.force > peak) {
            peak = c.force;
            run.peak_x = c.x;
        }
    run.peak_force = std::isfinite(peak) ? peak : 0.0;
    run.max_kinetic_ratio = 0;
    for (const CurveSample& c : run.curve)
        if (c.branch == 0 && c.force > 0.05 * run.peak_force)
            run.max_kinetic_ratio = std::max(run.max_kinetic_ratio, c.kinetic_ratio);
    run.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

}  // namespace detail
}  // namespace stalk
