// Contacts through the full Simulation (neighbour list, tool geometry, leapfrog integrator), checked
// against closed forms: Hertz impact duration and maximum overlap, restitution, Coulomb sticking and
// sliding on an incline, rolling without slipping, and a free pendulum tool. The contact law alone is
// tested in test_hertz_mindlin_law.cpp.
#include "core/simulation.h"

#include <catch2/catch.hpp>
#include <omp.h>

#include <cmath>
#include <functional>
#include <limits>

using namespace stalk;

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kR = 5e-3;     // sphere radius [m]
constexpr double kRho = 1000;   // density [kg/m³]
constexpr double kG = 9.81;     // [m/s²]
constexpr double kDeg = M_PI / 180;

// One or two particles: an OpenMP fork/join per loop costs far more than the work (and dominates on
// a loaded machine), so these tests run single-threaded. Thread independence is test_determinism's job.
const int kSingleThread = [] {
    omp_set_num_threads(1);
    return 1;
}();

double sphere_mass() { return kRho * 4.0 / 3.0 * M_PI * kR * kR * kR; }

ContactMaterial material(double e, double mu = 0.3, double mu_r = 0.0) {
    ContactMaterial m;
    m.youngs_modulus = 1e7;
    m.poisson = 0.3;
    m.restitution = e;
    m.friction = mu;
    m.rolling_friction = mu_r;
    return m;
}

/// E* of two bodies of the same material, by hand (independent of make_contact_pair).
double e_star_same(const ContactMaterial& m) { return m.youngs_modulus / (2 * (1 - m.poisson * m.poisson)); }

struct Impact {
    double contact_time = 0;  ///< duration with overlap > 0, crossings interpolated linearly [s]
    double max_overlap = 0;   ///< [m]
    double v_in = 0, v_out = 0;  ///< normal approach / separation speed [m/s]
    bool ended = false;
};

/// Step until the overlap has opened again. Before and after contact the motion is uniform
/// (no gravity), so linear interpolation of the overlap between two steps is exact there.
Impact run_impact(Simulation& sim, const std::function<double(const Simulation&)>& overlap,
                  const std::function<double(const Simulation&)>& separation_speed, double t_max) {
    Impact r;
    r.v_in = -separation_speed(sim);
    double o_prev = overlap(sim), t_in = -1;
    REQUIRE(o_prev < 0);
    while (sim.time() < t_max) {
        const double t_prev = sim.time();
        sim.step();
        const double o = overlap(sim);
        r.max_overlap = std::max(r.max_overlap, o);
        if (t_in < 0 && o_prev <= 0 && o > 0) t_in = t_prev + sim.dt() * (-o_prev) / (o - o_prev);
        if (t_in >= 0 && o_prev > 0 && o <= 0) {
            const double t_out = t_prev + sim.dt() * o_prev / (o_prev - o);
            r.contact_time = t_out - t_in;
            sim.step();  // the last contact force acted in the previous step; the speed is final now
            r.v_out = separation_speed(sim);
            r.ended = true;
            return r;
        }
        o_prev = o;
    }
    return r;
}

constexpr double kImpactSpeed = 0.2;  // [m/s]

/// Sphere falling (gravity 0) onto a plane tool at rest, normal +z.
Impact sphere_on_plane(double e) {
    Simulation sim;
    const ContactMaterial m = material(e);
    sim.state.add_sphere(Vec3(0, 0, 1.05 * kR), kR, kRho);
    sim.state.v[0] = Vec3(0, 0, -kImpactSpeed);
    sim.options.particle_material = m;
    sim.tools.push_back(make_plane("floor", Vec3::Zero(), Vec3::UnitZ(), m));
    const ContactPair pair = make_contact_pair(m, m, kR, kInf, sphere_mass(), kInf);
    const double tc = hertz_contact_time(pair, kImpactSpeed);
    sim.options.time_step = tc / 500;
    REQUIRE(sim.options.time_step < sim.estimate_time_step().critical());
    sim.initialize();
    return run_impact(
        sim, [](const Simulation& s) { return kR - s.state.x[0].z(); },
        [](const Simulation& s) { return s.state.v[0].z(); }, 20 * tc);
}

