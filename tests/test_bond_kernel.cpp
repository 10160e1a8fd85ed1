// The batched bond kernel (bond_kernel.h, used by BondSet::apply) against the reference force law
// timoshenko_bond_loads(): random deformed bonds, damping on and off, both tension criteria,
// strengths <= 0, infinite and finite strengths with failures in every mode, every instruction-set
// variant the CPU supports; plus the gather into particle forces and thread-count independence.
#include "core/bond_kernel.h"
#include "core/bond_set.h"
#include "tests/isa_fixtures.h"

#include <catch2/catch.hpp>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

using namespace stalk;
using stalk::testing::IsaGuard;
using stalk::testing::supported_isas;

namespace {

constexpr double kTol = 1e-12;  // relative agreement asserted (the requirement)

Vec3 random_unit(std::mt19937_64& rng) {
    std::normal_distribution<double> nd;
    Vec3 v(nd(rng), nd(rng), nd(rng));
    return v.normalized();
}
Quat random_rotation(std::mt19937_64& rng, double angle) { return Quat(Eigen::AngleAxisd(angle, random_unit(rng))); }

struct Case {
    ParticleState state;
    BondSet bonds;
};

/// n independent bonds (two particles each) created in random poses, then deformed: stretch or
/// compression 1e-3..3e-2, transverse offset up to 2e-2 L, end rotations 1e-3..0.1 rad about random
/// axes, and a large rigid rotation of the pair; random velocities for the damping terms.
Case make_case(std::size_t n, std::uint64_t seed, double damping_ratio) {
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> U(0.0, 1.0);
    Case c;
    BondMaterial mat;
    mat.damping_ratio = damping_ratio;
    for (std::size_t b = 0; b < n; ++b) {
        const double Ri = 1e-3 * (0.8 + 0.4 * U(rng)), Rj = 1e-3 * (0.8 + 0.4 * U(rng));
        const Vec3 xi = 1e-2 * Vec3(U(rng), U(rng), U(rng));
        const Vec3 xj = xi + (Ri + Rj) * random_unit(rng);
        const auto i = c.state.add_sphere(xi, Ri, 1000 + 500 * U(rng)).value;
        const auto j = c.state.add_sphere(xj, Rj, 1000 + 500 * U(rng)).value;
        c.state.q[i] = random_rotation(rng, M_PI * U(rng));
        c.state.q[j] = random_rotation(rng, M_PI * U(rng));
        mat.youngs_modulus = 1e9 * (0.5 + 4.5 * U(rng));
        mat.poisson = 0.45 * U(rng);
        mat.radius_multiplier = 0.5 + 0.5 * U(rng);
        c.bonds.add(c.state, i, j, mat, BondLimits{});
        // deform
        const double L0 = (xj - xi).norm();
        const Vec3 e = (xj - xi) / L0;
        const double strain = (U(rng) < 0.5 ? -1 : 1) * std::exp(std::log(1e-3) + U(rng) * std::log(30.0));
        Vec3 t = random_unit(rng);
        t -= t.dot(e) * e;
        const Vec3 d = L0 * (1 + strain) * e + 2e-2 * L0 * U(rng) * t.normalized();
        const Quat R = random_rotation(rng, 2 * M_PI * U(rng));
        auto end_rotation = [&] { return random_rotation(rng, std::exp(std::log(1e-3) + U(rng) * std::log(100.0))); };
        const Vec3 xi_new = xi + 1e-3 * random_unit(rng);
        c.state.x[i] = xi_new;
        c.state.x[j] = xi_new + R * d;
        c.state.q[i] = (R * end_rotation() * c.state.q[i]).normalized();
        c.state.q[j] = (R * end_rotation() * c.state.q[j]).normalized();
        for (auto p : {i, j}) {
            c.state.v[p] = 0.1 * random_unit(rng) * U(rng);
            c.state.w[p] = 50.0 * random_unit(rng) * U(rng);
        }
    }
    return c;
}

BondKinematics kinematics(const Case& c, std::size_t b) {
    const ParticleState& s = c.state;
    const auto i = c.bonds.pi[b], j = c.bonds.pj[b];
    return BondKinematics{s.x[i], s.x[j], s.q[i], s.q[j],           s.v[i],
                          s.v[j], s.w[i], s.w[j], c.bonds.ref_i[b], c.bonds.ref_j[b]};
}

BondLoads reference(const Case& c, std::size_t b, TensionCriterion crit) {
    return timoshenko_bond_loads(kinematics(c, b), c.bonds.section[b], c.bonds.limits[b], crit);
}

/// Stress scale of the criteria of a bond (sum of the magnitudes of the terms over the strength):
/// the ratio is a difference of terms, so its round-off is relative to this.
double ratio_scale(const BondLoads& L, const BondSection& s, const BondLimits& lim) {
    const double na = std::abs(L.axial) / s.A, bend = s.rb * std::max(L.bending_i, L.bending_j) / s.I;
    const double shear = L.torsion * s.rb / s.J + (4.0 / 3.0) * L.shear / s.A;
    auto over = [](double stress, double strength) {
        return strength > 0 && std::isfinite(strength) ? stress / strength : 0.0;
    };
    return std::max({over(na + bend, lim.compressive), over(na + bend, lim.tensile), over(shear, lim.shear), 1e-300});
}

struct Errors {
    double force = 0, moment = 0, energy = 0, damping = 0, axial = 0, internal = 0, ratio = 0;
    std::size_t near_ties = 0, broken = 0;
    std::vector<int> modes = std::vector<int>(5, 0);
};

double rel(const Vec3& a, const Vec3& b, double scale) { return (a - b).norm() / std::max(scale, 1e-300); }
double rel(double a, double b, double scale) { return std::abs(a - b) / std::max(scale, 1e-300); }

/// Compare the kernel's loads of every bond with the reference; `got` are the kernel's loads.
void compare(const Case& c, const std::vector<BondLoads>& ref, const std::vector<BondLoads>& got, Errors& e) {
    for (std::size_t b = 0; b < ref.size(); ++b) {
        const BondLoads& r = ref[b];
        const BondLoads& g = got[b];
        const double mscale = r.moment_on_i.norm() + r.moment_on_j.norm();
        e.force = std::max(e.force, rel(g.force_on_j, r.force_on_j, r.force_on_j.norm()));
        e.moment =
            std::max({e.moment, rel(g.moment_on_i, r.moment_on_i, mscale), rel(g.moment_on_j, r.moment_on_j, mscale)});
        e.energy = std::max(e.energy, rel(g.strain_energy, r.strain_energy, std::abs(r.strain_energy)));
        e.damping = std::max(e.damping, rel(g.damping_power, r.damping_power, std::abs(r.damping_power)));
        // internal forces: the shear force is the sum of the end moments over L (it cancels in
        // antisymmetric bending) and the twist is one component of the end rotations, so their
        // round-off is relative to the bending moments
        const double bscale = std::max(r.bending_i, r.bending_j);
        const double L = (c.state.x[c.bonds.pj[b]] - c.state.x[c.bonds.pi[b]]).norm();
        e.axial = std::max(e.axial, rel(g.axial, r.axial, std::abs(r.axial)));
        e.internal = std::max({e.internal, rel(g.shear, r.shear, r.shear + (r.bending_i + r.bending_j) / L),
                               rel(g.torsion, r.torsion, r.torsion + bscale), rel(g.bending_i, r.bending_i, bscale),
                               rel(g.bending_j, r.bending_j, bscale)});
        if (std::isinf(r.stress_ratio)) {
            CHECK(std::isinf(g.stress_ratio));
        } else {
            e.ratio = std::max(
                e.ratio, rel(g.stress_ratio, r.stress_ratio, ratio_scale(r, c.bonds.section[b], c.bonds.limits[b])));
        }
        // the mode must agree unless the decision is within round-off of a tie or of the threshold
        const double rs = std::isinf(r.stress_ratio) ? 1.0 : ratio_scale(r, c.bonds.section[b], c.bonds.limits[b]);
        const bool near_threshold = std::isfinite(r.stress_ratio) && std::abs(r.stress_ratio - 1.0) < 1e-9 * rs;
        if (g.mode != r.mode && near_threshold) {
            ++e.near_ties;
        } else {
            INFO("bond " << b << " ratio " << r.stress_ratio << " vs " << g.stress_ratio);
            CHECK(static_cast<int>(g.mode) == static_cast<int>(r.mode));
        }
        if (r.mode != BreakMode::None) ++e.broken;
        ++e.modes[static_cast<int>(r.mode)];
    }
}

/// Strengths around the actual stresses (factor 0.5..2 per criterion): about half the bonds fail,
/// in every mode; a few strengths are <= 0 or infinite.
void set_strengths(Case& c, std::uint64_t seed, TensionCriterion crit) {
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> U(0.0, 1.0);
    for (std::size_t b = 0; b < c.bonds.size(); ++b) {
        const BondSection& s = c.bonds.section[b];
        const BondLoads L = timoshenko_bond_loads(kinematics(c, b), s, BondLimits{}, crit);
        const double na = L.axial / s.A, bend = s.rb * std::max(L.bending_i, L.bending_j) / s.I;
        const double sc = std::abs(-na + bend) + 1.0;
        const double st = std::abs(crit == TensionCriterion::OuterFibre ? na + bend : na - bend) + 1.0;
        const double ss = L.torsion * s.rb / s.J + (4.0 / 3.0) * L.shear / s.A + 1.0;
        auto draw = [&](double stress) {
            const double u = U(rng);
            if (u < 0.03) return 0.0;
            if (u < 0.05) return -1.0e6;
            if (u < 0.15) return static_cast<double>(INFINITY);
            return stress * 1.6 * std::exp(std::log(0.5) + U(rng) * std::log(4.0));  // 0.8..3.2 x the stress
        };
        c.bonds.limits[b] = BondLimits{draw(sc), draw(st), draw(ss)};
    }
    c.bonds.invalidate();
}

std::vector<BondLoads> reference_all(const Case& c, TensionCriterion crit) {
    std::vector<BondLoads> r(c.bonds.size());
    for (std::size_t b = 0; b < r.size(); ++b) r[b] = reference(c, b, crit);
    return r;
}

std::vector<BondLoads> kernel_all(Case& c, std::size_t* broken = nullptr) {
    for (std::size_t p = 0; p < c.state.size(); ++p) c.state.f[p].setZero(), c.state.t[p].setZero();
    const std::size_t nb = c.bonds.apply(c.state, 0.0);
    if (broken) *broken = nb;
    std::vector<BondLoads> g(c.bonds.size());
    for (std::size_t b = 0; b < g.size(); ++b) g[b] = c.bonds.loads_of(b);
    return g;
}

}  // namespace

