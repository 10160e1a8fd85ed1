// Timoshenko-Beam-Bond-Model (TBBM) of Brown, Chen & Ooi (Granular Matter 16:299, 2014).
//
// A bond is a massless cylindrical Timoshenko beam between two particle centres, radius
// r_b = lambda * min(R_i, R_j). This implementation is a TOTAL-deformation COROTATIONAL
// formulation (a documented choice; the reference implementation is incremental):
//   * at creation each particle stores the bond frame in its own body frame (q_ref_i, q_ref_j);
//   * each step the two end triads T_i = q_i q_ref_i, T_j = q_j q_ref_j are averaged (the exact
//     half-way rotation) and the average is turned by the smallest rotation that takes its x axis
//     onto the current chord e = (x_j - x_i)/L. That is the bond frame B.
//   * the end rotations relative to B, theta_i and theta_j (rotation vectors in B), and the axial
//     stretch u = L - L0 are the deformations; the transverse displacements are zero in B by
//     construction. Forces follow from the exact 12x12 Timoshenko frame element (stiffness built
//     with the initial length L0), with the shear forces recovered from the end moments using the
//     current length so that moment balance of the bond is exact.
// Consequences: rigid motions of any size give exactly zero deformation (objectivity), there is no
// drift from accumulated increments, and action equals reaction by construction.
#pragma once

#include "core/particle_state.h"

#include <cmath>
#include <string>