/// Two equal spheres approaching along x with opposite velocities, contacts on, no bonds.
Impact sphere_on_sphere(double e) {
    Simulation sim;
    const ContactMaterial m = material(e);
    sim.state.add_sphere(Vec3(-1.05 * kR, 0, 0), kR, kRho);
    sim.state.add_sphere(Vec3(1.05 * kR, 0, 0), kR, kRho);
    sim.state.v[0] = Vec3(0.5 * kImpactSpeed, 0, 0);
    sim.state.v[1] = Vec3(-0.5 * kImpactSpeed, 0, 0);
    sim.options.particle_material = m;
    sim.options.contacts = true;
    const ContactPair pair = make_contact_pair(m, m, kR, kR, sphere_mass(), sphere_mass());
    const double tc = hertz_contact_time(pair, kImpactSpeed);
    sim.options.time_step = tc / 500;
    REQUIRE(sim.options.time_step < sim.estimate_time_step().critical());
    sim.initialize();
    return run_impact(
        sim, [](const Simulation& s) { return 2 * kR - (s.state.x[1] - s.state.x[0]).norm(); },
        [](const Simulation& s) {
            const Vec3 n = (s.state.x[1] - s.state.x[0]).normalized();
            return (s.state.v[1] - s.state.v[0]).dot(n);
        },
        20 * tc);
}

}  // namespace

TEST_CASE("elastic Hertz impact through the engine: contact time and maximum overlap", "[contact][engine][hertz]") {
    const double m = sphere_mass();
    const ContactMaterial mat = material(1.0);
    SECTION("sphere on a plane tool") {
        const ContactPair pair = make_contact_pair(mat, mat, kR, kInf, m, kInf);
        // the pair the engine builds: E* by hand, R* = R and m* = m for a wall
        REQUIRE(pair.E_star == Approx(e_star_same(mat)).epsilon(1e-12));
        const Impact r = sphere_on_plane(1.0);
        REQUIRE(r.ended);
        // Tolerance 1e-3 (the issue asks for 2 %): with dt = t_c/500 the leapfrog error is
        // O((dt/t_c)^2) ~ 1e-5 on the overlap and the crossing interpolation is exact outside contact;
        // the closed form's constant 2.868 is accurate to 1e-4 (measured: 9e-5 and 2e-6).
        CHECK(r.contact_time == Approx(hertz_contact_time(pair, kImpactSpeed)).epsilon(1e-3));
        CHECK(r.max_overlap == Approx(hertz_max_overlap(pair, kImpactSpeed)).epsilon(1e-3));
        CHECK(r.v_out / r.v_in == Approx(1.0).epsilon(1e-3));  // no damping: elastic rebound
    }
    SECTION("sphere on sphere") {
        const ContactPair pair = make_contact_pair(mat, mat, kR, kR, m, m);
        REQUIRE(pair.R_star == Approx(kR / 2).epsilon(1e-15));
        REQUIRE(pair.m_star == Approx(m / 2).epsilon(1e-15));
        const Impact r = sphere_on_sphere(1.0);
        REQUIRE(r.ended);
        CHECK(r.contact_time == Approx(hertz_contact_time(pair, kImpactSpeed)).epsilon(1e-3));
        CHECK(r.max_overlap == Approx(hertz_max_overlap(pair, kImpactSpeed)).epsilon(1e-3));
        CHECK(r.v_out / r.v_in == Approx(1.0).epsilon(1e-3));
    }
}

TEST_CASE("restitution is recovered through the engine", "[contact][engine][restitution]") {
    for (double e : {0.5, 0.9}) {
        // The damping ratio maps e exactly in continuous time (test_hertz_mindlin_law); dt = t_c/500
        // adds O(dt/t_c) ~ 0.2 % at most. Tolerance 0.5 % (the issue asks for 2 %; measured 0.49994
        // and 0.90003).
        const Impact p = sphere_on_plane(e);
        const Impact s = sphere_on_sphere(e);
        REQUIRE(p.ended);
        REQUIRE(s.ended);
        INFO("e = " << e << ": plane " << p.v_out / p.v_in << ", sphere " << s.v_out / s.v_in);
        CHECK(p.v_out / p.v_in == Approx(e).epsilon(5e-3));
        CHECK(s.v_out / s.v_in == Approx(e).epsilon(5e-3));
    }
}

