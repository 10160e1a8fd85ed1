// Linear static solution of the bonded network (core/linear_static.h) and the initial slopes of the
// virtual bending and compression tests.
#include "beam_fixtures.h"
#include "core/lab.h"
#include "core/lab_detail.h"  // the specimen/tool set-up helpers of the lab, to mirror the press protocol
#include "core/linear_static.h"

#include <catch2/catch.hpp>

#include <cmath>
#include <cstdio>

using namespace stalk;

namespace {

/// Straight chain of `n` touching spheres of radius R along the unit direction `a`, from the origin.
Simulation make_chain_along(int n, double R, const Vec3& a, const BondMaterial& mat) {
    Simulation sim;
    for (int k = 0; k < n; ++k) sim.state.add_sphere(2.0 * R * k * a, R, 1000.0, k);
    for (int k = 0; k + 1 < n; ++k) sim.bonds.add(sim.state, k, k + 1, mat, BondLimits{});
    sim.options.contacts = false;
    return sim;
}

Quat small_rotation(const Vec3& theta) {
    const double a = theta.norm();
    return a > 0 ? Quat(Eigen::AngleAxisd(a, theta / a)) : Quat::Identity();
}

/// Nodal load vector K d of one bond at the given state: minus what the bond exerts on its particles.
Eigen::Matrix<double, 12, 1> bond_nodal_loads(const Vec3& xi, const Vec3& xj, const Quat& qi, const Quat& qj,
                                              const Quat& ref_i, const Quat& ref_j, const BondSection& s) {
    const BondKinematics k{xi, xj, qi, qj, Vec3::Zero(), Vec3::Zero(), Vec3::Zero(), Vec3::Zero(), ref_i, ref_j};
    const BondLoads l = timoshenko_bond_loads(k, s, BondLimits{}, TensionCriterion::OuterFibre);
    Eigen::Matrix<double, 12, 1> f;
    f << l.force_on_j, -l.moment_on_i, -l.force_on_j, -l.moment_on_j;
    return f;
}

}  // namespace

TEST_CASE("linear static: cantilever chain reproduces the Timoshenko closed form", "[linear_static]") {
    BondMaterial mat;  // E = 1 GPa, nu = 0.3, lambda = 1, f_s = 10/9
    const double R = 1e-3;
    const int n = 11;
    for (const Vec3& axis : {Vec3(Vec3::UnitX()), Vec3(Vec3(1, 2, 3).normalized()), Vec3(Vec3(0, -1, 0))}) {
        Simulation sim = make_chain_along(n, R, axis, mat);
        const double E = mat.youngs_modulus, G = E / (2 * (1 + mat.poisson));
        const double A = M_PI * R * R, I = M_PI * std::pow(R, 4) / 4, J = 2 * I, kappa = 1.0 / mat.shear_form_factor;
        const double L = 2 * R * (n - 1);
        const std::uint32_t tip = n - 1;
        // a transverse direction
        const Vec3 t = axis.unitOrthogonal();
        const double P = 0.37;
        // Tolerances 1e-9: the chain's linear static solution is the discrete Timoshenko beam, which for
        // end loads is exact (the bond element is the exact Timoshenko element), so what remains is the
        // LDLT solve's round-off, ~1e-13 relative for these 6n unknowns; 1e-9 leaves room for the
        // conditioning (the residual is checked to 1e-12 below).
        {
            const LinearStaticResult r = solve_linear_static(sim, {PointLoad{tip, P * t, Vec3::Zero()}}, clamp(0));
            const double expect = P * L * L * L / (3 * E * I) + P * L / (kappa * G * A);
            CHECK(r.u[tip].dot(t) == Approx(expect).epsilon(1e-9));
            CHECK(r.u[tip].dot(axis) == Approx(0).margin(1e-9 * expect));
            CHECK(r.theta[tip].dot(axis.cross(t)) == Approx(P * L * L / (2 * E * I)).epsilon(1e-9));
            CHECK(r.relative_residual < 1e-12);
            // the reaction at the clamp balances the load
            CHECK((r.reaction_force[0] + P * t).norm() < 1e-9 * P);
        }
        {  // axial and torsion
            const LinearStaticResult r =
                solve_linear_static(sim, {PointLoad{tip, P * axis, 0.01 * axis}}, clamp(0));
            CHECK(r.u[tip].dot(axis) == Approx(P * L / (E * A)).epsilon(1e-9));
            CHECK(r.theta[tip].dot(axis) == Approx(0.01 * L / (G * J)).epsilon(1e-9));
        }
        {  // end moment: theta = ML/EI, deflection ML^2/(2EI) (no shear)
            const double M = 1e-3;
            const Vec3 m = axis.cross(t);
            const LinearStaticResult r = solve_linear_static(sim, {PointLoad{tip, Vec3::Zero(), M * m}}, clamp(0));
            CHECK(r.theta[tip].dot(m) == Approx(M * L / (E * I)).epsilon(1e-9));
            CHECK(r.u[tip].dot(t) == Approx(M * L * L / (2 * E * I)).epsilon(1e-9));
        }
        // a free chain is singular
        CHECK_THROWS_AS(solve_linear_static(sim, {PointLoad{tip, P * t, Vec3::Zero()}}, pin(0)), std::runtime_error);
    }
}

