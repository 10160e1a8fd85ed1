// The virtual laboratory: the seed paper's three tests on the bonded internode. Each test is a
// loading protocol (rigid tools and their motion) composed with a measurement (what is sampled and
// when), run on a Simulation; nothing subclasses the solver.
//
// Frame: specimen axis along global x, centred at the origin; cross-section in y-z; "down" is -z.
//   bending     : two cylindrical supports (axes along y) under the specimen at x = +-span/2; a
//                 cylindrical anvil above mid-span moves down at constant speed to the end
//                 displacement, then back up. Curve: anvil force [N] against anvil displacement [m].
//   compression : the internode lies between two flat plates (normals +-z); the upper plate moves
//                 down to the end deflection (fraction of the diameter), then back. Curve: plate force
//                 [N] against deflection [fraction of D], loading (branch 0) and unloading (branch 1).
//   cutting     : a pendulum (pivot axis along x, above the specimen) carries a knife whose edge is
//                 radial; the specimen rests against two cylindrical supports (axes along z) behind
//                 it at x = +-support_span/2, and the knife cuts through the cross-section x = 0.
//                 Result: cutting work = energy the pendulum loses in the specimen [J].
#pragma once

#include "core/bond_strength.h"
#include "core/cancel.h"
#include "core/simulation.h"
#include "core/specimen.h"

#include <filesystem>
#include <functional>
#include <string>
#include <vector>