namespace stalk {

/// Tension breakage criterion (physics.md §1).
enum class TensionCriterion {
    OuterFibre,       ///< N/A + r_b|M|/I >= sigma_T (textbook outer-fibre stress; default)
    ReferenceMinus,   ///< N/A - r_b|M|/I >= sigma_T (reference implementation: pure bending never breaks in tension)
};
std::string to_string(TensionCriterion c);
TensionCriterion tension_criterion_from_string(const std::string& s);

/// Mode in which a bond failed.
enum class BreakMode : std::int8_t { None = 0, Compression = 1, Tension = 2, Shear = 3, Initial = 4 };
std::string to_string(BreakMode m);

/// Elastic material of the bond beams.
struct BondMaterial {
    double youngs_modulus = 1.0e9;  ///< E of the beam [Pa]; default 1 GPa (maize rind 0.98-16 GPa, physics.md §5)
    double poisson = 0.3;           ///< nu [-], G = E / (2(1+nu)); must lie in (-1, 0.5)
    double radius_multiplier = 1.0; ///< lambda: r_b = lambda * min(R_i, R_j) [-] (EDEM's "bonded disk scale"); > 0
    double shear_form_factor = 10.0 / 9.0;  ///< f_s of the cross-section (solid circle 10/9) [-]; phi = 12 E I f_s/(G A L^2)
    /// Viscous bond damping as a fraction of critical, per mode [-], >= 0; default 0 = none. Each bond gets
    /// dashpots c = 2 zeta sqrt(m_red k) on its relative axial and shear velocity (k = EA/L0, 12EI/(L0^3(1+phi)),
    /// m_red the reduced mass of its two particles) and c = 2 zeta sqrt(I_red max(k_near, k_torsion)) on the
    /// relative angular velocity: an isolated pair vibrates with damping ratio zeta (log decrement
    /// 2 pi zeta / sqrt(1 - zeta^2)); the dissipation is EnergyAccount::bond_damping.
    double damping_ratio = 0.0;
    TensionCriterion tension_criterion = TensionCriterion::OuterFibre;
    /// Post-peak softening [-], >= 0; default 0 = brittle failure (the bond breaks when its stress ratio
    /// reaches 1). When > 0, a damage law: kappa = history maximum of the undamaged stress ratio (the
    /// largest stress/strength over the three modes and both ends); for kappa > 1 the bond's loads are
    /// scaled by (1 - d) with (1 - d) kappa = max(0, 1 - (kappa - 1)/softening): under monotonic loading
    /// the effective stress ratio falls linearly from 1 to 0 while the deformation grows from the peak to
    /// (1 + softening) times it; unloading is secant (to the origin), damage never heals. The bond breaks
    /// (a break event with the mode that first reached 1, at the step where d reaches 1) when
    /// kappa >= 1 + softening. Fracture energy per unit bond volume in uniaxial tension:
    /// (1 + softening) sigma_T^2 / (2 E) (brittle: sigma_T^2 / (2 E)), i.e. the work of the force-elongation
    /// triangle (1 + softening) F_peak delta_peak / 2 with F_peak = sigma_T A, delta_peak = sigma_T L0 / E.
    double softening = 0.0;
};
void validate(const BondMaterial& m, const std::string& prefix = "bond");

/// Section and stiffness constants of one bond, derived once at creation.
struct BondSection {
    double L0 = 0;        ///< initial length between centres [m]
    double rb = 0;        ///< bond radius [m]
    double A = 0, I = 0, J = 0;  ///< area [m²], second moment [m⁴], polar moment [m⁴]
    double phi = 0;       ///< shear deformation parameter [-]
    double k_axial = 0;   ///< EA/L0 [N/m]
    double k_torsion = 0; ///< GJ/L0 [N·m/rad]
    double k_near = 0;    ///< EI(4+phi)/(L0(1+phi)) [N·m/rad]
    double k_far = 0;     ///< EI(2-phi)/(L0(1+phi)) [N·m/rad]
    double k_shear = 0;   ///< 12EI/(L0^3(1+phi)) [N/m] (transverse, both ends free to rotate... for time step)
    // viscous damping coefficients (0 when damping_ratio = 0)
    double c_axial = 0, c_shear = 0;  ///< [N·s/m]
    double c_rot = 0;                 ///< [N·m·s/rad]
    double softening = 0;             ///< BondMaterial::softening [-]
};
BondSection make_bond_section(const BondMaterial& mat, double R_i, double R_j, double L0, double m_i, double m_j,
                              double I_i, double I_j);

/// Strength of one bond [Pa] (see bond_strength.h for the stochastic draw).
struct BondLimits {
    double compressive = INFINITY, tensile = INFINITY, shear = INFINITY;
};

/// Kinematics of the two ends of a bond (the law reads nothing else).
struct BondKinematics {
    Vec3 xi, xj;      ///< centre positions [m]
    Quat qi, qj;      ///< particle orientations
    Vec3 vi, vj;      ///< velocities [m/s] (used only for damping)
    Vec3 wi, wj;      ///< angular velocities [rad/s] (used only for damping)
    Quat ref_i, ref_j;  ///< bond frame in the body frames of i and j, fixed at creation
};

/// What the bond does to its two particles, and its internal forces.
struct BondLoads {
    Vec3 force_on_j = Vec3::Zero();   ///< force on particle j [N]; particle i receives -force_on_j
    Vec3 moment_on_i = Vec3::Zero();  ///< moment on particle i [N·m]
    Vec3 moment_on_j = Vec3::Zero();  ///< moment on particle j [N·m]
    double axial = 0;       ///< N, tension positive [N]
    double shear = 0;       ///< |V| [N]
    double torsion = 0;     ///< |T| [N·m]
    double bending_i = 0, bending_j = 0;  ///< |M| at each end [N·m]
    double strain_energy = 0;   ///< elastic energy stored in the beam [J]
    double damping_power = 0;   ///< power dissipated by bond damping [W] (>= 0)
    double stress_ratio = 0;    ///< max over criteria and ends of stress/strength [-] (>= 1 means break)
    BreakMode mode = BreakMode::None;  ///< criterion that reached its limit first, None if intact
};

/// Rotation vector of a unit quaternion (small/medium angles, accurate to O(theta^5)).
inline Vec3 rotation_vector(const Quat& r) {
    // choose the shortest rotation
    const double s = r.w() >= 0 ? 1.0 : -1.0;
    const Vec3 v = s * r.vec();
    const double n2 = v.squaredNorm();
    // theta = 2 asin(|v|) ~ 2|v| (1 + |v|^2/6 + 3|v|^4/40)
    return 2.0 * (1.0 + n2 * (1.0 / 6.0 + n2 * (3.0 / 40.0))) * v;
}

/// The force law: pure function of the kinematics, section and limits.
BondLoads timoshenko_bond_loads(const BondKinematics& k, const BondSection& s, const BondLimits& lim,
                                TensionCriterion criterion);

/// Damage law of BondMaterial::softening: the secant factor (1 - d) for the history maximum `kappa` of
/// the undamaged stress ratio; 1 while kappa <= 1, 0 once kappa >= 1 + softening.
inline double softening_factor(double kappa, double softening) {
    if (!(kappa > 1.0)) return 1.0;
    if (!(softening > 0)) return 0.0;
    const double r = 1.0 - (kappa - 1.0) / softening;
    return r > 0 ? r / kappa : 0.0;
}

/// History of a softening bond.
struct BondDamage {
    double kappa = 0;                        ///< history maximum of the undamaged stress ratio [-]
    BreakMode first_mode = BreakMode::None;  ///< criterion that first reached ratio 1
};

/// Reference damage law (scalar): from the undamaged loads of timoshenko_bond_loads(), update the history
/// and return the loads scaled by (1 - d) (forces, moments, internal forces, strain energy, damping power;
/// stress_ratio = (1 - d) x undamaged ratio, the current stress/strength). mode = first_mode once
/// kappa >= 1 + softening (broken), else None. With softening <= 0 the loads are returned unchanged
/// (brittle: broken at ratio >= 1, loads acting in the breaking step) and the history is not touched.
BondLoads soften_bond_loads(const BondLoads& undamaged, double softening, BondDamage& history);

/// Bond frame in a particle's body frame at creation: x axis along x_j - x_i, a deterministic
/// perpendicular y axis. `q_particle` is the particle's orientation at creation.
Quat initial_bond_frame(const Vec3& xi, const Vec3& xj);

}  // namespace stalk