namespace {

struct InclineRun {
    double accel = 0;          ///< mean acceleration along the slope over the window [m/s²]
    double displacement = 0;   ///< displacement along the slope over the window [m]
    double friction_gain = 0;  ///< sliding-friction energy dissipated in the window [J]
    double kinetic_gain = 0;   ///< kinetic energy gained in the window [J]
    double max_slip = 0;       ///< max |contact-point velocity| / |centre velocity| in the window [-]
    double window = 0;         ///< [s]
    double static_deflection = 0;  ///< tangential spring deflection carrying m g sin a: m g sin a / S_t [m]
};

/// Sphere on a plane tool tilted by `angle` about y, gravity (0,0,-g), sliding friction mu = 0.3,
/// rolling friction 0. Starts at the static normal overlap, settles with local damping for
/// `settle` s, then runs `window` s without damping.
InclineRun incline(double angle, bool fix_rotation, double settle = 0.05, double window = 0.1) {
    const ContactMaterial mat = material(0.5, 0.3, 0.0);
    const double m = sphere_mass();
    const Vec3 n(std::sin(angle), 0, std::cos(angle));     // plane normal
    const Vec3 down(std::cos(angle), 0, -std::sin(angle));  // downhill direction in the plane
    const ContactPair pair = make_contact_pair(mat, mat, kR, kInf, m, kInf);
    const double N = m * kG * std::cos(angle);
    const double d_eq = std::pow(3 * N / (4 * pair.E_star * std::sqrt(kR)), 2.0 / 3.0);  // Hertz static overlap
    Simulation sim;
    sim.state.add_sphere((kR - d_eq) * n, kR, kRho);
    if (fix_rotation) sim.state.dof[0] = kFixRot;  // w prescribed = 0
    sim.options.particle_material = mat;
    sim.options.gravity = Vec3(0, 0, -kG);
    sim.tools.push_back(make_plane("incline", Vec3::Zero(), n, mat));
    sim.options.local_damping = 0.5;
    sim.initialize();
    while (sim.time() < settle) sim.step();
    sim.options.local_damping = 0;  // options are read at every step
    InclineRun r;
    r.static_deflection = m * kG * std::sin(angle) / (8 * pair.G_star * std::sqrt(kR * d_eq));
    const double v1 = sim.state.v[0].dot(down), x1 = sim.state.x[0].dot(down);
    const double f1 = sim.energy().friction, k1 = sim.energy().kinetic;
    const std::size_t s1 = sim.steps();
    while (sim.time() < settle + window) {
        sim.step();
        const Vec3 arm = -(kR - d_eq) * n;
        const Vec3 v = sim.state.v[0];
        const Vec3 slip = v + sim.state.w[0].cross(arm);
        if (v.norm() > 0) r.max_slip = std::max(r.max_slip, slip.norm() / v.norm());
    }
    r.window = (sim.steps() - s1) * sim.dt();
    r.accel = (sim.state.v[0].dot(down) - v1) / r.window;
    r.displacement = sim.state.x[0].dot(down) - x1;
    r.friction_gain = sim.energy().friction - f1;
    r.kinetic_gain = sim.energy().kinetic - k1;
    return r;
}

}  // namespace