TEST_CASE("linear static: simply supported chain (z supports + planar rigid constraints)", "[linear_static]") {
    // Three-point bending of a straight chain supported in z only at both ends: the extra x/y constraints
    // must carry no reaction, and the mid deflection is P L^3/(48 EI) + P L/(4 kappa G A).
    BondMaterial mat;
    const double R = 1e-3;
    const int n = 21;
    Simulation sim = make_chain_along(n, R, Vec3::UnitX(), mat);
    const double E = mat.youngs_modulus, G = E / (2 * (1 + mat.poisson));
    const double A = M_PI * R * R, I = M_PI * std::pow(R, 4) / 4, kappa = 1.0 / mat.shear_form_factor;
    const double L = 2 * R * (n - 1);
    // torsion about the chain axis is a free mode for z supports on the axis: remove it at one end
    std::vector<DofConstraint> extra = planar_rigid_constraints(0, n - 1);
    extra.push_back(DofConstraint{0, Vec3::UnitX(), true});
    const double c = linear_static_compliance(sim, {n / 2}, -Vec3::UnitZ(), {0, n - 1}, extra);
    CHECK(c == Approx(L * L * L / (48 * E * I) + L / (4 * kappa * G * A)).epsilon(1e-9));
    std::vector<DofConstraint> cons = extra;
    cons.push_back(DofConstraint{0, Vec3::UnitZ(), false});
    cons.push_back(DofConstraint{n - 1, Vec3::UnitZ(), false});
    const LinearStaticResult r = solve_linear_static(sim, {PointLoad{n / 2, -Vec3::UnitZ(), Vec3::Zero()}}, cons);
    CHECK(std::abs(r.reaction_force[0].x()) < 1e-12);
    CHECK(std::abs(r.reaction_force[0].y()) < 1e-12);
    CHECK(std::abs(r.reaction_force[n - 1].y()) < 1e-12);
    CHECK(r.reaction_force[0].z() == Approx(0.5).epsilon(1e-9));
}

TEST_CASE("linear static: element stiffness is the linearisation of the bond force law", "[linear_static]") {
    BondMaterial mat;
    mat.youngs_modulus = 2e9;
    mat.poisson = 0.27;
    mat.radius_multiplier = 0.8;
    ParticleState s;
    s.add_sphere(Vec3(0.1e-3, -0.2e-3, 0.3e-3), 1.2e-3, 1000);
    s.add_sphere(Vec3(0.1e-3, -0.2e-3, 0.3e-3) + 2.1e-3 * Vec3(0.3, -0.5, 0.81).normalized(), 1.0e-3, 1000);
    s.q[0] = small_rotation(Vec3(0.3, 0.1, -0.2));
    s.q[1] = small_rotation(Vec3(-0.4, 0.7, 0.1));
    BondSet bonds;
    bonds.add(s, 0, 1, mat, BondLimits{});
    const BondSection& sec = bonds.section[0];
    // after a large rigid motion of the pair (frame objectivity)
    const Quat Qr = small_rotation(Vec3(0.9, -1.3, 0.4));
    const Vec3 shift(0.01, 0.02, -0.03);
    for (int pose = 0; pose < 2; ++pose) {
        Vec3 xi = s.x[0], xj = s.x[1];
        Quat qi = s.q[0], qj = s.q[1];
        if (pose == 1) {
            xi = Qr * xi + shift;
            xj = Qr * xj + shift;
            qi = Qr * qi;
            qj = Qr * qj;
        }
        const Matrix12d K = bond_stiffness_global(sec, xi, xj, qi, qj, bonds.ref_i[0], bonds.ref_j[0]);
        Matrix12d Kfd;
        const double hu = 1e-9, hr = 1e-6;
        for (int c = 0; c < 12; ++c) {
            Eigen::Matrix<double, 12, 1> fp = Eigen::Matrix<double, 12, 1>::Zero(), fm = fp;
            for (int sgn : {1, -1}) {
                Vec3 a = xi, b = xj;
                Quat qa = qi, qb = qj;
                const int blk = c / 3, k = c % 3;
                const Vec3 e = Vec3::Unit(k);
                if (blk == 0) a += sgn * hu * e;
                if (blk == 1) qa = small_rotation(sgn * hr * e) * qa;
                if (blk == 2) b += sgn * hu * e;
                if (blk == 3) qb = small_rotation(sgn * hr * e) * qb;
                (sgn > 0 ? fp : fm) = bond_nodal_loads(a, b, qa, qb, bonds.ref_i[0], bonds.ref_j[0], sec);
            }
            Kfd.col(c) = (fp - fm) / (2 * ((c / 3) % 2 == 0 ? hu : hr));
        }
        // compare in consistent units: translations measured in bond lengths (all entries N m)
        Eigen::Matrix<double, 12, 1> sc;
        const double L = (xj - xi).norm();
        for (int c = 0; c < 12; ++c) sc[c] = (c / 3) % 2 == 0 ? L : 1.0;
        const Matrix12d Ks = sc.asDiagonal() * K * sc.asDiagonal(), Fs = sc.asDiagonal() * Kfd * sc.asDiagonal();
        INFO("pose " << pose << "\nK=\n" << Ks << "\nFD=\n" << Fs);
        // central differences with steps hu = 1e-9 m (5e-7 of the bond length) and hr = 1e-6 rad:
        // truncation O(h^2) ~ 1e-12 relative, round-off eps |F| / h, 1e-10 of K for an unloaded pose and
        // more where the pose preloads the bond (its force enters the difference); 1e-6 bounds both with
        // margin, and a wrong or missing term of K (material or geometric) is orders larger
        CHECK((Ks - Fs).norm() <= 1e-6 * Ks.norm());
        CHECK((K - K.transpose()).norm() <= 1e-12 * K.norm());
    }
}

