// Dynamic cutting: a pendulum-driven knife (modified Charpy test) swings through the specimen.
//
// Geometry: pivot axis +x through (0, 0, arm_length); the knife edge centre is at
// pivot + arm_length (0, -sin(theta), -cos(theta)) at angle theta from the vertical, so at the bottom
// (theta = 0) it passes through the specimen centre moving along +y. The edge is radial (along the
// arm), the blade extends behind the edge (-motion) by knife_height, its plane is y-z (normal x), so
// it cuts the cross-section x = 0. The specimen rests against two vertical support cylinders on its
// +y side at x = +-support_span/2 and on a ledge plane under it; gravity acts on everything.
// The pendulum starts just before contact with the angular velocity it has after falling from the
// release angle (energy conservation), so no time is spent on the free swing.
#include "core/lab_detail.h"
#include "core/validation.h"

#include <cmath>
#include <limits>

namespace stalk {

TestRun run_cutting(const SpecimenSpec& spec, const MaterialSpec& mat, const CuttingProtocol& p, std::uint64_t seed,
                    const RunOptions& opt) {
    throw_if_cancelled(opt.cancel);  // a run queued in a batch does not start after a cancel
    validate(p, spec.diameter);
    detail::RunTracker tr;
    tr.run.test = "cutting";
    tr.run.seed = seed;
    Simulation sim = detail::make_specimen_simulation(spec, mat, seed, opt, tr.run.specimen);
    const Vec3 g(0, 0, -9.81);
    sim.options.gravity = g;
    // the quasi-static damping of the press tests is not applied to this impact (see CuttingProtocol)
    sim.options.local_damping = p.local_damping;
    sim.options.viscous_damping = p.viscous_damping;
    sim.options.time_step_fraction = p.time_step_fraction;
    const double D = spec.diameter, R = tr.run.specimen.sphere_radius;
    double ymax = -INFINITY;
    for (std::size_t k = 0; k < sim.state.size(); ++k) ymax = std::max(ymax, sim.state.x[k].y() + R);
    const double zb = detail::bottom_surface(sim.state);
    sim.tools.push_back(make_cylinder("support_left", Vec3(-0.5 * p.support_span, ymax + p.support_radius, 0),
                                      Vec3::UnitZ(), p.support_radius, D, mat.tool));
    sim.tools.push_back(make_cylinder("support_right", Vec3(0.5 * p.support_span, ymax + p.support_radius, 0),
                                      Vec3::UnitZ(), p.support_radius, D, mat.tool));
    sim.tools.push_back(make_plane("ledge", Vec3(0, 0, zb), Vec3::UnitZ(), mat.tool));

    const double l = p.arm_length;
    const double I = p.pendulum_inertia > 0 ? p.pendulum_inertia : p.pendulum_mass * l * l;
    const double theta0 = p.release_angle_deg * M_PI / 180.0;
    // start 1 mm before the edge reaches the specimen
    const double theta_s = std::asin(std::min(1.0, (0.5 * D + 0.5 * p.knife_thickness + 1e-3) / l));
    if (theta_s >= theta0) fail_field("tests.cutting.release_angle_deg", "larger than the start angle of the cut", p.release_angle_deg);
    const Vec3 pivot(0, 0, l);
    const Vec3 radial(0, -std::sin(theta_s), -std::cos(theta_s));
    const Vec3 motion(0, std::cos(theta_s), -std::sin(theta_s));
    Tool knife = make_blade("knife", pivot + l * radial, radial, -motion, p.knife_half_length, p.knife_height,
                            p.knife_thickness, mat.tool);
    knife.is_pendulum = true;
    knife.pendulum.pivot = pivot;
    knife.pendulum.axis = Vec3::UnitX();  // omega > 0 about +x moves the knife towards +y at the bottom
    knife.pendulum.inertia = I;
    knife.pendulum.mass = p.pendulum_mass;
    knife.pendulum.centre_of_mass = pivot + l * radial;  // centre of mass on the edge centre (point pendulum)
    knife.pendulum.omega0 = std::sqrt(2.0 * p.pendulum_mass * 9.81 * l * (std::cos(theta_s) - std::cos(theta0)) / I);
    sim.tools.push_back(knife);
    const std::size_t kk = sim.tools.size() - 1;
    sim.initialize();
    tr.run.impact_speed = sim.tools[kk].omega * l;
    const double e0 = sim.tools[kk].pendulum_energy(g);

    const std::size_t est_steps = static_cast<std::size_t>(p.max_time / sim.dt()) + 1;
    detail::VtkRecorder vtk(opt.vtk_dir, opt.vtk_frames ? std::max<std::size_t>(1, est_steps / opt.vtk_frames) : 0);
    vtk.maybe_write(sim, true);
    double next_sample = 0;
    bool touched = false;
    std::size_t free_steps = 0;
    const std::size_t progress_every = std::max<std::size_t>(1, est_steps / 100);
    // the loop body runs after every step (on thread 0 inside the run's parallel region)
    auto after_step = [&]() -> bool {
        vtk.maybe_write(sim);
        const Tool& k = sim.tools[kk];
        const Vec3 dir = Vec3::UnitX().cross(k.origin - pivot).normalized();  // direction of motion of the edge
        const double resist = -k.force.dot(dir);  // particles push the knife back, against its motion
        const bool contact = k.force.squaredNorm() > 0;
        touched = touched || contact;
        free_steps = (touched && !contact) ? free_steps + 1 : 0;
        if (sim.time() >= next_sample) {
            tr.sample(sim, sim.time(), resist, 0);
            next_sample += p.sample_every;
        }
        // done when the knife has passed the specimen and stayed free of it for 200 steps
        const double edge_y = k.origin.y();
        if (touched && free_steps > 200 && edge_y > 0.5 * D) return false;
        if (k.omega <= 0) return false;  // the pendulum stopped in the specimen
        if (sim.steps() % progress_every == 0) {
            throw_if_cancelled(opt.cancel);
            if (opt.progress) opt.progress(sim.time() / p.max_time, "cutting");
        }
        return sim.time() < p.max_time;
    };
    if (sim.time() < p.max_time) sim.run(std::numeric_limits<std::size_t>::max(), after_step);
    vtk.maybe_write(sim, true);
    tr.run.cutting_work = e0 - sim.tools[kk].pendulum_energy(g);
    // straightness of the cut: broken bonds about the knife plane x = 0
    double sum2 = 0;
    std::size_t n = 0, within = 0;
    for (const BreakEvent& b : sim.bonds.breaks) {
        if (b.mode == BreakMode::Initial) continue;
        sum2 += b.position.x() * b.position.x();
        within += std::abs(b.position.x()) <= 2 * R ? 1 : 0;
        ++n;
    }
    tr.run.qualitative.cut_spread = n ? std::sqrt(sum2 / n) : 0.0;
    tr.run.qualitative.cut_within_d = n ? static_cast<double>(within) / n : 0.0;
    tr.finish(sim);
    return tr.run;
}

}  // namespace stalk