TEST_CASE("Coulomb friction on an incline: sticking below atan(mu), sliding above", "[contact][engine][friction]") {
    const double mu = 0.3;
    SECTION("sticks at atan(mu) - 3 degrees (rotation fixed)") {
        const double a = std::atan(mu) - 3 * kDeg;
        const InclineRun r = incline(a, true);
        INFO("displacement " << r.displacement << " m, static deflection " << r.static_deflection << " m");
        // Sticking: the centre moves only with the elastic tangential spring, whose whole static
        // deflection m g sin a / S_t is 9e-7 m; once settled it must not creep at all. 1e-3 of that
        // deflection is far above round-off and far below any slip (frictionless, the sphere would
        // travel 1/2 g sin a t^2 = 12 mm in the 0.1 s window; sliding at +3 degrees, 2.7 mm).
        CHECK(std::abs(r.displacement) < 1e-3 * r.static_deflection);
        CHECK(std::abs(r.accel) < 1e-6 * kG);
    }
    SECTION("slides at atan(mu) + 3 degrees with a = g (sin a - mu cos a) (rotation fixed)") {
        const double a = std::atan(mu) + 3 * kDeg;
        const InclineRun r = incline(a, true);
        const double a_ref = kG * (std::sin(a) - mu * std::cos(a));
        // 2e-3 (the issue asks for 2 %). The normal force is at its static value (started at the
        // static overlap and settled), so friction is mu m g cos a exactly; the residual is leapfrog
        // round-off and the normal oscillation left after settling (measured below 1e-3).
        CHECK(r.accel == Approx(a_ref).epsilon(2e-3));
        CHECK(r.friction_gain > 0);
    }
}

TEST_CASE("a sphere rolls without slipping below tan(a) = 3.5 mu with a = 5/7 g sin a", "[contact][engine][rolling]") {
    const double mu = 0.3;
    // Rolling without slip needs friction 2/7 m g sin a <= mu m g cos a, i.e. tan(a) <= 3.5 mu.
    SECTION("below the limit: rolls without slipping") {
        for (double tan_ratio : {0.35, 0.8}) {  // tan(a) = ratio * 3.5 mu
            const double a = std::atan(tan_ratio * 3.5 * mu);
            const InclineRun r = incline(a, false);
            const double a_ref = 5.0 / 7.0 * kG * std::sin(a);  // solid sphere, I = 2/5 m R^2
            INFO("tan(a) = " << tan_ratio << " x 3.5 mu");
            INFO("max slip ratio " << r.max_slip << ", friction energy " << r.friction_gain << " J");
            // 2e-3 (the issue asks for 2 %). The only deviation from the closed form is the lever arm
            // R - d (d/R ~ 1e-3), which lowers the acceleration by ~5e-4.
            CHECK(r.accel == Approx(a_ref).epsilon(2e-3));
            // No slip: the contact point is at rest (up to the tangential spring's elastic creep), and
            // no energy goes into sliding friction (sliding would dissipate mu N |slip| ~ kinetic gain).
            CHECK(r.max_slip < 1e-2);
            CHECK(r.friction_gain < 1e-6 * r.kinetic_gain);
        }
    }
    SECTION("above the limit the sphere slips: centre accelerates at g (sin a - mu cos a)") {
        const double a = std::atan(1.5 * 3.5 * mu);
        const InclineRun r = incline(a, false);
        const double a_ref = kG * (std::sin(a) - mu * std::cos(a));
        CHECK(r.accel == Approx(a_ref).epsilon(2e-3));  // as the sliding case above
        CHECK(r.friction_gain > 0);
    }
}