// ---------------------------------------------------------------------------------------------------
// The virtual tests. The protocol of core/lab_press.cpp is mirrored here (same specimen, same tools,
// same motion) because TestRun does not expose particle positions; the mirror is checked against
// run_bending / run_compression sample by sample.
namespace {

struct Rig {
    Simulation sim;
    SpecimenInfo info;
    std::size_t press = 0;   ///< index of the moving tool
    AlignedVector<Vec3> x0;   ///< particle positions at initialisation
    /// Network deflection: mean downward displacement of `top` minus that of `bottom` [m].
    double deflection(const std::vector<std::uint32_t>& top, const std::vector<std::uint32_t>& bottom) const {
        auto mean_down = [&](const std::vector<std::uint32_t>& g) {
            double z = 0;
            for (std::uint32_t p : g) z -= sim.state.x[p].z() - x0[p].z();
            return g.empty() ? 0.0 : z / static_cast<double>(g.size());
        };
        return mean_down(top) - mean_down(bottom);
    }
};

Rig make_bending_rig(const SpecimenSpec& spec, const MaterialSpec& mat, const BendingProtocol& p, std::uint64_t seed,
                     const RunOptions& opt) {
    Rig r;
    r.sim = detail::make_specimen_simulation(spec, mat, seed, opt, r.info);
    r.sim.options.time_step_fraction = p.time_step_fraction;  // as run_bending
    detail::add_bending_tools(r.sim, spec, mat, p);  // supports touching the specimen, anvil on top (tools 0, 1, 2)
    r.press = 2;
    return r;
}

Rig make_compression_rig(const SpecimenSpec& spec, const MaterialSpec& mat, std::uint64_t seed, const RunOptions& opt) {
    Rig r;
    r.sim = detail::make_specimen_simulation(spec, mat, seed, opt, r.info);
    const double zb = detail::bottom_surface(r.sim.state), zt = detail::top_surface(r.sim.state);
    r.sim.tools.push_back(make_plane("lower_plate", Vec3(0, 0, zb), Vec3::UnitZ(), mat.tool));
    r.sim.tools.push_back(make_plane("upper_plate", Vec3(0, 0, zt), -Vec3::UnitZ(), mat.tool));
    r.press = 1;
    return r;
}

/// Particles nearest to a tool's surface (within `tol` of the smallest gap) and their contact normals
/// (unit, from the tool towards the particle).
struct ToolContactSet {
    std::vector<std::uint32_t> particles;
    std::vector<Vec3> normals;
    double gap = 0;  ///< smallest initial gap [m]
};
ToolContactSet first_contacts(const Simulation& sim, const Tool& tool, double tol) {
    const ParticleState& s = sim.state;
    std::vector<double> gaps(s.size(), INFINITY);
    std::vector<Vec3> normals(s.size(), Vec3::Zero());
    double gmin = INFINITY;
    for (std::size_t p = 0; p < s.size(); ++p) {
        Vec3 n;
        double d;
        if (!tool.closest(s.x[p], 1.0, n, d)) continue;
        gaps[p] = d - s.radius[p];
        normals[p] = n;
        gmin = std::min(gmin, gaps[p]);
    }
    ToolContactSet out;
    out.gap = gmin;
    for (std::size_t p = 0; p < s.size(); ++p)
        if (gaps[p] <= gmin + tol) {
            out.particles.push_back(static_cast<std::uint32_t>(p));
            out.normals.push_back(normals[p]);
        }
    return out;
}

struct Sample {
    double travel = 0, force = 0, deflection = 0, kinetic_ratio = 0;
};

/// Mirror of run_press (loading branch only, unload = false): the tool moves down by `travel` at `speed`.
/// Samples every `dx` of travel: tool force, network deflection = mean downward displacement of the
/// `top` particles minus that of the `bottom` particles.
std::vector<Sample> run_loading(Rig& r, double travel, double speed, double dx, const std::vector<std::uint32_t>& top,
                                const std::vector<std::uint32_t>& bottom) {
    Simulation& sim = r.sim;
    const double t_load = travel / speed;
    sim.tools[r.press].programme = {MotionSegment{t_load, Vec3(0, 0, -speed)}};
    sim.initialize();
    r.x0 = sim.state.x;
    std::vector<Sample> out;
    auto sample = [&](double tr) {
        const EnergyAccount& e = sim.update_energy();
        out.push_back(Sample{tr, sim.tools[r.press].force.z(), r.deflection(top, bottom),
                             e.kinetic_to_strain_ratio()});
    };
    double next_sample = 0;
    bool turned = false;
    while (sim.time() < t_load) {
        sim.step();
        const double tr = -sim.tools[r.press].displacement.z();
        if (!turned && sim.time() >= t_load) {
            turned = true;
            sample(tr);
        } else if (tr >= next_sample) {
            sample(tr);
            next_sample += dx;
        }
    }
    return out;
}

MaterialSpec unbreakable_material() {
    MaterialSpec mat;
    mat.strength.mean_compressive = mat.strength.mean_tensile = mat.strength.mean_shear = 1e15;
    mat.strength.cov_compressive = mat.strength.cov_tensile = mat.strength.cov_shear = 0;
    return mat;
}

/// CoV 0, strengths far above anything reached in the initial range, and frictionless tool contacts.
/// Friction is switched off (particle and tool material: the pair coefficient is the mean of the two)
/// because the linear static model loads the network with point forces along the contact normals:
/// with friction the tools also restrain the contact particles tangentially (the anvil holds the top
/// fibre, the supports the bottom fibre: arch action), a stiffening that is not part of the bond
/// network. Measured with the default friction (pair mu = 0.249): +2..4 % in bending, +2 % in
/// compression (history dependent: stick-slip of the contacts).
MaterialSpec stiffness_material() {
    MaterialSpec mat = unbreakable_material();
    mat.particle.friction = mat.particle.rolling_friction = 0;
    mat.tool.friction = mat.tool.rolling_friction = 0;
    return mat;
}

/// Slope of a line through the origin, force = k deflection, fitted to the samples whose deflection is
/// at least `from` times the last one (the first contact is an impact: its transient is left out).
double slope_through_origin(const std::vector<Sample>& c, double from, double* max_kinetic_ratio) {
    const double d_end = c.back().deflection;
    double sxy = 0, sxx = 0, kr = 0;
    for (const Sample& s : c)
        if (s.deflection >= from * d_end && s.force > 0) {
            sxy += s.force * s.deflection;
            sxx += s.deflection * s.deflection;
            kr = std::max(kr, s.kinetic_ratio);
        }
    if (max_kinetic_ratio) *max_kinetic_ratio = kr;
    return sxx > 0 ? sxy / sxx : NAN;
}

/// The mirror reproduces the lab run: same samples, same forces.
void check_mirror(const std::vector<Sample>& mirror, const TestRun& real, double x_scale) {
    REQUIRE(mirror.size() == real.curve.size());
    double fmax = 0;
    for (const CurveSample& c : real.curve) fmax = std::max(fmax, std::abs(c.force));
    for (std::size_t k = 0; k < mirror.size(); ++k) {
        INFO("sample " << k << " (lab_press.cpp changed? update the mirror in this test)");
        CHECK(mirror[k].travel * x_scale == Approx(real.curve[k].x).margin(1e-15));
        CHECK(mirror[k].force == Approx(real.curve[k].force).margin(1e-9 * fmax));
    }
}

/// Mean downward displacement of a group of particles in a linear static solution [m].
double mean_down(const LinearStaticResult& r, const std::vector<std::uint32_t>& g) {
    double z = 0;
    for (std::uint32_t q : g) z -= r.u[q].z();
    return g.empty() ? 0.0 : z / static_cast<double>(g.size());
}

/// Loads along the tool normals at the loaded particles (equal magnitudes, total z force = -1 N) and
/// roller supports along the support normals (u.n = 0, free tangentially: frictionless contacts), plus
/// `extra`; returns the network deflection per newton (mean downward displacement of `loaded` minus
/// that of `supported`) [m/N].
double contact_compliance(const Simulation& sim, const ToolContactSet& loaded, const std::vector<ToolContactSet>& supports,
                          const std::vector<DofConstraint>& extra, LinearStaticResult* out = nullptr) {
    double zsum = 0;
    for (const Vec3& n : loaded.normals) zsum -= n.z();
    std::vector<PointLoad> loads;
    for (std::size_t k = 0; k < loaded.particles.size(); ++k)
        loads.push_back(PointLoad{loaded.particles[k], loaded.normals[k] / zsum, Vec3::Zero()});
    std::vector<DofConstraint> cons = extra;
    std::vector<std::uint32_t> sup;
    for (const ToolContactSet& s : supports)
        for (std::size_t k = 0; k < s.particles.size(); ++k) {
            cons.push_back(DofConstraint{s.particles[k], s.normals[k], false});
            sup.push_back(s.particles[k]);
        }
    const LinearStaticResult r = solve_linear_static(sim, loads, cons);
    if (out) *out = r;
    return mean_down(r, loaded.particles) - mean_down(r, sup);
}

/// Least-squares tangent dF/dx of a lab curve over its last `window` of x (loading branch) [N per x unit].
double raw_tangent(const TestRun& run, double window) {
    const double x_end = run.curve.back().x;
    double sx = 0, sy = 0, sxx = 0, sxy = 0;
    int n = 0;
    for (const CurveSample& c : run.curve)
        if (c.branch == 0 && c.x >= x_end - window) {
            sx += c.x;
            sy += c.force;
            sxx += c.x * c.x;
            sxy += c.x * c.force;
            ++n;
        }
    return n > 1 ? (n * sxy - sx * sy) / (n * sxx - sx * sx) : NAN;
}

std::vector<std::uint32_t> concat(const std::vector<std::uint32_t>& a, const std::vector<std::uint32_t>& b) {
    std::vector<std::uint32_t> c = a;
    c.insert(c.end(), b.begin(), b.end());
    return c;
}

}  // namespace

