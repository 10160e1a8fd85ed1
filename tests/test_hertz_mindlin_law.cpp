// Tests of the Hertz–Mindlin contact law (core/hertz_mindlin.h).
#include "core/hertz_mindlin.h"

#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

using namespace stalk;

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

ContactMaterial material(double e) {
    ContactMaterial m;
    m.youngs_modulus = 5.0e7;
    m.poisson = 0.3;
    m.restitution = e;
    m.friction = 0.4;
    m.rolling_friction = 0.02;
    return m;
}

constexpr double kRadius = 5e-3;     // [m]
constexpr double kDensity = 1200.0;  // [kg/m^3]
double sphere_mass() { return kDensity * 4.0 / 3.0 * std::numbers::pi * kRadius * kRadius * kRadius; }

struct ImpactResult {
    double contact_time = 0.0;
    double max_overlap = 0.0;
    double restitution = 0.0;
    double min_normal_force = kInf;
    double energy_error = 0.0;  // |KE0 - KE - E_el - dissipated| / KE0 at the end of contact
};

// Normal impact of the relative coordinate z (gap along +normal; overlap = -z) with effective mass
// m_eff, integrated with velocity Verlet (velocity for the dashpot predicted as v + a dt) at
// dt = t_c / 2000. Starts touching (z = 0) with approach speed v0 and stops when the overlap opens.
ImpactResult impact(const ContactPair& pair, double m_eff, double v0) {
    const double dt = hertz_contact_time(pair, v0) / 2000.0;
    auto accel = [&](double z, double v, ContactOutput* o) {
        ContactInput in;
        in.overlap = -z;
        in.normal = Vec3::UnitZ();
        in.v_rel = Vec3(0.0, 0.0, v);
        in.dt = dt;
        Vec3 spring = Vec3::Zero();
        const ContactOutput out = hertz_mindlin(pair, in, spring);
        if (o) *o = out;
        return out.force_on_i.z() / m_eff;
    };
    ImpactResult r;
    double z = 0.0, v = -v0, a = 0.0, t = 0.0, dissipated = 0.0, power_old = 0.0;
    const double ke0 = 0.5 * m_eff * v0 * v0;
    for (int step = 0; step < 1000000; ++step) {
        const double z_new = z + v * dt + 0.5 * a * dt * dt;
        ContactOutput out;
        const double a_new = accel(z_new, v + a * dt, &out);
        const double v_new = v + 0.5 * (a + a_new) * dt;
        dissipated += 0.5 * (power_old + out.damping_power) * dt;
        power_old = out.damping_power;
        if (z_new >= 0.0) {  // overlap closed: interpolate the crossing time
            r.contact_time = t + dt * (-z) / (z_new - z);
            r.restitution = v_new / v0;
            r.energy_error = std::abs(ke0 - 0.5 * m_eff * v_new * v_new - dissipated) / ke0;
            return r;
        }
        r.max_overlap = std::max(r.max_overlap, -z_new);
        r.min_normal_force = std::min(r.min_normal_force, out.normal_force);
        z = z_new, v = v_new, a = a_new, t += dt;
    }
    FAIL("impact did not end");
    return r;
}

}  // namespace

TEST_CASE("Hertz impact without damping matches the closed forms", "[hertz_mindlin]") {
    const double m = sphere_mass();
    const ContactMaterial mat = material(1.0);
    const ContactPair wall = make_contact_pair(mat, mat, kRadius, kInf, m, kInf);
    const ContactPair sphere = make_contact_pair(mat, mat, kRadius, kRadius, m, m);
    CHECK(wall.R_star == Approx(kRadius));
    CHECK(wall.m_star == Approx(m));
    CHECK(sphere.R_star == Approx(kRadius / 2));
    CHECK(sphere.m_star == Approx(m / 2));
    CHECK(wall.damping_coefficient == 0.0);
    for (const ContactPair* pair : {&wall, &sphere}) {
        for (double v0 : {0.1, 1.0}) {
            const ImpactResult r = impact(*pair, pair->m_star, v0);
            // Verlet error on this smooth conservative problem is O((dt/t_c)^2) ~ 1e-7 and the closed-form
            // constant 2.868 is rounded at 1e-4: 1e-3 (the issue asks for 2 %).
            CHECK(r.contact_time == Approx(hertz_contact_time(*pair, v0)).epsilon(1e-3));
            CHECK(r.max_overlap == Approx(hertz_max_overlap(*pair, v0)).epsilon(1e-3));
            CHECK(r.restitution == Approx(1.0).epsilon(1e-3));
            CHECK(r.energy_error < 1e-4);
        }
    }
}

