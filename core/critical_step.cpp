#include "core/critical_step.h"

#include <algorithm>
#include <cmath>
#include <cstdint>

#include <Eigen/Dense>

namespace stalk {
namespace {

constexpr int kMaxRounds = 4;  ///< Lanczos restarts from the last Ritz vector (each at the last dt)

/// Rotation by the world-frame rotation vector th, applied on the left (the integrator's convention:
/// q <- exp(w dt / 2) q).
Quat rotated(const Quat& q, const Vec3& th) {
    const double h = 0.5 * th.norm();
    const double s = h > 1e-8 ? std::sin(h) / h : 1.0 - h * h / 6.0;
    Quat d(std::cos(h), 0.5 * s * th.x(), 0.5 * s * th.y(), 0.5 * s * th.z());
    return d * q;
}

/// Whether degree of freedom k (0-2 translation, 3-5 rotation) of a particle with flags f is integrated.
bool free_dof(std::uint8_t f, int k) {
    if (k >= 3) return !(f & kFixRot);
    return !(f & (1u << k));
}

/// Generalised loads of every intact bond at the state `s` moved by eps * du (translation, rotation
/// vector) and with velocities dv (translation, angular): out[6p..6p+5] = force, moment on p (serial, in
/// bond order). (An OpenMP loop over the bonds with a serial scatter was measured slower, 250 against 130
/// ns per bond, on the 16x tube.)
void bond_loads(const ParticleState& s, const BondSet& b, const std::vector<double>& du, double eps,
                const std::vector<double>* dv, std::vector<double>& out) {
    std::fill(out.begin(), out.end(), 0.0);
    auto x_of = [&](std::uint32_t p) {
        return Vec3(s.x[p] + eps * Vec3(du[6 * p], du[6 * p + 1], du[6 * p + 2]));
    };
    auto q_of = [&](std::uint32_t p) {
        return eps == 0 ? s.q[p] : rotated(s.q[p], eps * Vec3(du[6 * p + 3], du[6 * p + 4], du[6 * p + 5]));
    };
    auto v_of = [&](std::uint32_t p, int o) {
        return dv ? Vec3((*dv)[6 * p + o], (*dv)[6 * p + o + 1], (*dv)[6 * p + o + 2]) : Vec3(Vec3::Zero());
    };
    for (std::size_t k = 0; k < b.size(); ++k) {
        if (!b.intact[k]) continue;
        const std::uint32_t i = b.pi[k], j = b.pj[k];
        const BondKinematics kin{x_of(i), x_of(j), q_of(i), q_of(j), v_of(i, 0), v_of(j, 0),
                                 v_of(i, 3), v_of(j, 3), b.ref_i[k], b.ref_j[k]};
        const BondLoads l = timoshenko_bond_loads(kin, b.section[k], b.limits[k], b.criterion);
        for (int d = 0; d < 3; ++d) {
            out[6 * i + d] -= l.force_on_j[d];
            out[6 * j + d] += l.force_on_j[d];
            out[6 * i + 3 + d] += l.moment_on_i[d];
            out[6 * j + 3 + d] += l.moment_on_j[d];
        }
    }
}

double dot(const std::vector<double>& a, const std::vector<double>& b) {
    double s = 0;
    for (std::size_t k = 0; k < a.size(); ++k) s += a[k] * b[k];
    return s;
}

/// What the operator keeps fixed: the mass scaling of each degree of freedom (1/sqrt(m) for the translations,
/// 1/sqrt(I) for the rotations, 0 for a fixed one), the smallest radius and the bonds' loads at rest.
struct OperatorData {
    std::vector<double> scale, f0;
    double r_min = INFINITY;
};

OperatorData operator_data(const ParticleState& s, const BondSet& bonds) {
    const std::size_t n = s.size();
    OperatorData d;
    d.scale.assign(6 * n, 0.0);
    for (std::size_t p = 0; p < n; ++p) {
        d.r_min = std::min(d.r_min, s.radius[p]);
        for (int k = 0; k < 6; ++k)
            if (free_dof(s.dof[p], k)) d.scale[6 * p + k] = k < 3 ? 1.0 / std::sqrt(s.mass[p]) : 1.0 / std::sqrt(s.inertia[p]);
    }
    const std::vector<double> zero(6 * n, 0.0);
    d.f0.resize(6 * n);
    bond_loads(s, bonds, zero, 0.0, nullptr, d.f0);
    return d;
}

void apply_operator(const ParticleState& s, const BondSet& bonds, const OperatorData& d, const std::vector<double>& u,
                    std::vector<double>& y, std::vector<double>& z) {
    const std::size_t m = d.scale.size();
    // physical displacement (and velocity) direction: M^-1/2 u, fixed degrees of freedom left out
    std::vector<double> du(m);
    double max_t = 0, max_r = 0;
    for (std::size_t r = 0; r < m; ++r) {
        du[r] = d.scale[r] * u[r];
        (r % 6 < 3 ? max_t : max_r) = std::max(r % 6 < 3 ? max_t : max_r, std::abs(du[r]));
    }
    y.assign(m, 0.0);
    z.assign(m, 0.0);
    if (max_t == 0 && max_r == 0) return;
    // displacements of at most 1e-6 of the smallest radius and rotations of at most 1e-6 rad: the central
    // difference's O(eps^2) error is ~1e-12 relative, the round-off of the bond's relative position ~1e-10
    const double eps = 1e-6 * std::min(max_t > 0 ? d.r_min / max_t : INFINITY, max_r > 0 ? 1.0 / max_r : INFINITY);
    std::vector<double> fp(m), fm(m), fv(m);
    bond_loads(s, bonds, du, eps, nullptr, fp);
    bond_loads(s, bonds, du, -eps, nullptr, fm);
    bond_loads(s, bonds, du, 0.0, &du, fv);  // the dashpots are linear in the velocities
    for (std::size_t r = 0; r < m; ++r) {
        if (d.scale[r] == 0) continue;
        y[r] = -d.scale[r] * (fp[r] - fm[r]) / (2 * eps);  // K du = -dF/d(eps)
        z[r] = -d.scale[r] * (fv[r] - d.f0[r]);            // C du = -(F(v = du) - F(v = 0))
    }
}

}  // namespace

void damped_bond_operator(const ParticleState& s, const BondSet& bonds, const std::vector<double>& u,
                          std::vector<double>& y, std::vector<double>& z) {
    apply_operator(s, bonds, operator_data(s, bonds), u, y, z);
}

DampedStepEstimate damped_bond_critical_step(const ParticleState& s, const BondSet& bonds, double viscous,
                                             double local, int krylov_size, double tolerance) {
    const double g = 1.0 + local;  // Cundall damping makes the bond loads of the highest mode (1 + alpha) x
    DampedStepEstimate est;
    est.dt = INFINITY;
    if (bonds.intact_count() == 0 || !(viscous >= 0) || !(local >= 0)) return est;
    const std::size_t n = s.size(), m = 6 * n;
    // a fixed start with every degree of freedom in it and neighbours out of phase (the high modes): a
    // hashed sign pattern, the same on every run
    std::vector<double> u(m, 0.0);
    for (std::size_t r = 0; r < m; ++r) {
        std::uint64_t h = (r + 1) * 0x9E3779B97F4A7C15ull;
        h ^= h >> 31;
        h *= 0xBF58476D1CE4E5B9ull;
        h ^= h >> 29;
        u[r] = (r / 6 % 2 ? 1.0 : -1.0) * (0.5 + static_cast<double>(h >> 11) * 0x1.0p-53);
    }
    const OperatorData od = operator_data(s, bonds);
    for (std::size_t r = 0; r < m; ++r)
        if (od.scale[r] == 0) u[r] = 0;
    double norm = std::sqrt(dot(u, u));
    if (norm == 0) return est;
    for (double& v : u) v /= norm;
    const int kmax = std::max(2, std::min<int>(krylov_size, static_cast<int>(m)));
    std::vector<std::vector<double>> Q, Y, Z;  // orthonormal basis, K~ q and C~ q of each
    double dt = 0;
    for (int round = 0; round < kMaxRounds; ++round) {
        // Lanczos with full re-orthogonalisation on A(dt) = dt^2 K~ + 2 dt C~ (round 0: on K~ + C~, no dt yet)
        Q.clear();
        Y.clear();
        Z.clear();
        std::vector<double> q = u, w(m);
        for (int k = 0; k < kmax; ++k) {
            Q.push_back(q);
            Y.emplace_back();
            Z.emplace_back();
            apply_operator(s, bonds, od, q, Y.back(), Z.back());
            ++est.iterations;
            const double ka = dt > 0 ? dt * dt : 1.0, kc = dt > 0 ? 2.0 * dt : 1.0;
            for (std::size_t r = 0; r < m; ++r) w[r] = ka * Y.back()[r] + kc * Z.back()[r];
            const double scale = std::sqrt(dot(w, w));
            for (int pass = 0; pass < 2; ++pass)
                for (const std::vector<double>& b : Q) {
                    const double h = dot(b, w);
                    for (std::size_t r = 0; r < m; ++r) w[r] -= h * b[r];
                }
            const double beta = std::sqrt(dot(w, w));
            if (!(beta > 1e-10 * scale) || !std::isfinite(beta)) break;  // an invariant subspace
            for (std::size_t r = 0; r < m; ++r) q[r] = w[r] / beta;
        }
        // Rayleigh-Ritz: the projections of K~ and C~ on the basis (symmetrised), and the largest dt with
        // lambda_max(dt^2 Kq + 2 dt Cq) <= 4 by bisection. A subspace's largest eigenvalue is at most the
        // whole space's, so this dt lies at or above the true limit.
        const Eigen::Index k = static_cast<Eigen::Index>(Q.size());
        Eigen::MatrixXd Kq(k, k), Cq(k, k);
        for (Eigen::Index i = 0; i < k; ++i)
            for (Eigen::Index j = 0; j < k; ++j) {
                Kq(i, j) = dot(Q[static_cast<std::size_t>(i)], Y[static_cast<std::size_t>(j)]);
                Cq(i, j) = dot(Q[static_cast<std::size_t>(i)], Z[static_cast<std::size_t>(j)]);
            }
        Kq = 0.5 * (Kq + Kq.transpose()).eval();
        Cq = 0.5 * (Cq + Cq.transpose()).eval();
        // the step's operator: (1 + alpha)(t^2 K~ + 2 t C~) + 2 t eta I (the basis is orthonormal: eta I stays
        // eta I in it)
        const Eigen::MatrixXd I = Eigen::MatrixXd::Identity(k, k);
        auto top = [&](double t) {
            Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(g * (t * t * Kq + 2.0 * t * Cq) + 2.0 * t * viscous * I);
            return es;
        };
        const double kmax_eig = g * Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(Kq, Eigen::EigenvaluesOnly).eigenvalues().maxCoeff();
        const double cmax_eig =
            g * Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(Cq, Eigen::EigenvaluesOnly).eigenvalues().maxCoeff() + viscous;
        if (!std::isfinite(kmax_eig) || !std::isfinite(cmax_eig)) {
            est.dt = INFINITY;  // a load that is not finite: no estimate (the caller keeps its bound)
            return est;
        }
        if (!(kmax_eig > 0) && !(cmax_eig > 0)) return est;  // no stiffness or damping on the free degrees of freedom
        // bracket: lambda_max(dt) <= dt^2 kmax + 2 dt cmax, so lo (the scalar limit of those) is safe; hi: the
        // undamped limit of the subspace (damping only lowers it)
        double lo = kmax_eig > 0 ? (std::sqrt(cmax_eig * cmax_eig + 4.0 * kmax_eig) - cmax_eig) / kmax_eig : 2.0 / cmax_eig;
        double hi = kmax_eig > 0 ? 2.0 / std::sqrt(kmax_eig) : 2.0 / cmax_eig;
        hi = std::max(hi, lo);
        for (int it = 0; it < 60 && hi - lo > 1e-12 * hi; ++it) {
            const double mid = 0.5 * (lo + hi);
            (top(mid).eigenvalues().maxCoeff() <= 4.0 ? lo : hi) = mid;
        }
        const double previous = dt;
        dt = lo;
        // the next round starts from the Ritz vector of the largest eigenvalue at this dt
        const auto es = top(dt);
        Eigen::Index imax = 0;
        es.eigenvalues().maxCoeff(&imax);
        const Eigen::VectorXd sv = es.eigenvectors().col(imax);
        std::fill(u.begin(), u.end(), 0.0);
        for (Eigen::Index i = 0; i < k; ++i)
            for (std::size_t r = 0; r < m; ++r) u[r] += sv(i) * Q[static_cast<std::size_t>(i)][r];
        est.a = sv.dot(Kq * sv);
        est.c = sv.dot(Cq * sv);
        norm = std::sqrt(dot(u, u));
        for (double& v : u) v /= norm;
        if (previous > 0 && std::abs(dt - previous) <= tolerance * dt) {
            est.converged = true;
            break;
        }
    }
    est.dt = dt;
    return est;
}

}  // namespace stalk