TEST_CASE("lab stiffness: initial bending slope = linear static solution of the bonded network", "[lab_stiffness]") {
    const SpecimenSpec spec;  // ring18, 46 rings of 18 spheres
    const MaterialSpec mat = stiffness_material();
    BendingProtocol p;
    // Quasi-static: the anvil first closes a 141 um gap to the specimen (contact at the two rings next to
    // x = 0), then ~100 um of travel load it to ~6 N (network deflection ~74 um, 0.07 % of the span:
    // geometrically linear; bond stresses far below any strength). The first contact is an impact on the
    // free specimen that rings the bending mode (period ~1 ms); at 5 mm/s with local damping 0.7 the
    // kinetic energy is below 0.2 % of the elastic energy over the second half of the loading, which is
    // where the slope is fitted (10 mm/s: 1.2 %, slope +1.2 %; 5 mm/s: +0.3 %).
    p.speed = 0.005;
    p.end_displacement = 0.24e-3;
    p.unload = false;
    p.sample_every = p.end_displacement / 100;
    RunOptions opt;
    opt.simulation.local_damping = 0.7;
    const std::uint64_t seed = 7;

    const TestRun real = run_bending(spec, mat, p, seed, opt);
    REQUIRE(real.breaks.empty());

    Rig r = make_bending_rig(spec, mat, p, seed, opt);
    const double R = r.info.sphere_radius;
    const ToolContactSet anvil = first_contacts(r.sim, r.sim.tools[2], 1e-6 * R);
    const ToolContactSet left = first_contacts(r.sim, r.sim.tools[0], 1e-6 * R);
    const ToolContactSet right = first_contacts(r.sim, r.sim.tools[1], 1e-6 * R);
    REQUIRE(anvil.particles.size() == 4);  // two spheres of each of the two rings next to mid-span
    REQUIRE(left.particles.size() == 2);   // two spheres of the ring nearest to each support
    REQUIRE(right.particles.size() == 2);
    const std::vector<std::uint32_t> sup = concat(left.particles, right.particles);

    // Linear static solution at the initial configuration.
    // (a) like with like: loads along the anvil contact normals (tilted 12 deg: the contact spheres sit
    //     at x = +-d/2 under the anvil), supports = rollers along the support normals (tilt 1.6 deg);
    //     the tilted rollers fix x and the yaw, only the y translation is left: u_y = 0 at one support
    //     sphere (no y forces anywhere: zero reaction).
    LinearStaticResult ls;
    const double c_contact = contact_compliance(r.sim, anvil, {left, right}, {DofConstraint{sup[0], Vec3::UnitY(), false}}, &ls);
    CHECK(std::abs(ls.reaction_force[sup[0]].y()) < 1e-9);
    CHECK(ls.relative_residual < 1e-10);
    // (b) the textbook idealisation: vertical loads, supports fixed in z only, and the three in-plane
    //     rigid motions removed by u_x = 0 at one support sphere and u_y = 0 at one sphere of each
    //     support (statically determinate: the loads have no x, y resultant and no z moment).
    const double c_vertical = linear_static_compliance(r.sim, anvil.particles, -Vec3::UnitZ(), sup,
                                                       planar_rigid_constraints(left.particles[0], right.particles[0]));
    const double k_ls = 1.0 / c_contact, k_vertical = 1.0 / c_vertical;

    const std::vector<Sample> c = run_loading(r, p.end_displacement, p.speed, p.sample_every, anvil.particles, sup);
    check_mirror(c, real, 1.0);
    // the tools still touch exactly the spheres the loads and supports were put on
    for (std::size_t t = 0; t < 3; ++t) {
        const ToolContactSet& set = t == 0 ? left : (t == 1 ? right : anvil);
        std::size_t touching = 0;
        for (std::uint8_t v : r.sim.tools[t].touching) touching += v;
        CHECK(touching == set.particles.size());
        for (std::uint32_t q : set.particles) CHECK(r.sim.tools[t].touching[q] == 1);
    }

    double kr = 0;
    const double k_sim = slope_through_origin(c, 0.5, &kr);
    // Tolerance 1 % (the issue asks for 5 %). The network is the same on both sides (K is the linearisation
    // of the bond law, checked above by finite differences), so what remains is (i) inertia: the residual
    // ringing of the bending mode, +0.3 % in the fit at this speed; (ii) geometric nonlinearity, ~0.1 %
    // at 74 um; (iii) the contact normals turning as the spheres move, < 0.1 %. A static relaxation (done
    // while writing this test) gave 81.25 N/mm at 8 um and 81.20 N/mm at 40 um against 81.27 N/mm, so
    // the sum, about 0.5 %, is inside 1 % (measured +0.28 %).
    CHECK(kr < 1e-2);
    CHECK(k_sim == Approx(k_ls).epsilon(0.01));
    std::printf("[lab_stiffness] bending: simulated %.2f N/mm (max kinetic ratio %.2g), linear static %.2f N/mm "
                "(contact normals) / %.2f N/mm (vertical loads, z supports); ratio %.4f\n",
                k_sim * 1e-3, kr, k_ls * 1e-3, k_vertical * 1e-3, k_sim / k_ls);
    std::printf("[lab_stiffness] bending: raw lab curve (force against anvil travel, Hertz contacts in series) %.2f N/mm "
                "over the last 40 um\n",
                raw_tangent(real, 40e-6) * 1e-3);
}