TEST_CASE("Damped Hertz impact recovers the requested restitution exactly", "[hertz_mindlin]") {
    const double m = sphere_mass();
    for (double e : {0.5, 0.9}) {
        const ContactMaterial mat = material(e);
        const ContactPair wall = make_contact_pair(mat, mat, kRadius, kInf, m, kInf);
        const ContactPair sphere = make_contact_pair(mat, mat, kRadius, kRadius, m, m);
        for (const ContactPair* pair : {&wall, &sphere}) {
            for (double v0 : {0.1, 1.0}) {
                const ImpactResult r = impact(*pair, pair->m_star, v0);
                // The mapping is converged to ~1e-12; the remaining error is the time discretisation: the
                // dashpot uses a first-order predicted velocity, error ~ dt/t_c = 5e-4 << 2 %.
                CHECK(r.restitution == Approx(e).epsilon(5e-4));  // observed ~6e-5 (e = 0.5), ~8e-6 (e = 0.9)
                CHECK(r.min_normal_force >= 0.0);                 // never attractive
                // damping_power accounts for the loss: the energy lost by the impact (1 - e^2 of the
                // kinetic energy, 75 % at e = 0.5) equals the dissipation booked, up to the dashpot's
                // first-order velocity (the same dt/t_c = 5e-4 per step, not accumulating): 1e-2
                CHECK(r.energy_error < 1e-2);
            }
        }
    }
}

TEST_CASE("Restitution mapping round trip and comparison with EDEM's linear mapping", "[hertz_mindlin]") {
    for (double e : {0.05, 0.2, 0.5, 0.7, 0.9, 0.99, 1.0}) {
        const double beta = damping_for_restitution(e);
        CHECK(beta >= 0.0);
        CHECK(std::abs(restitution_for_damping(beta) - e) < 1e-8);
        CHECK(damping_for_restitution(e) == beta);  // cached, identical
    }
    CHECK(restitution_for_damping(0.0) == 1.0);
    // restitution decreases monotonically with damping
    double previous = 1.0;
    for (double beta = 0.05; beta < 3.0; beta += 0.25) {
        const double e = restitution_for_damping(beta);
        CHECK(e < previous);
        previous = e;
    }
    // EDEM's linear-spring mapping over-predicts e for the Hertz spring (the reason for the exact mapping):
    // its damping for e = 0.5 gives e = 0.5503 with the Hertz spring (0.54: 0.04 clear of 0.5, against
    // the exact mapping's round-trip error of 1e-8 above)
    CHECK(restitution_for_damping(edem_damping_for_restitution(0.5)) > 0.54);
    CHECK_THROWS_WITH(damping_for_restitution(0.0), Catch::Contains("restitution must be in (0, 1] (got 0)"));
    CHECK_THROWS_WITH(restitution_for_damping(-1.0), Catch::Contains("beta must be >= 0"));
}