namespace stalk {

/// Material parameters of the model (units SI; defaults inside the literature ranges of physics.md §5).
struct MaterialSpec {
    BondMaterial bond;            ///< beam modulus, Poisson ratio, bond radius multiplier, damping, tension criterion
    StrengthSpec strength;        ///< mean strengths S_C, S_T, S_S and their CoVs, distribution, non-positive rule
    ContactMaterial particle;     ///< particle-particle contact material (friction 0.227: straw-straw, proxy)
    ContactMaterial tool;         ///< steel tools (E 210 GPa, nu 0.3, friction 0.271: straw-steel, proxy)
    MaterialSpec();
};
void validate(const MaterialSpec& m);

struct BendingProtocol {
    double span = 0.100;            ///< support distance [m] (physics.md §7 plans with 100 mm)
    double support_radius = 0.005;  ///< [m]
    double anvil_radius = 0.005;    ///< [m]
    double speed = 0.125;           ///< anvil speed [m/s]; quasi-static with simulation.local_damping 0.7 (README: convergence)
    double end_displacement = 0.020;///< anvil travel before unloading [m]
    bool unload = true;             ///< move the anvil back until it leaves the specimen
    double sample_every = 1e-4;     ///< curve sample spacing in anvil travel [m]
    /// Testing-machine compliance [m/N], >= 0; default 0 = rigid machine (today's model). A spring of
    /// this compliance sits in series between the crosshead (which follows the programme) and the
    /// anvil (a body of the specimen's mass, critically damped against the spring); the curve's x is
    /// the crosshead travel, as a real machine records it. Quasi-static: x = anvil travel + c F.
    double machine_compliance = 0;
    /// Seating offset [m], >= 0; default 0. The anvil starts this far above contact and the curve's x
    /// is counted from its start (machine zero taken before seating): a zero-force toe of this length,
    /// the rest of the curve shifted right by it. The anvil still travels end_displacement past contact.
    double seating_offset = 0;
    /// Gravity along -z [m/s²], >= 0; default 0 = no gravity (today's press test). When > 0 the supports
    /// are raised to touch the specimen (it rests on them from the start; it settles during the first
    /// steps); its weight (~0.3 N) loads the supports, the anvil sees it only through the curve's start.
    double gravity = 0;
    /// Fraction of the critical time step during the bending test, in (0, 1], instead of
    /// simulation.time_step_fraction (an explicit simulation.time_step still wins). At 0.45 instead
    /// of 0.3 of the estimate without local damping the 32-seed mean peak at 0.125 m/s moves by 0.4 %
    /// (README: convergence study); the larger step pays for the slower anvil. Since the estimate takes
    /// the local damping 0.7 in (1/sqrt(1.7) of the one before) the same step is 0.59 of it (+0.6 %).
    double time_step_fraction = 0.59;
};

struct CompressionProtocol {
    double end_deflection = 0.75;   ///< plate travel as a fraction of the diameter [-] (seed: up to 75 %)
    double speed = 0.5;             ///< plate speed [m/s]; quasi-static with simulation.local_damping 0.7 (README: convergence)
    bool unload = true;             ///< move the plate back until it leaves the specimen
    double sample_every = 0.005;    ///< curve sample spacing in deflection [fraction of D]
    /// Testing-machine compliance [m/N], >= 0; default 0 = rigid machine. As BendingProtocol: a spring
    /// in series with the upper plate; the curve's x is the crosshead travel / D.
    double machine_compliance = 0;
    /// Seating offset [m], >= 0; default 0. The upper plate starts this far above the specimen; x is
    /// counted from its start (toe of offset/D); the plate still travels end_deflection * D past contact.
    double seating_offset = 0;
    /// Gravity along -z [m/s²], >= 0; default 0 = no gravity. The specimen rests on the lower plate.
    double gravity = 0;
};

struct CuttingProtocol {
    double pendulum_mass = 5.0;       ///< [kg]
    double arm_length = 0.5;          ///< pivot to knife edge centre (= centre of mass) [m]
    double pendulum_inertia = 0;      ///< about the pivot [kg m²]; 0 = point mass: mass * arm_length²
    double release_angle_deg = 150;   ///< release angle from the vertical [deg] (Charpy-like); impact ~4.3 m/s
    double knife_thickness = 1.0e-3;  ///< [m] (edge radius = thickness/2)
    double knife_height = 0.030;      ///< blade depth behind the edge [m]
    double knife_half_length = 0.015; ///< half length of the radial edge [m] (> D/2)
    double support_span = 0.060;      ///< distance between the two supports behind the specimen [m]
    double support_radius = 0.005;    ///< [m]
    double max_time = 0.03;           ///< simulated time limit after first contact window opens [s]
    double sample_every = 2e-5;       ///< knife force sampling interval [s]
    /// Numerical damping during the cut. simulation.local_damping and simulation.viscous_damping are
    /// quasi-static devices for the press tests and are NOT applied here: on an impact they would
    /// take energy from the specimen that the pendulum then counts as cutting work. The physical
    /// dissipation (bond damping_ratio, contact restitution, friction) acts in every test.
    double local_damping = 0;         ///< Cundall local damping of the specimen during the cut [-], in [0, 1)
    double viscous_damping = 0;       ///< mass-proportional viscous damping during the cut [1/s], >= 0
    /// Fraction of the critical time step during the cut, in (0, 1], instead of
    /// simulation.time_step_fraction (an explicit simulation.time_step still wins). At 0.3 the mean
    /// cutting work is 10 % above its value at 0.15 (README: convergence study).
    double time_step_fraction = 0.15;
};
void validate(const BendingProtocol& p, double diameter);
void validate(const CompressionProtocol& p);
void validate(const CuttingProtocol& p, double diameter);

/// Options of a run that do not change the physics of the test.
struct RunOptions {
    /// time step fraction, damping, blow-up check (particle_material is set from MaterialSpec).
    /// Defaults: time_step_fraction 0.39, local_damping 0.7 (Cundall's quasi-static value, used by the
    /// press tests only; the cutting test has its own damping fields, 0 by default). 0.39 of the
    /// estimate with the local damping in it is the step the convergence study chose as 0.3 of the
    /// estimate without it (-0.3 %).
    SimulationOptions simulation;
    std::filesystem::path vtk_dir;      ///< write a VTK series here when not empty
    std::size_t vtk_frames = 50;        ///< number of VTK frames over the run
    std::function<void(double fraction, const std::string& status)> progress;  ///< optional
    /// Cancellation flag (optional, not owned): polled about a hundred times per test, where progress
    /// is reported; when set the test throws stalk::Cancelled (core/cancel.h). The program points it
    /// at its SIGINT/SIGTERM flag.
    const std::atomic<bool>* cancel = nullptr;
    RunOptions();
};

struct CurveSample {
    double x = 0;          ///< anvil/plate travel [m] (bending), deflection [fraction of D] (compression), time [s] (cutting)
    double force = 0;      ///< tool force along its motion [N]
    int branch = 0;        ///< 0 loading, 1 unloading
    double time = 0;       ///< [s]
    double kinetic_ratio = 0;  ///< kinetic / elastic energy at the sample [-]
    std::size_t broken = 0;    ///< bonds broken so far (including those broken from the start)
};

/// The qualitative observations of the seed, as numbers.
struct Qualitative {
    double ovalisation_max = 0;       ///< (D_max - D_min)/(D_max + D_min) of the loaded section at maximum deformation [-]
    double ovalisation_end = 0;       ///< the same after unloading [-]
    double residual_deflection = 0;   ///< bending: mid-span sag after unloading [m]; compression: height loss [fraction of D]
    double springback = 0;            ///< recovered fraction of the maximum deformation after unloading [-]
    double cut_spread = 0;            ///< cutting: RMS distance of broken bonds from the knife plane [m]
    double cut_within_d = 0;          ///< cutting: fraction of broken bonds within one sphere diameter of the plane [-]
};

struct TestRun {
    std::string test;                 ///< "bending", "compression", "cutting"
    std::uint64_t seed = 0;
    SpecimenInfo specimen;
    std::vector<CurveSample> curve;
    double cutting_work = 0;          ///< [J] (cutting only)
    double impact_speed = 0;          ///< knife speed at first contact [m/s] (cutting only)
    double peak_force = 0;            ///< [N]
    double peak_x = 0;                ///< x at the peak force (units of CurveSample::x)
    EnergyAccount energy;             ///< at the end of the run
    double max_kinetic_ratio = 0;     ///< largest kinetic/elastic ratio over the loading samples with force > 5 % of peak
    std::vector<BreakEvent> breaks;
    Qualitative qualitative;
    std::size_t steps = 0;
    double dt = 0;                    ///< [s]
    double wall_seconds = 0;
};

TestRun run_bending(const SpecimenSpec& spec, const MaterialSpec& mat, const BendingProtocol& p, std::uint64_t seed,
                    const RunOptions& opt = {});
TestRun run_compression(const SpecimenSpec& spec, const MaterialSpec& mat, const CompressionProtocol& p,
                        std::uint64_t seed, const RunOptions& opt = {});
TestRun run_cutting(const SpecimenSpec& spec, const MaterialSpec& mat, const CuttingProtocol& p, std::uint64_t seed,
                    const RunOptions& opt = {});

}  // namespace stalk