TEST_CASE("lab stiffness: initial compression slope = linear static solution of the bonded network", "[lab_stiffness]") {
    const SpecimenSpec spec;
    const MaterialSpec mat = stiffness_material();
    CompressionProtocol p;
    // The plates touch the specimen from the start (no gap); 30 um of travel reach ~37 N (network
    // deflection 22 um, 0.12 % of D). The ring ovalisation mode is fast (~0.6 ms): 5 mm/s is quasi-static.
    p.speed = 0.005;
    p.end_deflection = 30e-6 / spec.diameter;
    p.unload = false;
    p.sample_every = p.end_deflection / 50;
    RunOptions opt;
    opt.simulation.local_damping = 0.7;
    const std::uint64_t seed = 7;

    const TestRun real = run_compression(spec, mat, p, seed, opt);
    REQUIRE(real.breaks.empty());

    Rig r = make_compression_rig(spec, mat, seed, opt);
    const double R = r.info.sphere_radius;
    const ToolContactSet top = first_contacts(r.sim, r.sim.tools[1], 1e-6 * R);
    const ToolContactSet bottom = first_contacts(r.sim, r.sim.tools[0], 1e-6 * R);
    REQUIRE(top.particles.size() == 2 * r.info.sections);  // two spheres of every ring on each plate
    REQUIRE(bottom.particles.size() == 2 * r.info.sections);
    // Plates are flat: loads and supports along z. Rigid motions left: x, y and yaw, removed by u_x = 0
    // at the first bottom sphere and u_y = 0 at the first and last (other end of the specimen): zero
    // reactions, the loads have no x, y resultant and no z moment.
    const double c_ls = linear_static_compliance(r.sim, top.particles, -Vec3::UnitZ(), bottom.particles,
                                                 planar_rigid_constraints(bottom.particles.front(), bottom.particles.back()));
    const double k_ls = 1.0 / c_ls;

    const std::vector<Sample> c = run_loading(r, p.end_deflection * spec.diameter, p.speed,
                                              p.sample_every * spec.diameter, top.particles, bottom.particles);
    check_mirror(c, real, 1.0 / spec.diameter);
    for (std::size_t t = 0; t < 2; ++t) {
        std::size_t touching = 0;
        for (std::uint8_t v : r.sim.tools[t].touching) touching += v;
        CHECK(touching == 2 * r.info.sections);
    }
    double kr = 0;
    const double k_sim = slope_through_origin(c, 0.25, &kr);
    // Tolerance 1 %: as for bending; here the transient is shorter and the measured difference is
    // -0.2 % (a static relaxation at 22 um gave 1686.4 N/mm against 1689.9 N/mm).
    CHECK(kr < 1e-2);
    CHECK(k_sim == Approx(k_ls).epsilon(0.01));
    std::printf("[lab_stiffness] compression: simulated %.1f N/mm (max kinetic ratio %.2g), linear static %.1f N/mm "
                "(%.2f N/mm per ring); ratio %.4f\n",
                k_sim * 1e-3, kr, k_ls * 1e-3, k_ls * 1e-3 / r.info.sections, k_sim / k_ls);
    std::printf("[lab_stiffness] compression: raw lab curve (force against plate travel) %.1f N/mm over the last 10 um\n",
                raw_tangent(real, 10e-6 / spec.diameter) * 1e-3 / spec.diameter);
}