TEST_CASE("bond kernel agrees with the reference law on random deformed bonds", "[bond][kernel]") {
    IsaGuard guard;
    for (BondKernelIsa isa : supported_isas()) {
        set_bond_kernel_isa(isa);
        for (double zeta : {0.0, 0.3}) {
            for (TensionCriterion crit : {TensionCriterion::OuterFibre, TensionCriterion::ReferenceMinus}) {
                INFO("isa " << to_string(isa) << ", damping " << zeta << ", criterion " << to_string(crit));
                // 1. elastic (infinite strengths)
                Case c = make_case(2000 + 3, 11 + static_cast<std::uint64_t>(10 * zeta), zeta);  // not a whole block
                c.bonds.criterion = crit;
                Errors e;
                std::size_t nb = 1;
                const std::vector<BondLoads> ref = reference_all(c, crit);
                compare(c, ref, kernel_all(c, &nb), e);
                CHECK(nb == 0);
                CHECK(e.broken == 0);
                // 2. finite, infinite and non-positive strengths: failures in every mode
                set_strengths(c, 99, crit);
                Errors f;
                const std::vector<BondLoads> ref2 = reference_all(c, crit);
                const std::vector<BondLoads> got2 = kernel_all(c, &nb);
                compare(c, ref2, got2, f);
                CHECK(nb == f.broken);
                CHECK(f.near_ties == 0);
                for (int m : {1, 2, 3}) CHECK(f.modes[m] > 20);  // compression, tension, shear all occur
                CHECK(f.modes[0] > 200);
                // the failures are recorded in bond order with the kernel's mode and ratio
                REQUIRE(c.bonds.breaks.size() == nb);
                std::size_t k = 0;
                for (std::size_t b = 0; b < c.bonds.size(); ++b) {
                    if (ref2[b].mode == BreakMode::None) {
                        CHECK(c.bonds.intact[b] == 1);
                        continue;
                    }
                    CHECK(c.bonds.intact[b] == 0);
                    REQUIRE(k < c.bonds.breaks.size());
                    CHECK(c.bonds.breaks[k].bond == b);
                    CHECK(c.bonds.breaks[k].mode == got2[b].mode);
                    CHECK(c.bonds.breaks[k].stress_ratio == got2[b].stress_ratio);
                    ++k;
                }
                // broken bonds keep their loads at failure; the others are evaluated again
                const std::vector<BondLoads> got3 = kernel_all(c, &nb);
                CHECK(nb == 0);
                for (std::size_t b = 0; b < c.bonds.size(); ++b) {
                    CHECK(got3[b].force_on_j == got2[b].force_on_j);
                    CHECK(got3[b].stress_ratio == got2[b].stress_ratio);
                }
                const double worst = std::max({e.force, e.moment, e.energy, e.damping, e.axial, e.internal, e.ratio,
                                               f.force, f.moment, f.energy, f.damping, f.axial, f.internal, f.ratio});
                INFO("max relative errors: force "
                     << std::max(e.force, f.force) << ", moment " << std::max(e.moment, f.moment) << ", energy "
                     << e.energy << ", damping " << e.damping << ", axial " << e.axial << ", internal " << e.internal
                     << ", ratio " << std::max(e.ratio, f.ratio));
                CHECK(worst <= kTol);
                if (zeta == 0) CHECK(e.damping == 0);
            }
        }
    }
}

