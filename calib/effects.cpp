#include "calib/effects.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace stalk {

const std::vector<EffectInfo>& effect_library() {
    static const std::vector<EffectInfo> lib = {
        {"compliance", "m/N",
         "the testing machine and its fixtures deform: a spring in series with the moving tool, so the crosshead "
         "travel the machine records exceeds the tool's travel by compliance x force",
         "bending, compression",
         "measured force below the model in the elastic range and ahead of the peak; peak and every feature shifted "
         "to larger recorded displacement; the error grows with the force",
         2e-6, 0.0, 1e-4},
        {"seating", "m",
         "the machine zero was taken before the tool seated on the specimen: the tool travels this far before "
         "contact and the whole curve is shifted",
         "bending, compression",
         "a zero-force toe at the start of the measured curve, then measured below the model where the model "
         "rises (negative residual where the slope is high, small where the curve is flat)",
         2e-4, 0.0, 5e-3},
        {"bond_damping", "-",
         "rate-dependent (viscous) bond forces: the fibre matrix dissipates energy in proportion to the strain rate",
         "bending, compression, cutting",
         "measured force above the model while loading, below while unloading (hysteresis); larger cutting work",
         // 0.25, not 0.05: at 0.05 the screening run differed from the base mostly by which bonds broke (the
         // one-step estimate of a hidden 1.0 was 0.023, t 2.7; at 0.25: t 5.0)
         0.25, 0.0, 1.0},
        {"softening", "-",
         "bonds soften after their strength is reached (damage with a fracture energy) instead of failing at once: "
         "fibres pull out and bridge the crack",
         "bending, compression, cutting",
         "measured force above the model after the peak (gentler decline, fewer drops), larger cutting work; "
         "elastic range unchanged",
         2.0, 0.0, 10.0},
        {"pith", "-",
         "a soft bonded pith core fills the rind tube (modulus ratio pith/rind, literature about 1/17)",
         "bending, compression, cutting",
         "measured force above the model growing with deformation, strongest in the compression plateau and rise; "
         "larger cutting work",
         1.0 / 17.0, 0.0, 0.5},
        {"tool_friction", "-",
         "friction between the stalk and the steel supports, anvil, plates and knife differs from the assumed "
         "coefficient",
         "bending, compression, cutting",
         "a force difference that grows with the sliding at the contacts: large deflection in bending and "
         "compression, cutting work",
         0.1, -0.25, 0.7},
        {"transverse_stiffness", "-",
         "the rind is anisotropic: its modulus across the fibres (the bonds within a cross-section, which carry the "
         "ring's ovalisation) differs from the modulus along them (axial bonds); gamma = ln(transverse / axial "
         "modulus), 0 = isotropic (wood: ln 0.05-0.1 = -3.0 to -2.3)",
         "bending, compression, cutting",
         "compression force off in proportion to the deflection (elastic plateau slope), bending almost unchanged in "
         "the elastic range but the cross-section's flattening under the anvil changes the approach to the peak",
         0.3, -3.0, 0.7},
        {"transverse_strength", "-",
         "the rind is weaker across the fibres than along them: the strengths of the bonds within a cross-section "
         "differ from the axial bonds'; gamma = ln(transverse / axial strength), 0 = one set of strengths (wood: "
         "transverse strengths a tenth of the longitudinal or less)",
         "bending, compression, cutting",
         "compression yields at a different force than bending asks for: with one set of strengths fitted to both, "
         "the compression peak is off one way and the bending peak the other; the crushing under the anvil and the "
         "cutting work change with it",
         0.3, -3.0, 0.7},
        {"gravity", "-",
         "self-weight of the specimen in the press tests (fraction of g; cutting always has gravity)",
         "bending, compression",
         "a constant preload of the order of the weight (0.3 N): negligible unless forces are tiny",
         1.0, 0.0, 1.0},
    };
    return lib;
}

const EffectInfo& effect_info(const std::string& name) {
    for (const EffectInfo& e : effect_library())
        if (e.name == name) return e;
    std::string names;
    for (const EffectInfo& e : effect_library()) names += (names.empty() ? "" : ", ") + e.name;
    throw std::invalid_argument("unknown effect \"" + name + "\" (known: " + names + ")");
}

void apply_effect(LabSetup& lab, const std::string& name, double gamma) {
    const EffectInfo& info = effect_info(name);
    if (!std::isfinite(gamma) || gamma < info.lower - 1e-15 || gamma > info.upper + 1e-15)
        throw std::invalid_argument("effect " + name + ": gamma must lie in [" + std::to_string(info.lower) + ", " +
                                    std::to_string(info.upper) + "] " + info.unit + " (got " + std::to_string(gamma) +
                                    ")");
    if (name == "compliance") {
        lab.bending.machine_compliance += gamma;
        lab.compression.machine_compliance += gamma;
    } else if (name == "seating") {
        lab.bending.seating_offset += gamma;
        lab.compression.seating_offset += gamma;
    } else if (name == "bond_damping") {
        lab.material.bond.damping_ratio = std::max(0.0, lab.material.bond.damping_ratio + gamma);
    } else if (name == "softening") {
        lab.material.bond.softening += gamma;
    } else if (name == "pith") {
        lab.specimen.pith_modulus_ratio += gamma;
    } else if (name == "tool_friction") {
        lab.material.tool.friction = std::max(0.0, lab.material.tool.friction + gamma);
    } else if (name == "transverse_stiffness") {
        lab.specimen.transverse_modulus_ratio *= std::exp(gamma);  // gamma = 0: exactly the base ratio
    } else if (name == "transverse_strength") {
        lab.specimen.transverse_strength_ratio *= std::exp(gamma);
    } else if (name == "gravity") {
        lab.bending.gravity += gamma * 9.81;
        lab.compression.gravity += gamma * 9.81;
    }
}

}  // namespace stalk