TEST_CASE("Tangential force builds as S_t v t and saturates at mu F_n", "[hertz_mindlin]") {
    const double m = sphere_mass();
    const ContactMaterial mat = material(0.5);
    const ContactPair p = make_contact_pair(mat, mat, kRadius, kInf, m, kInf);
    const double d = 1e-5, v = 0.01, dt = 1e-6;
    ContactInput in;
    in.overlap = d;
    in.normal = Vec3::UnitZ();
    in.v_rel = Vec3(v, 0.0, 0.0);
    in.dt = dt;
    const double sqrt_Rd = std::sqrt(p.R_star * d);
    const double F_n = 4.0 / 3.0 * p.E_star * sqrt_Rd * d;
    const double S_t = 8.0 * p.G_star * sqrt_Rd;
    const double c_t = 2.0 * std::sqrt(5.0 / 6.0) * p.damping_coefficient * std::sqrt(S_t * p.m_star);
    const double F_max = p.friction * F_n;
    Vec3 spring = Vec3::Zero();
    bool saturated = false;
    for (int k = 1; k <= 4000; ++k) {
        const ContactOutput out = hertz_mindlin(p, in, spring);
        const double expected = S_t * v * k * dt + c_t * v;  // spring + dashpot while sticking
        REQUIRE(out.normal_force == Approx(F_n).epsilon(1e-12));
        REQUIRE(out.force_on_i.z() == Approx(F_n).epsilon(1e-12));
        REQUIRE(out.force_on_i.y() == 0.0);
        REQUIRE(out.force_on_i.x() < 0.0);  // opposes the relative sliding of i
        if (expected <= F_max) {
            REQUIRE_FALSE(out.sliding);
            REQUIRE(-out.force_on_i.x() == Approx(expected).epsilon(1e-10));
            REQUIRE(out.damping_power == Approx(c_t * v * v).epsilon(1e-10));
            REQUIRE(out.friction_power == 0.0);
        } else {
            saturated = true;
            REQUIRE(out.sliding);
            REQUIRE(-out.force_on_i.x() == Approx(F_max).epsilon(1e-12));
            // the spring never stores more than the Coulomb limit; it carries all of it once the
            // spring alone would exceed it (before that the dashpot supplies the rest)
            REQUIRE(S_t * spring.norm() <= F_max * (1 + 1e-12));
            // steady sliding: the spring (which grows by v dt per step as while sticking) reached the
            // cap at the previous step already, so all of v dt is slip and the spring stores nothing new
            if (S_t * v * (k - 1) * dt > F_max) {
                REQUIRE(S_t * spring.norm() == Approx(F_max).epsilon(1e-12));
                REQUIRE(out.friction_power == Approx(F_max * v).epsilon(1e-9));
            }
        }
    }
    CHECK(saturated);
    // the stored spring is rotated into a new tangent plane with its magnitude kept
    spring = Vec3(2e-6, 0.0, 0.0);
    in.normal = Vec3(1.0, 0.0, 1.0).normalized();
    in.v_rel.setZero();
    hertz_mindlin(p, in, spring);
    CHECK(spring.norm() == Approx(2e-6).epsilon(1e-12));
    CHECK(std::abs(spring.dot(in.normal)) < 1e-18);
    // losing contact resets the spring
    in.overlap = -1e-9;
    const ContactOutput none = hertz_mindlin(p, in, spring);
    CHECK(spring.norm() == 0.0);
    CHECK(none.force_on_i.norm() == 0.0);
}

TEST_CASE("Rolling torque is mu_r F_n R_i against the relative spin", "[hertz_mindlin]") {
    const double m = sphere_mass();
    const ContactMaterial mat = material(0.7);
    const ContactPair p = make_contact_pair(mat, mat, kRadius, 2 * kRadius, m, 8 * m);
    ContactInput in;
    in.overlap = 2e-5;
    in.normal = Vec3::UnitZ();
    in.w_rel = Vec3(0.0, 3.0, 4.0);
    in.dt = 1e-6;
    Vec3 spring = Vec3::Zero();
    const ContactOutput out = hertz_mindlin(p, in, spring);
    const double F_n = 4.0 / 3.0 * p.E_star * std::sqrt(p.R_star) * std::pow(in.overlap, 1.5);
    CHECK(out.rolling_torque_on_i.norm() == Approx(p.rolling_friction * F_n * kRadius).epsilon(1e-12));
    CHECK(out.rolling_torque_on_i.normalized().dot(-in.w_rel.normalized()) == Approx(1.0).epsilon(1e-12));
    CHECK(out.elastic_energy == Approx(8.0 / 15.0 * p.E_star * std::sqrt(p.R_star) * std::pow(in.overlap, 2.5)));
    in.w_rel = Vec3(0.0, 0.0, 0.1 * kRollingAngularSpeedThreshold);
    CHECK(hertz_mindlin(p, in, spring).rolling_torque_on_i.norm() == 0.0);
}

