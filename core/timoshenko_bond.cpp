#include "core/timoshenko_bond.h"

#include "core/validation.h"

#include <algorithm>
#include <stdexcept>

namespace stalk {

std::string to_string(TensionCriterion c) {
    return c == TensionCriterion::OuterFibre ? "outer_fibre" : "reference_minus";
}

TensionCriterion tension_criterion_from_string(const std::string& s) {
    if (s == "outer_fibre") return TensionCriterion::OuterFibre;
    if (s == "reference_minus") return TensionCriterion::ReferenceMinus;
    throw std::invalid_argument("tension_criterion must be one of outer_fibre, reference_minus (got '" + s + "')");
}

std::string to_string(BreakMode m) {
    switch (m) {
        case BreakMode::None: return "none";
        case BreakMode::Compression: return "compression";
        case BreakMode::Tension: return "tension";
        case BreakMode::Shear: return "shear";
        case BreakMode::Initial: return "initial";
    }
    return "unknown";
}

void validate(const BondMaterial& m, const std::string& prefix) {
    require_positive(prefix + ".youngs_modulus", m.youngs_modulus);
    require_open_interval(prefix + ".poisson", m.poisson, -1.0, 0.5);
    require_positive(prefix + ".radius_multiplier", m.radius_multiplier);
    require_positive(prefix + ".shear_form_factor", m.shear_form_factor);
    require_at_least(prefix + ".damping_ratio", m.damping_ratio, 0.0);
    require_at_least(prefix + ".softening", m.softening, 0.0);
}

BondSection make_bond_section(const BondMaterial& mat, double R_i, double R_j, double L0, double m_i, double m_j,
                              double I_i, double I_j) {
    if (!(L0 > 0)) throw std::invalid_argument("bond length must be > 0 (got " + std::to_string(L0) + ")");
    BondSection s;
    const double E = mat.youngs_modulus;
    const double G = E / (2.0 * (1.0 + mat.poisson));
    s.L0 = L0;
    s.rb = mat.radius_multiplier * std::min(R_i, R_j);
    s.A = M_PI * s.rb * s.rb;
    s.I = M_PI * s.rb * s.rb * s.rb * s.rb / 4.0;
    s.J = 2.0 * s.I;
    s.phi = 12.0 * E * s.I * mat.shear_form_factor / (G * s.A * L0 * L0);
    s.k_axial = E * s.A / L0;
    s.k_torsion = G * s.J / L0;
    s.k_near = E * s.I * (4.0 + s.phi) / (L0 * (1.0 + s.phi));
    s.k_far = E * s.I * (2.0 - s.phi) / (L0 * (1.0 + s.phi));
    s.k_shear = 12.0 * E * s.I / (L0 * L0 * L0 * (1.0 + s.phi));
    s.softening = mat.softening;
    if (mat.damping_ratio > 0) {
        // reduced mass / inertia of the two-body mode; a fixed partner (infinite mass) is not special-cased:
        // particle masses are finite in the state even when a DOF is prescribed.
        const double m_red = m_i * m_j / (m_i + m_j);
        const double I_red = I_i * I_j / (I_i + I_j);
        s.c_axial = 2.0 * mat.damping_ratio * std::sqrt(m_red * s.k_axial);
        s.c_shear = 2.0 * mat.damping_ratio * std::sqrt(m_red * s.k_shear);
        s.c_rot = 2.0 * mat.damping_ratio * std::sqrt(I_red * std::max(s.k_near, s.k_torsion));
    }
    return s;
}

Quat initial_bond_frame(const Vec3& xi, const Vec3& xj) {
    const Vec3 ex = (xj - xi).normalized();
    // deterministic perpendicular: cross with the global axis least aligned with ex
    Vec3 a = Vec3::UnitX();
    if (std::abs(ex.y()) < std::abs(ex.x()) && std::abs(ex.y()) <= std::abs(ex.z())) a = Vec3::UnitY();
    else if (std::abs(ex.z()) < std::abs(ex.x())) a = Vec3::UnitZ();
    if (std::abs(ex.dot(a)) > 0.9) a = std::abs(ex.y()) < 0.9 ? Vec3::UnitY() : Vec3::UnitZ();
    const Vec3 ey = ex.cross(a).normalized();
    const Vec3 ez = ex.cross(ey);
    Eigen::Matrix3d R;
    R.col(0) = ex;
    R.col(1) = ey;
    R.col(2) = ez;
    return Quat(R).normalized();
}

namespace {
// Scalar quaternion helpers (w, x, y, z): explicit arithmetic, no temporaries.
struct Q {
    double w, x, y, z;
};
inline Q mul(const Q& a, const Q& b) {
    return {a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z, a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
            a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x, a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w};
}
/// conj(a) * b
inline Q cmul(const Q& a, const Q& b) {
    return {a.w * b.w + a.x * b.x + a.y * b.y + a.z * b.z, a.w * b.x - a.x * b.w - a.y * b.z + a.z * b.y,
            a.w * b.y + a.x * b.z - a.y * b.w - a.z * b.x, a.w * b.z - a.x * b.y + a.y * b.x - a.z * b.w};
}
inline Q from(const Quat& q) { return {q.w(), q.x(), q.y(), q.z()}; }
/// Rotation vector of a unit quaternion, series of 2 asin(|v|) (see rotation_vector in the header).
inline void rotvec(const Q& r, double& tx, double& ty, double& tz) {
    const double s = r.w >= 0 ? 2.0 : -2.0;
    const double n2 = r.x * r.x + r.y * r.y + r.z * r.z;
    const double f = s * (1.0 + n2 * (1.0 / 6.0 + n2 * (3.0 / 40.0)));
    tx = f * r.x;
    ty = f * r.y;
    tz = f * r.z;
}
}  // namespace

BondLoads timoshenko_bond_loads(const BondKinematics& k, const BondSection& s, const BondLimits& lim,
                                TensionCriterion criterion) {
    BondLoads out;
    const double dx = k.xj.x() - k.xi.x(), dy = k.xj.y() - k.xi.y(), dz = k.xj.z() - k.xi.z();
    const double L = std::sqrt(dx * dx + dy * dy + dz * dz);
    const double invL = 1.0 / L;
    const double ex = dx * invL, ey = dy * invL, ez = dz * invL;

    // End triads and their exact mid rotation (nlerp at 1/2 equals slerp at 1/2).
    const Q ti = mul(from(k.qi), from(k.ref_i));
    Q tj = mul(from(k.qj), from(k.ref_j));
    if (ti.w * tj.w + ti.x * tj.x + ti.y * tj.y + ti.z * tj.z < 0) tj = {-tj.w, -tj.x, -tj.y, -tj.z};
    Q tm{ti.w + tj.w, ti.x + tj.x, ti.y + tj.y, ti.z + tj.z};
    const double inv_m = 1.0 / std::sqrt(tm.w * tm.w + tm.x * tm.x + tm.y * tm.y + tm.z * tm.z);
    tm = {tm.w * inv_m, tm.x * inv_m, tm.y * inv_m, tm.z * inv_m};
    // x axis of the mid triad (first column of its rotation matrix)
    const double xmx = 1.0 - 2.0 * (tm.y * tm.y + tm.z * tm.z);
    const double xmy = 2.0 * (tm.x * tm.y + tm.w * tm.z);
    const double xmz = 2.0 * (tm.x * tm.z - tm.w * tm.y);
    // smallest rotation xm -> e: (1 + c, xm x e) / sqrt(2 (1 + c)) for unit xm, e
    const double c1 = 1.0 + xmx * ex + xmy * ey + xmz * ez;
    const double inv_a = 1.0 / std::sqrt(2.0 * c1);
    const Q align{c1 * inv_a, (xmy * ez - xmz * ey) * inv_a, (xmz * ex - xmx * ez) * inv_a,
                  (xmx * ey - xmy * ex) * inv_a};
    const Q qb = mul(align, tm);  // bond frame: local -> global
    double tix, tiy, tiz, tjx, tjy, tjz;
    rotvec(cmul(qb, ti), tix, tiy, tiz);
    rotvec(cmul(qb, tj), tjx, tjy, tjz);

    const double u = L - s.L0;
    // External nodal loads of the frame element in the bond frame (K d).
    const double Mx1 = s.k_torsion * (tix - tjx);
    const double My1 = s.k_near * tiy + s.k_far * tjy;
    const double My2 = s.k_far * tiy + s.k_near * tjy;
    const double Mz1 = s.k_near * tiz + s.k_far * tjz;
    const double Mz2 = s.k_far * tiz + s.k_near * tjz;
    const double N = s.k_axial * u;
    const double Fy2 = -(Mz1 + Mz2) * invL;  // shear from moment balance at the current length
    const double Fz2 = (My1 + My2) * invL;

    // Rotation matrix of the bond frame; beam acting on the particles = minus the external loads.
    const double xx = qb.x * qb.x, yy = qb.y * qb.y, zz = qb.z * qb.z;
    const double xy = qb.x * qb.y, xz = qb.x * qb.z, yz = qb.y * qb.z;
    const double wx = qb.w * qb.x, wy = qb.w * qb.y, wz = qb.w * qb.z;
    const double r00 = 1 - 2 * (yy + zz), r01 = 2 * (xy - wz), r02 = 2 * (xz + wy);
    const double r10 = 2 * (xy + wz), r11 = 1 - 2 * (xx + zz), r12 = 2 * (yz - wx);
    const double r20 = 2 * (xz - wy), r21 = 2 * (yz + wx), r22 = 1 - 2 * (xx + yy);
    auto rot = [&](double a, double b, double c) {
        return Vec3(r00 * a + r01 * b + r02 * c, r10 * a + r11 * b + r12 * c, r20 * a + r21 * b + r22 * c);
    };
    Vec3 f_j = rot(-N, -Fy2, -Fz2);
    Vec3 m_i = rot(-Mx1, -My1, -Mz1);
    Vec3 m_j = rot(Mx1, -My2, -Mz2);

    out.axial = N;
    out.shear = std::sqrt(Fy2 * Fy2 + Fz2 * Fz2);
    out.torsion = std::abs(Mx1);
    out.bending_i = std::sqrt(My1 * My1 + Mz1 * Mz1);
    out.bending_j = std::sqrt(My2 * My2 + Mz2 * Mz2);
    out.strain_energy = 0.5 * (N * u + Mx1 * (tix - tjx) + My1 * tiy + My2 * tjy + Mz1 * tiz + Mz2 * tjz);

    if (s.c_axial > 0 || s.c_rot > 0) {
        const Vec3 d(dx, dy, dz), e(ex, ey, ez);
        const Vec3 wm = 0.5 * (k.wi + k.wj);
        const Vec3 vrel = k.vj - k.vi - wm.cross(d);
        const double va = vrel.dot(e);
        const Vec3 vs = vrel - va * e;
        const Vec3 fd = -s.c_axial * va * e - s.c_shear * vs;
        const Vec3 dw = k.wj - k.wi;
        const Vec3 half_arm = -0.5 * d.cross(fd);
        f_j += fd;
        m_i += half_arm + s.c_rot * dw;
        m_j += half_arm - s.c_rot * dw;
        out.damping_power = s.c_axial * va * va + s.c_shear * vs.squaredNorm() + s.c_rot * dw.squaredNorm();
    }
    out.force_on_j = f_j;
    out.moment_on_i = m_i;
    out.moment_on_j = m_j;

    // Breakage (checked at both ends). A strength <= 0 means "broken at the first check".
    const double bend = s.rb * std::max(out.bending_i, out.bending_j) / s.I;
    const double na = N / s.A;
    auto ratio = [](double stress, double strength) { return strength > 0 ? stress / strength : INFINITY; };
    const double r_c = ratio(-na + bend, lim.compressive);
    const double r_t = ratio(criterion == TensionCriterion::OuterFibre ? na + bend : na - bend, lim.tensile);
    const double r_s = ratio(out.torsion * s.rb / s.J + (4.0 / 3.0) * out.shear / s.A, lim.shear);
    out.stress_ratio = std::max(r_c, std::max(r_t, r_s));
    if (out.stress_ratio >= 1.0) {
        out.mode = (r_c >= r_t && r_c >= r_s) ? BreakMode::Compression : (r_t >= r_s ? BreakMode::Tension : BreakMode::Shear);
    }
    return out;
}

BondLoads soften_bond_loads(const BondLoads& undamaged, double softening, BondDamage& history) {
    if (!(softening > 0)) return undamaged;
    const double r = undamaged.stress_ratio;
    if (!(r >= 1.0) && !(history.kappa > 1.0)) return undamaged;  // intact (mode is None below ratio 1)
    if (r >= 1.0 && history.first_mode == BreakMode::None) history.first_mode = undamaged.mode;
    history.kappa = std::max(history.kappa, r);
    const double f = softening_factor(history.kappa, softening);
    BondLoads out = undamaged;
    out.force_on_j *= f;
    out.moment_on_i *= f;
    out.moment_on_j *= f;
    out.axial *= f;
    out.shear *= f;
    out.torsion *= f;
    out.bending_i *= f;
    out.bending_j *= f;
    out.strain_energy *= f;
    out.damping_power *= f;
    const bool broken = history.kappa >= 1.0 + softening;
    out.stress_ratio = broken ? history.kappa : f * r;
    out.mode = broken ? history.first_mode : BreakMode::None;
    return out;
}

}  // namespace stalk
