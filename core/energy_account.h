// Energy account of a simulation [J]. Powers are integrated every step; stored energies are
// refreshed on request. Balance: work_in = (stored + kinetic - initial) + dissipated.
#pragma once

#include <algorithm>
#include <cmath>

namespace stalk {

struct EnergyAccount {
    // current (stored)
    double kinetic = 0;          ///< translational + rotational kinetic energy of the particles
    double bond_strain = 0;      ///< elastic energy of intact bonds
    double contact_elastic = 0;  ///< elastic energy of particle-particle and particle-tool contacts
    double gravity_potential = 0;///< -sum m g.(x - x0) of the particles
    double initial = 0;          ///< kinetic + strain + contact energy at initialisation
    // work done on the particles so far
    double work_tools = 0;       ///< by all tools (prescribed and pendulum)
    double work_external = 0;    ///< by constant external forces and torques
    double work_constraints = 0; ///< by prescribed-velocity constraints (reaction forces)
    // dissipated so far
    double local_damping = 0;
    double viscous_damping = 0;
    double bond_damping = 0;
    double contact_damping = 0;
    double friction = 0;
    double rolling_friction = 0;  ///< rolling resistance of contacts
    double broken_bonds = 0;     ///< strain energy released by bonds when they broke, plus softening damage (BondMaterial::softening)

    double stored() const { return kinetic + bond_strain + contact_elastic + gravity_potential; }
    double work_in() const { return work_tools + work_external + work_constraints; }
    double dissipated() const {
        return local_damping + viscous_damping + bond_damping + contact_damping + friction + rolling_friction + broken_bonds;
    }
    /// work_in - (stored - initial) - dissipated: zero for a perfect account.
    double balance_error() const { return work_in() - (stored() - initial) - dissipated(); }
    /// |balance_error| relative to the largest energy flow in the account.
    double relative_balance_error() const {
        const double scale = std::max({std::abs(work_in()), kinetic, bond_strain, contact_elastic,
                                       std::abs(gravity_potential), std::abs(initial), dissipated(), 1e-300});
        return std::abs(balance_error()) / scale;
    }
    /// Kinetic over elastic (bond + contact) energy: small in a quasi-static run.
    double kinetic_to_strain_ratio() const {
        const double u = bond_strain + contact_elastic;
        return u > 0 ? kinetic / u : (kinetic > 0 ? INFINITY : 0.0);
    }
};

}  // namespace stalk