TEST_CASE("Normal force is never attractive", "[hertz_mindlin]") {
    const double m = sphere_mass();
    const ContactPair p = make_contact_pair(material(0.1), material(0.3), kRadius, kRadius, m, m);
    for (double d = 1e-9; d < 1e-3; d *= 3.0) {
        for (double v_n = -10.0; v_n <= 10.0; v_n += 0.5) {
            ContactInput in;
            in.overlap = d;
            in.normal = Vec3(0.0, 0.6, 0.8);
            in.v_rel = v_n * in.normal + Vec3(0.3, 0.0, 0.0);
            in.dt = 1e-6;
            Vec3 spring = Vec3::Zero();
            const ContactOutput out = hertz_mindlin(p, in, spring);
            REQUIRE(out.normal_force >= 0.0);
            REQUIRE(out.force_on_i.dot(in.normal) >= -1e-12 * (1.0 + out.force_on_i.norm()));
            REQUIRE(out.damping_power >= 0.0);
            REQUIRE(out.friction_power >= 0.0);
        }
    }
}

TEST_CASE("Validation names the offending field", "[hertz_mindlin]") {
    ContactMaterial m;
    CHECK_NOTHROW(validate(m, "mat"));
    auto bad = [](auto mutate, const char* message) {
        ContactMaterial m;
        mutate(m);
        CHECK_THROWS_WITH(validate(m, "mat"), Catch::Contains(message));
    };
    bad([](ContactMaterial& c) { c.youngs_modulus = -1.0; }, "mat.youngs_modulus must be > 0 and finite (got -1)");
    bad([](ContactMaterial& c) { c.poisson = 0.5; }, "mat.poisson must be in (-1, 0.5) (got 0.5)");
    bad([](ContactMaterial& c) { c.poisson = -1.0; }, "mat.poisson must be in (-1, 0.5) (got -1)");
    bad([](ContactMaterial& c) { c.restitution = 0.0; }, "mat.restitution must be in (0, 1] (got 0)");
    bad([](ContactMaterial& c) { c.restitution = 1.5; }, "mat.restitution must be in (0, 1] (got 1.5)");
    bad([](ContactMaterial& c) { c.friction = -0.1; }, "mat.friction must be >= 0 (got -0.1)");
    bad([](ContactMaterial& c) { c.rolling_friction = -0.2; }, "mat.rolling_friction must be >= 0 (got -0.2)");
    CHECK_THROWS_WITH(make_contact_pair(m, m, 0.0, 1.0, 1.0, 1.0), Catch::Contains("R_i must be > 0"));
    CHECK_THROWS_WITH(make_contact_pair(m, m, 1.0, 1.0, 1.0, -1.0), Catch::Contains("m_j must be > 0"));
}

TEST_CASE("Closed-form helpers", "[hertz_mindlin]") {
    // Rayleigh step for R = 1 mm, rho = 2500, G = 1e8, nu = 0.25
    CHECK(rayleigh_time_step(1e-3, 2500.0, 1e8, 0.25) ==
          Approx(std::numbers::pi * 1e-3 * std::sqrt(2500.0 / 1e8) / (0.1631 * 0.25 + 0.8766)));
    ContactPair p;
    p.E_star = 1e8, p.R_star = 1e-3, p.m_star = 1e-5;
    CHECK(hertz_contact_time(p, 1.0) == Approx(2.868 * std::pow(1e-10 / (1e-3 * 1e16), 0.2)));
    CHECK(hertz_max_overlap(p, 1.0) == Approx(std::pow(15.0 * 1e-5 / (16.0 * 1e8 * std::sqrt(1e-3)), 0.4)));
    CHECK_THROWS_WITH(rayleigh_time_step(1e-3, 2500.0, 1e8, 0.6), Catch::Contains("nu must be in (-1, 0.5)"));
}
