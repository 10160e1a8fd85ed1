// Test helpers for the instruction-set variants of the vectorised kernels (bond_kernel.h): the
// variants this CPU supports, and a guard that restores the selected variant at scope exit.
#pragma once

#include "core/bond_kernel.h"

#include <vector>

namespace stalk::testing {

inline std::vector<BondKernelIsa> supported_isas() {
    std::vector<BondKernelIsa> v;
    for (BondKernelIsa isa : {BondKernelIsa::Portable, BondKernelIsa::Avx2Fma, BondKernelIsa::Avx512})
        if (bond_kernel_isa_supported(isa)) v.push_back(isa);
    return v;
}

struct IsaGuard {
    BondKernelIsa saved = bond_kernel_isa();
    ~IsaGuard() { set_bond_kernel_isa(saved); }
};

}  // namespace stalk::testing
