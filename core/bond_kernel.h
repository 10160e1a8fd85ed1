// Batched evaluation of the corotational Timoshenko bond law (timoshenko_bond.h) over a packed,
// block-interleaved copy of the bonds: the engine's hot loop.
//
// The kernel evaluates the same law as timoshenko_bond_loads(), rearranged for throughput (one
// quaternion product instead of three after the end triads, one square root and one division for
// the bond frame, reciprocal section constants) and vectorised over bonds with `omp simd`.
// It agrees with the reference to round-off (tests/test_bond_kernel.cpp asserts 1e-12 relative).
//
// Determinism: every slot is evaluated by the same vector instructions (the packed arrays are
// padded to whole blocks and a block is the unit of work), so a bond's result does not depend on
// which thread evaluates it or where the thread's range starts. The instruction-set variant
// (AVX-512, AVX2+FMA, or portable baseline x86-64) is chosen once per process from the CPU; the
// variants differ from each other by round-off only (FMA).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

namespace stalk {

/// Bonds per block: the unit of work and of the packed layout (a multiple of every vector width used).
constexpr std::size_t kBondBlock = 8;

/// Fields of the packed kernel input. Layout is block-interleaved: field f of slot s is at
/// in[(s / kBondBlock * kBondInFields + f) * kBondBlock + s % kBondBlock], so one base pointer and
/// constant offsets reach every field of a block.
enum BondInField : std::size_t {
    kInRiw,
    kInRix,
    kInRiy,
    kInRiz,  ///< reference frame in the body frame of i (w, x, y, z)
    kInRjw,
    kInRjx,
    kInRjy,
    kInRjz,  ///< ... of j
    kInL0,
    kInKAxial,
    kInKTorsion,
    kInKNear,
    kInKFar,  ///< section constants
    kInCAxial,
    kInCShear,
    kInCRot,    ///< damping coefficients (read only when damping)
    kInCompN,   ///< 1 / (A sigma_c)   (0 for a strength <= 0: the caller forces the ratio)
    kInCompM,   ///< r_b / (I sigma_c)
    kInTensN,   ///< 1 / (A sigma_t)
    kInTensM,   ///< r_b / (I sigma_t)
    kInShearT,  ///< r_b / (J sigma_s)
    kInShearV,  ///< 4 / (3 A sigma_s)
    kBondInFields
};
/// Fields of the packed kernel output (same block-interleaved layout): diagnostics and breakage.
enum BondOutField : std::size_t {
    kOutEnergy,   ///< strain energy
    kOutDamping,  ///< damping power (written only when damping)
    kOutRatio,    ///< stress ratio
    kOutMode,     ///< BreakMode as a number (0 none, 1 compression, 2 tension, 3 shear)
    kOutAxial,    ///< N
    kOutShear,    ///< |V|
    kOutTorsion,  ///< |T|
    kOutBend2i,
    kOutBend2j,  ///< |M_i|^2, |M_j|^2
    kBondOutFields
};
/// The loads of slot s on its two particles, rec[kBondRecord s ...]: what particle i receives (minus the
/// force on j, the moment on i) then what particle j receives (the force on j, the moment on j), each
/// vector as (x, y, z, 0), so the per-particle gather is one loop of 4-wide vector additions.
constexpr std::size_t kBondRecord = 16;
constexpr std::size_t kRecSideI = 0, kRecSideJ = 8;  ///< offsets of the two halves
constexpr std::size_t kRecForce = 0, kRecMoment = 4;  ///< offsets within a half
/// Index of field f of slot s in a block-interleaved array with `fields` fields.
constexpr std::size_t packed_index(std::size_t s, std::size_t f, std::size_t fields) {
    return (s / kBondBlock * fields + f) * kBondBlock + s % kBondBlock;
}

/// Arguments of the kernel: particle arrays (flat AoS: x[3p+k], q[4p+k] in Eigen coefficient order
/// x, y, z, w) and the packed slot arrays (n_slots a multiple of kBondBlock).
struct BondKernelArgs {
    const double* x = nullptr;
    const double* q = nullptr;
    const double* v = nullptr;          ///< only read when damping
    const double* w = nullptr;          ///< only read when damping
    const std::uint64_t* pi = nullptr;  ///< per slot; 64-bit so the index vectors match the double vectors
    const std::uint64_t* pj = nullptr;
    const double* in = nullptr;  ///< kBondInFields per slot, block-interleaved
    double* out = nullptr;       ///< kBondOutFields per slot, block-interleaved
    double* rec = nullptr;       ///< kBondRecord per slot
    bool damping = false;        ///< evaluate the viscous bond damping
    bool outer_fibre = true;     ///< TensionCriterion::OuterFibre (else ReferenceMinus)
};

/// Evaluate blocks [block_begin, block_end); returns the number of slots with ratio >= 1.
std::size_t evaluate_bond_blocks(const BondKernelArgs& a, std::size_t block_begin, std::size_t block_end);

/// Add the loads on each particle p in [p0, p1) to f[3p..3p+2] and t[3p..3p+2]: the halves of the
/// records at rec + entries[offset[p] .. offset[p+1]) (offsets of record halves, in a fixed order) are
/// summed in that order, starting from zero (the same additions in every variant: bitwise identical).
void gather_bond_records(const double* rec, const std::uint32_t* offset, const std::uint32_t* entries, std::size_t p0,
                         std::size_t p1, double* f, double* t);

/// gather_bond_records for those of the particles particles[0 .. count) (in that order) that lie in
/// [p_begin, p_end) and whose records all come from kernel blocks at or after block_begin (first_block:
/// per particle, the first block its records come from). The loads of one particle are summed exactly
/// as gather_bond_records sums them, so which call gathers a particle never changes its result.
void gather_bond_records_listed(const double* rec, const std::uint32_t* offset, const std::uint32_t* entries,
                                const std::uint32_t* particles, std::size_t count, const std::uint32_t* first_block,
                                std::size_t block_begin, std::size_t p_begin, std::size_t p_end, double* f, double* t);

/// gather_bond_records for the particles of [p_begin, p_end) with records of which some come from
/// outside the blocks [block_begin, block_end) (first_block, last_block: per particle, the first and
/// last block its records come from): what gather_bond_records_listed left for after the barrier.
void gather_bond_records_rest(const double* rec, const std::uint32_t* offset, const std::uint32_t* entries,
                              const std::uint32_t* first_block, const std::uint32_t* last_block, std::size_t block_begin,
                              std::size_t block_end, std::size_t p_begin, std::size_t p_end, double* f, double* t);

/// Instruction-set variant of the kernel.
enum class BondKernelIsa { Portable, Avx2Fma, Avx512 };
/// Variant used by evaluate_bond_blocks (the best one the CPU supports, unless overridden).
BondKernelIsa bond_kernel_isa();
/// Override the variant (tests, benchmarks; a variant the CPU lacks is refused with
/// std::invalid_argument). Not thread-safe: call it between evaluations.
void set_bond_kernel_isa(BondKernelIsa isa);
bool bond_kernel_isa_supported(BondKernelIsa isa);
std::string to_string(BondKernelIsa isa);

}  // namespace stalk
