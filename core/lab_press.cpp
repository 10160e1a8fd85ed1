// Three-point bending and sideward compression: a tool pressed down at constant speed, then back.
#include "core/lab_detail.h"
#include "core/validation.h"

#include <cmath>
#include <limits>

namespace stalk {

namespace {

/// The shared press protocol: the crosshead of tool `press` moves down (-z) by `travel` at `speed`, then
/// back up until the tool leaves the specimen. `to_x` maps crosshead travel [m] to the curve abscissa;
/// samples every `dx`. With `compliance` > 0 the tool hangs on a machine spring (Tool::compliance) and
/// has the mass `tool_mass`; the recorded travel is always the crosshead's.
struct PressMeasure {
    std::size_t press = 0;
    double travel = 0, speed = 0, dx = 0;
    double compliance = 0, tool_mass = 0;
    bool unload = true;
    std::function<double(double)> to_x;
    std::function<void(const Simulation&)> at_max;  ///< called once at the turning point
};

void run_press(Simulation& sim, const PressMeasure& m, const RunOptions& opt, detail::RunTracker& tr) {
    Tool& tool = sim.tools[m.press];
    if (m.compliance > 0) {
        tool.compliance = m.compliance;
        tool.spring_axis = Vec3::UnitZ();
        tool.body_mass = m.tool_mass;
    }
    const double t_load = m.travel / m.speed;
    tool.programme = {MotionSegment{t_load, Vec3(0, 0, -m.speed)}};
    if (m.unload) tool.programme.push_back(MotionSegment{t_load, Vec3(0, 0, m.speed)});
    sim.initialize();
    const double t_total = m.unload ? 2 * t_load : t_load;
    const std::size_t est_steps = static_cast<std::size_t>(t_total / sim.dt()) + 1;
    detail::VtkRecorder vtk(opt.vtk_dir, opt.vtk_frames ? std::max<std::size_t>(1, est_steps / opt.vtk_frames) : 0);
    vtk.maybe_write(sim, true);
    double next_sample = 0;
    bool turned = false;
    std::size_t free_samples = 0;
    const std::size_t progress_every = std::max<std::size_t>(1, est_steps / 100);
    // the loop body runs after every step (on thread 0 inside the run's parallel region)
    auto after_step = [&]() -> bool {
        vtk.maybe_write(sim);
        const double travel = -sim.tools[m.press].crosshead.z();
        const double force = sim.tools[m.press].force.z();  // particles push the tool up
        if (!turned && sim.time() >= t_load) {
            turned = true;
            tr.sample(sim, m.to_x(travel), force, 0);
            if (m.at_max) m.at_max(sim);
            next_sample = travel - m.dx;
        }
        if (!turned && travel >= next_sample) {
            tr.sample(sim, m.to_x(travel), force, 0);
            next_sample += m.dx;
        } else if (turned && travel <= next_sample) {
            tr.sample(sim, m.to_x(travel), force, 1);
            next_sample -= m.dx;
            // the tool has left the specimen: the unloading branch is complete
            free_samples = force <= 0 ? free_samples + 1 : 0;
            if (free_samples >= 3) return false;
        }
        if (sim.steps() % progress_every == 0) {
            throw_if_cancelled(opt.cancel);
            if (opt.progress) opt.progress(sim.time() / t_total, turned ? "unloading" : "loading");
        }
        return sim.time() < t_total;
    };
    if (sim.time() < t_total) sim.run(std::numeric_limits<std::size_t>::max(), after_step);
    vtk.maybe_write(sim, true);
}

}  // namespace

TestRun run_bending(const SpecimenSpec& spec, const MaterialSpec& mat, const BendingProtocol& p, std::uint64_t seed,
                    const RunOptions& opt) {
    throw_if_cancelled(opt.cancel);  // a run queued in a batch does not start after a cancel
    validate(p, spec.diameter);
    detail::RunTracker tr;
    tr.run.test = "bending";
    tr.run.seed = seed;
    Simulation sim = detail::make_specimen_simulation(spec, mat, seed, opt, tr.run.specimen);
    sim.options.time_step_fraction = p.time_step_fraction;  // the bending test's own (BendingProtocol)
    if (p.span >= tr.run.specimen.model_length)
        fail_field("tests.bending.span", "< the specimen length", p.span);
    detail::add_bending_tools(sim, spec, mat, p);
    const int mid = static_cast<int>(tr.run.specimen.sections / 2);
    const detail::SectionShape s0 = detail::section_shape(sim.state, mid);
    double sag_max = 0;
    PressMeasure m;
    m.press = 2;
    m.travel = p.end_displacement + p.seating_offset;
    m.speed = p.speed;
    m.dx = p.sample_every;
    m.unload = p.unload;
    m.compliance = p.machine_compliance;
    m.tool_mass = spec.mass;
    m.to_x = [](double travel) { return travel; };
    m.at_max = [&](const Simulation& s) {
        const detail::SectionShape sm = detail::section_shape(s.state, mid);
        tr.run.qualitative.ovalisation_max = sm.ovalisation();
        sag_max = s0.centroid_z - sm.centroid_z;
    };
    run_press(sim, m, opt, tr);
    const detail::SectionShape se = detail::section_shape(sim.state, mid);
    tr.run.qualitative.ovalisation_end = se.ovalisation();
    tr.run.qualitative.residual_deflection = s0.centroid_z - se.centroid_z;
    tr.run.qualitative.springback = sag_max > 0 ? 1.0 - tr.run.qualitative.residual_deflection / sag_max : 0.0;
    tr.finish(sim);
    return tr.run;
}

TestRun run_compression(const SpecimenSpec& spec, const MaterialSpec& mat, const CompressionProtocol& p,
                        std::uint64_t seed, const RunOptions& opt) {
    throw_if_cancelled(opt.cancel);
    validate(p);
    detail::RunTracker tr;
    tr.run.test = "compression";
    tr.run.seed = seed;
    Simulation sim = detail::make_specimen_simulation(spec, mat, seed, opt, tr.run.specimen);
    if (p.gravity > 0) sim.options.gravity = Vec3(0, 0, -p.gravity);
    const double zb = detail::bottom_surface(sim.state), zt = detail::top_surface(sim.state);
    sim.tools.push_back(make_plane("lower_plate", Vec3(0, 0, zb), Vec3::UnitZ(), mat.tool));
    sim.tools.push_back(make_plane("upper_plate", Vec3(0, 0, zt + p.seating_offset), -Vec3::UnitZ(), mat.tool));
    const double D = spec.diameter;
    const int mid = static_cast<int>(tr.run.specimen.sections / 2);
    double h_min = 0;
    PressMeasure m;
    m.press = 1;
    m.travel = p.end_deflection * D + p.seating_offset;
    m.speed = p.speed;
    m.dx = p.sample_every * D;
    m.unload = p.unload;
    m.compliance = p.machine_compliance;
    m.tool_mass = spec.mass;
    m.to_x = [D](double travel) { return travel / D; };
    m.at_max = [&](const Simulation& s) {
        const detail::SectionShape sm = detail::section_shape(s.state, mid);
        tr.run.qualitative.ovalisation_max = sm.ovalisation();
        h_min = sm.height;
    };
    run_press(sim, m, opt, tr);
    const detail::SectionShape se = detail::section_shape(sim.state, mid);
    tr.run.qualitative.ovalisation_end = se.ovalisation();
    tr.run.qualitative.residual_deflection = (D - se.height) / D;
    tr.run.qualitative.springback = D - h_min > 0 ? (se.height - h_min) / (D - h_min) : 0.0;
    tr.finish(sim);
    return tr.run;
}

}  // namespace stalk