namespace {

struct PendulumRun {
    double max_energy_error = 0;  ///< max |E - E0| over the run [J], E from the tool's angle and omega
    double max_reported_error = 0;  ///< max |E_tool - E| over the run: Tool::pendulum_energy against E [J]
    double energy_scale = 0;      ///< M g d (1 - cos theta0): the kinetic energy at the bottom [J]
    double period = 0;            ///< time between two successive upward crossings of the equilibrium [s]
    double period_small = 0;      ///< 2 pi sqrt(I / (M g d)) [s]
};

/// A blade turned into a pendulum about the x axis through (0,0,1), centre of mass at distance d,
/// released from theta0 (from hanging). One clamped sphere far away (never touched).
PendulumRun pendulum(double theta0, double periods) {
    const double M = 2.0, d = 0.5, I = 1.3 * M * d * d;  // [kg], [m], [kg m²] (I_cm = 0.3 M d²)
    const Vec3 pivot(0, 0, 1);
    const Vec3 arm(0, d * std::sin(theta0), -d * std::cos(theta0));  // R_x(theta0) (0,0,-d)
    const Vec3 com = pivot + arm;
    const ContactMaterial mat = material(0.5);
    Tool blade = make_blade("pendulum", com, Vec3::UnitX(), -arm.normalized(), 0.05, 0.1, 0.005, mat);
    blade.is_pendulum = true;
    blade.pendulum.pivot = pivot;
    blade.pendulum.axis = Vec3::UnitX();
    blade.pendulum.inertia = I;
    blade.pendulum.mass = M;
    blade.pendulum.centre_of_mass = com;
    Simulation sim;
    sim.state.add_sphere(Vec3(10, 10, 10), kR, kRho);
    sim.state.dof[0] = kFixAll;
    sim.options.particle_material = mat;
    sim.options.gravity = Vec3(0, 0, -kG);
    sim.options.time_step = 1e-4;  // omega dt ~ 4e-4 for the pendulum; below the sphere's Rayleigh step
    sim.tools.push_back(blade);
    sim.initialize();
    PendulumRun r;
    r.period_small = 2 * M_PI * std::sqrt(I / (M * kG * d));
    r.energy_scale = M * kG * d * (1 - std::cos(theta0));
    // the energy from the tool's state, independently of Tool::pendulum_energy: 1/2 I omega^2 plus
    // M g times the rise of the centre of mass from the release pose, d (cos theta0 - cos(theta0 + angle))
    const auto energy = [&](const Tool& t) {
        return 0.5 * I * t.omega * t.omega + M * kG * d * (std::cos(theta0) - std::cos(theta0 + t.angle));
    };
    const double E0 = energy(sim.tools[0]);
    // angle is measured from the release pose; equilibrium (hanging) is at angle = -theta0
    double prev = sim.tools[0].angle + theta0;
    std::vector<double> up_crossings;
    while (sim.time() < periods * r.period_small) {
        const double t_prev = sim.time();
        sim.step();
        const Tool& t = sim.tools[0];
        r.max_energy_error = std::max(r.max_energy_error, std::abs(energy(t) - E0));
        r.max_reported_error = std::max(r.max_reported_error, std::abs(t.pendulum_energy(sim.options.gravity) - energy(t)));
        const double now = t.angle + theta0;
        if (prev < 0 && now >= 0) up_crossings.push_back(t_prev + sim.dt() * (-prev) / (now - prev));
        prev = now;
    }
    REQUIRE(sim.tools[0].touching[0] == 0);
    if (up_crossings.size() >= 2) r.period = up_crossings[1] - up_crossings[0];
    return r;
}

}  // namespace

TEST_CASE("a free pendulum tool conserves energy and swings with the compound-pendulum period", "[tool][pendulum]") {
    SECTION("released from 60 degrees: energy constant over a full swing") {
        const PendulumRun r = pendulum(60 * kDeg, 1.3);  // 60 deg period = 1.073 x small-amplitude period
        // 0.1 % (issue) of the energy exchanged in the swing, M g d (1 - cos theta0) (E0 itself is 0: the
        // release pose is the potential reference). The leapfrog's half-step omega makes the energy
        // fluctuate by O(omega dt) ~ 4e-4 of it (observed 1.8e-4).
        CHECK(r.max_energy_error < 1e-3 * r.energy_scale);
        // and the tool's own account (used by the cutting energy balance) is that energy to round-off
        CHECK(r.max_reported_error < 1e-9 * r.energy_scale);
    }
    SECTION("released from 5 degrees: period 2 pi sqrt(I / (M g d))") {
        const PendulumRun r = pendulum(5 * kDeg, 2.5);
        // Finite amplitude lengthens the period by theta0^2/16 = 4.8e-4 (the next term, 11 theta0^4/3072,
        // is 2e-7); leapfrog phase error (omega dt)^2/24 ~ 1e-8; the crossings are interpolated
        // linearly within a step of 6e-5 of the period. Tolerance 1e-4 (the issue asks for 1 %): it
        // sees the amplitude term, so the period is checked to second order in theta0.
        CHECK(r.period == Approx(r.period_small * (1 + 5 * kDeg * 5 * kDeg / 16)).epsilon(1e-4));
    }
}