TEST_CASE("strengths <= 0 break at the first evaluation, in the first non-positive criterion", "[bond][kernel]") {
    Case c = make_case(5, 3, 0.0);
    c.bonds.limits[0] = BondLimits{0.0, 1e30, 1e30};
    c.bonds.limits[1] = BondLimits{1e30, -1.0, 1e30};
    c.bonds.limits[2] = BondLimits{1e30, 1e30, 0.0};
    c.bonds.limits[3] = BondLimits{1e30, 0.0, 0.0};
    c.bonds.invalidate();
    std::size_t nb = 0;
    const std::vector<BondLoads> got = kernel_all(c, &nb);
    CHECK(nb == 4);
    const BreakMode expected[] = {BreakMode::Compression, BreakMode::Tension, BreakMode::Shear, BreakMode::Tension,
                                  BreakMode::None};
    for (std::size_t b = 0; b < 5; ++b) {
        const BondLoads r = reference(c, b, c.bonds.criterion);
        CHECK(r.mode == expected[b]);
        CHECK(got[b].mode == expected[b]);
        CHECK(std::isinf(got[b].stress_ratio) == (b < 4));
        CHECK(c.bonds.stress_ratio(b) == got[b].stress_ratio);
    }
    // break_nonpositive marks them Initial and their loads read as zero
    Case d = make_case(3, 4, 0.0);
    d.bonds.limits[1] = BondLimits{1e30, 1e30, -5.0};
    CHECK(d.bonds.break_nonpositive(0.0) == 1);
    CHECK(d.bonds.breaks.back().mode == BreakMode::Initial);
    kernel_all(d);
    CHECK(d.bonds.loads_of(1).force_on_j == Vec3::Zero());
    CHECK(d.bonds.stress_ratio(1) == 0.0);
    CHECK(d.bonds.loads_of(0).force_on_j.norm() > 0);
}

