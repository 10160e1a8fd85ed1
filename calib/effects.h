// The effect library of the residual loop (issue 6): physical effects the base model lacks, each
// switched on by one parameter gamma, with gamma = 0 exactly today's model.
//
// Every effect is a real option of the engine or of the test protocol (core/lab.h, core/specimen.h,
// core/timoshenko_bond.h), never a correction added to a curve. apply_effect() maps gamma onto a
// LabSetup; the diagnosis (calib/diagnose.h) perturbs one gamma at a time to screen the residual.
//
//   name           gamma [unit]                     what changes in the model / protocol
//   compliance     machine compliance [m/N]         a spring in series with the anvil / upper plate; the
//                                                  curve's abscissa is the crosshead travel
//   seating        seating offset [m]               the tool starts this far before contact and the
//                                                  machine zero is its start: zero-force toe, curve shifted
//   bond_damping   added bond damping ratio [-]     rate-dependent (viscous) bond forces
//   softening      softening span [-]               post-peak damage law: the bond softens linearly from its
//                                                  strength to zero over (softening x peak strain) instead
//                                                  of breaking at once (fracture energy instead of brittle)
//   pith           pith/rind modulus ratio [-]      a soft bonded core inside the rind (literature ~1/17)
//   tool_friction  added steel friction [-]         friction at supports, anvil, plates and knife
//   transverse_stiffness  ln(transverse/axial modulus) [-]   the bonds within a cross-section (across the
//                                                  fibres) stiffer or softer than the axial ones (along them)
//   transverse_strength   ln(transverse/axial strength) [-]  the same for the three bond strengths
//   gravity        fraction of g [-]                self-weight in the press tests (cutting always has it)
#pragma once

#include "calib/calibration.h"

#include <string>
#include <vector>

namespace stalk {

struct EffectInfo {
    std::string name;        ///< identifier used in configs, results and on the command line
    std::string unit;        ///< unit of gamma
    std::string phenomenon;  ///< the physics in one sentence
    std::string acts_on;     ///< tests it changes
    std::string signature;   ///< the residual it leaves when the model lacks it
    double step = 0;         ///< screening perturbation: small, but large enough that the finite difference is
                             ///< resolved above the seed noise (CandidateScore::resolution) [unit]
    double lower = 0;        ///< bounds of gamma during the refit [unit]
    double upper = 0;
    bool one_sided() const { return lower >= 0; }  ///< only gamma > 0 is physical: one-sided score test
};

/// All effects, in a fixed order.
const std::vector<EffectInfo>& effect_library();
/// The entry of `name`; throws std::invalid_argument listing the known names.
const EffectInfo& effect_info(const std::string& name);
/// The lab with effect `name` at size gamma on top of `lab` (additive effects add to the base value).
void apply_effect(LabSetup& lab, const std::string& name, double gamma);

}  // namespace stalk