TEST_CASE("lab stiffness: the tube's bending stiffness against beam theory", "[lab_stiffness]") {
    // The Timoshenko beam estimate of the three-point bending stiffness of the ring18 tube against the
    // linear static network under two load cases (the figures the README quotes are printed).
    const SpecimenSpec spec;
    const MaterialSpec mat = stiffness_material();
    const BendingProtocol p;
    RunOptions opt;
    Rig r = make_bending_rig(spec, mat, p, 7, opt);
    const ParticleState& s = r.sim.state;
    const double R = r.info.sphere_radius, d = 2 * R, rc = r.info.ring_radius;
    const int per = spec.ring_particles;
    // Effective section from the bonds. Axial bonds (same sphere of consecutive rings) are the fibres:
    // EA_b = k_axial L0 each, at the sphere centres; each also bends with EI_b = (k_near - k_far) L0 / 2.
    double EA_z2 = 0, EI_own = 0, EIb_ring = 0, phi_ring = 0;
    int n_ring = 0;
    for (std::size_t b = 0; b < r.sim.bonds.size(); ++b) {
        const std::uint32_t i = r.sim.bonds.pi[b], j = r.sim.bonds.pj[b];
        const BondSection& sec = r.sim.bonds.section[b];
        const bool axial = s.group[i] != s.group[j];
        if (axial && s.group[i] == 0) {  // one cross-section's worth of fibres
            EA_z2 += sec.k_axial * sec.L0 * s.x[i].z() * s.x[i].z();
            EI_own += 0.5 * (sec.k_near - sec.k_far) * sec.L0;
        } else if (!axial) {
            EIb_ring += 0.5 * (sec.k_near - sec.k_far) * sec.L0;
            phi_ring += sec.phi;
            ++n_ring;
        }
    }
    EIb_ring /= n_ring;
    phi_ring /= n_ring;
    const double EI = EA_z2 + EI_own;
    // Shear: no diagonals, so the wall carries shear as a Vierendeel grid (square cells of side d,
    // identical rigid-jointed members, end rotations equal at each node): shear flow per unit shear strain
    // G t = 6 EI_b / (d^3 (1 + phi)); thin circular tube: shear area pi r t, so GA_s = pi r_c G t.
    const double Gt = 6 * EIb_ring / (d * d * d * (1 + phi_ring));
    const double GAs = M_PI * rc * Gt;
    // Span between the support rings, load shared by the two rings at x = +-d/2 (four-point formula).
    const double x_support = std::abs(s.x[first_contacts(r.sim, r.sim.tools[1], 1e-6 * R).particles[0]].x());
    const double L = 2 * x_support, a = x_support - 0.5 * d;  // support to load ring
    // deflection under the loads for P/2 at a from each support: (P/2) a^2 (3L - 4a) / (6 EI)... per unit P:
    const double c_bend = 0.5 * a * a * (3 * L - 4 * a) / (6 * EI);
    const double c_shear = 0.5 * a / GAs;
    const double k_beam = 1 / (c_bend + c_shear), k_euler = 1 / c_bend;

    // Network, point loads where the tools touch (as in the test above).
    const ToolContactSet anvil = first_contacts(r.sim, r.sim.tools[2], 1e-6 * R);
    const ToolContactSet left = first_contacts(r.sim, r.sim.tools[0], 1e-6 * R);
    const ToolContactSet right = first_contacts(r.sim, r.sim.tools[1], 1e-6 * R);
    const double k_point =
        1 / contact_compliance(r.sim, anvil, {left, right}, {DofConstraint{left.particles[0], Vec3::UnitY(), false}});
    // Network, beam-like loads: the load (down) on the two mid rings and the reactions (up) on the two
    // support rings applied as the thin-tube shear flow, tangential force ~ cos(angle from the neutral
    // axis) on every sphere of the ring, so the rings are not flattened by the load introduction.
    // Self-equilibrated: a statically determinate set of six constraints (zero reactions) removes the
    // rigid motions. Deflection = mean z of the mid rings minus mean z of the support rings.
    auto ring_of = [&](std::uint32_t q) { return s.group[q]; };
    const int mid_a = ring_of(anvil.particles[0]), mid_b = ring_of(anvil.particles[2]);
    const int sup_a = ring_of(left.particles[0]), sup_b = ring_of(right.particles[0]);
    std::vector<std::uint32_t> mid_ring, sup_ring;
    for (std::size_t q = 0; q < s.size(); ++q) {
        const int g = s.group[q];
        if (g == mid_a || g == mid_b) mid_ring.push_back(static_cast<std::uint32_t>(q));
        if (g == sup_a || g == sup_b) sup_ring.push_back(static_cast<std::uint32_t>(q));
    }
    // shear flow on a set of rings: total z force `fz` [N] shared equally by the rings in `ring`
    auto add_flow = [&](std::vector<PointLoad>& loads, const std::vector<std::uint32_t>& ring, double fz) {
        for (std::uint32_t q : ring) {
            const double ang = std::atan2(s.x[q].z(), s.x[q].y());
            const Vec3 t(0, -std::sin(ang), std::cos(ang));
            loads.push_back(PointLoad{q, fz * std::cos(ang) / (per / 2.0) / 2.0 * t, Vec3::Zero()});  // 2 rings
        }
    };
    const std::uint32_t A = sup_ring.front(), B = sup_ring.back();
    const std::uint32_t C = sup_ring[per / 4];  // same ring as A, a quarter turn away
    std::vector<DofConstraint> det = pin(A);
    det.push_back(DofConstraint{B, Vec3::UnitY(), false});
    det.push_back(DofConstraint{B, Vec3::UnitZ(), false});
    det.push_back(DofConstraint{C, Vec3::UnitZ(), false});
    // deflection of the two mid rings against the two support rings (means over all their spheres)
    auto ring_deflection = [&](const std::vector<PointLoad>& loads) {
        const LinearStaticResult lr = solve_linear_static(r.sim, loads, det);
        for (std::uint32_t q : {A, B, C}) CHECK(lr.reaction_force[q].norm() < 1e-9);
        return mean_down(lr, mid_ring) - mean_down(lr, sup_ring);
    };
    std::vector<PointLoad> flow;
    add_flow(flow, mid_ring, -1.0);
    add_flow(flow, sup_ring, 1.0);
    const double c_flow = ring_deflection(flow);
    const double k_flow = 1 / c_flow;
    // The network's own EI and GA_s: the same beam-like loading on a shorter span (support rings 6 closer
    // on each side, reactions on those rings) gives a second equation c = alpha(L)/EI + beta(L)/GA_s.
    double EI_net = 0, GAs_net = 0;
    {
        const int shift = 6;
        std::vector<std::uint32_t> sup2;
        for (std::size_t q = 0; q < s.size(); ++q)
            if (s.group[q] == sup_a + shift || s.group[q] == sup_b - shift) sup2.push_back(static_cast<std::uint32_t>(q));
        std::vector<PointLoad> flow2;
        add_flow(flow2, mid_ring, -1.0);
        add_flow(flow2, sup2, 1.0);
        const std::uint32_t A2 = sup2.front(), B2 = sup2.back(), C2 = sup2[per / 4];
        std::vector<DofConstraint> det2 = pin(A2);
        det2.push_back(DofConstraint{B2, Vec3::UnitY(), false});
        det2.push_back(DofConstraint{B2, Vec3::UnitZ(), false});
        det2.push_back(DofConstraint{C2, Vec3::UnitZ(), false});
        const LinearStaticResult l2 = solve_linear_static(r.sim, flow2, det2);
        const double c2 = mean_down(l2, mid_ring) - mean_down(l2, sup2);
        const double a1 = a, L1 = L, a2 = a - shift * d, L2 = L - 2 * shift * d;
        // c = [0.5 a^2 (3L - 4a)/6] x + [0.5 a] y, x = 1/EI, y = 1/GA_s
        Eigen::Matrix2d M;
        M << 0.5 * a1 * a1 * (3 * L1 - 4 * a1) / 6, 0.5 * a1, 0.5 * a2 * a2 * (3 * L2 - 4 * a2) / 6, 0.5 * a2;
        const Eigen::Vector2d xy = M.inverse() * Eigen::Vector2d(c_flow, c2);
        EI_net = 1 / xy[0];
        GAs_net = 1 / xy[1];
    }
    // the point-load solution split into: anvil spheres against their rings (local flattening under the
    // anvil) + mid rings against support rings (the beam part) + support rings against the support spheres
    LinearStaticResult lp;
    const double c_point_check =
        contact_compliance(r.sim, anvil, {left, right}, {DofConstraint{left.particles[0], Vec3::UnitY(), false}}, &lp);
    const std::vector<std::uint32_t> sup_spheres = concat(left.particles, right.particles);
    const double c_flat_anvil = mean_down(lp, anvil.particles) - mean_down(lp, mid_ring);
    const double c_beam_part = mean_down(lp, mid_ring) - mean_down(lp, sup_ring);
    const double c_flat_support = mean_down(lp, sup_ring) - mean_down(lp, sup_spheres);
    // (1) EI. The section estimate holds the cross-sections plane (the fibres' EA z^2 plus their own
    // bending): a kinematic constraint the network does not have, so by minimum potential energy it is
    // an upper bound; the rings' in-plane flexibility (shear lag) takes a few per cent (measured -2.5 %).
    CHECK(EI_net < EI);
    CHECK(EI_net > 0.95 * EI);
    // (2) GA_s. The Vierendeel estimate (inflection points at the members' mid-lengths) is an
    // approximation, not a bound: measured +19 %; checked within 30 % so that a wrong shear law of
    // the bonds (phi, the shear correction) or of the estimate shows.
    CHECK(GAs_net == Approx(GAs).epsilon(0.3));
    // (3) Saint-Venant: away from the load introduction the beam part of the point-load solution (mid
    // rings against support rings) is the beam-like solution (measured 0.08 %; 1 %).
    CHECK(c_beam_part == Approx(c_flow).epsilon(0.01));
    // (4) the concentrated load introduction can only add compliance, at the anvil and at the supports
    CHECK(k_point < k_flow);
    CHECK(c_flat_anvil > 0);
    CHECK(c_flat_support > 0);
    CHECK(c_point_check == Approx(1 / k_point).epsilon(1e-9));  // (the same solve twice: round-off)
    std::printf("[lab_stiffness] beam theory: EI_eff %.4f N m^2 (fibres %.4f + own bending %.4f), GA_s %.4g N "
                "(Vierendeel wall G t = %.4g N/m), span %.2f mm\n",
                EI, EA_z2, EI_own, GAs, Gt, L * 1e3);
    std::printf("[lab_stiffness] bending slopes: Euler-Bernoulli %.2f N/mm, Timoshenko %.2f N/mm (shear %.0f %% of the "
                "deflection); network with shear-flow loads %.2f N/mm; network with point loads at the tool contacts "
                "%.2f N/mm\n",
                k_euler * 1e-3, k_beam * 1e-3, 100 * c_shear / (c_bend + c_shear), k_flow * 1e-3, k_point * 1e-3);
    std::printf("[lab_stiffness] compliance [um/N]: beam-like loads %.4f; point loads %.4f = anvil spheres against "
                "their rings %.4f + mid rings against support rings %.4f + support rings against the support spheres %.4f\n",
                c_flow * 1e6, c_point_check * 1e6, c_flat_anvil * 1e6, c_beam_part * 1e6, c_flat_support * 1e6);
    std::printf("[lab_stiffness] network as a beam (two spans, beam-like loads): EI %.4f N m^2 (estimate %.4f), "
                "GA_s %.4g N (estimate %.4g)\n",
                EI_net, EI, GAs_net, GAs);
}