TEST_CASE("kernel loads are gathered into particle forces; results do not depend on the thread count",
          "[bond][kernel]") {
    // a connected cluster: particles shared by several bonds (CSR gather with both sides); 200
    // particles and 267 bonds = 34 kernel blocks, so one thread's fused evaluate-and-gather walks
    // three tiles, and two long bonds make particles 0, 3, 100 and 199 take records from blocks
    // far apart: with 2 and 3 threads they are gathered after the barrier (BondSet::team_apply)
    std::mt19937_64 rng(5);
    std::uniform_real_distribution<double> U(-1.0, 1.0);
    Case c;
    const int n = 200;
    for (int k = 0; k < n; ++k) c.state.add_sphere(Vec3(2e-3 * k, 1e-4 * U(rng), 1e-4 * U(rng)), 1e-3, 1000);
    BondMaterial m;
    m.damping_ratio = 0.2;
    for (int k = 0; k + 1 < n; ++k) c.bonds.add(c.state, k, k + 1, m, {});
    for (int k = 0; k + 2 < n; k += 3) c.bonds.add(c.state, k + 2, k, m, {});  // i > j as well
    c.bonds.add(c.state, 0, n - 1, m, {});
    c.bonds.add(c.state, n / 2, 3, m, {});
    for (int k = 0; k < n; ++k) {
        c.state.x[k] += 2e-5 * Vec3(U(rng), U(rng), U(rng));
        c.state.q[k] = random_rotation(rng, 0.02 * U(rng));
        c.state.v[k] = 0.01 * Vec3(U(rng), U(rng), U(rng));
        c.state.w[k] = Vec3(U(rng), U(rng), U(rng));
    }
    const std::vector<BondLoads> ref = reference_all(c, c.bonds.criterion);
    AlignedVector<Vec3> f1, t1;
    const int max_threads = omp_get_max_threads();
    for (int threads : {1, 2, 3}) {
        omp_set_num_threads(threads);
        kernel_all(c);
        if (threads == 1) {
            f1 = c.state.f;
            t1 = c.state.t;
            std::vector<Vec3> fr(n, Vec3::Zero()), tr(n, Vec3::Zero());
            double fs = 0;
            for (std::size_t b = 0; b < c.bonds.size(); ++b) {
                fr[c.bonds.pi[b]] -= ref[b].force_on_j;
                fr[c.bonds.pj[b]] += ref[b].force_on_j;
                tr[c.bonds.pi[b]] += ref[b].moment_on_i;
                tr[c.bonds.pj[b]] += ref[b].moment_on_j;
                fs = std::max(fs, ref[b].force_on_j.norm() + ref[b].moment_on_i.norm() / 2e-3);
            }
            for (int p = 0; p < n; ++p) {
                CHECK((c.state.f[p] - fr[p]).norm() < 1e-12 * fs);
                CHECK((c.state.t[p] - tr[p]).norm() < 1e-12 * fs * 2e-3);
            }
        } else {
            for (int p = 0; p < n; ++p) {
                CHECK(c.state.f[p] == f1[p]);  // bitwise
                CHECK(c.state.t[p] == t1[p]);
            }
        }
    }
    omp_set_num_threads(max_threads);
}
