// Batched Timoshenko bond kernel (see bond_kernel.h). Compiled with -ffp-contract=fast (FMA where
// the target has it) and -fno-math-errno (vector square roots); see core/CMakeLists.txt.
//
// Derivation of the rearrangement (exact arithmetic; T_i = q_i ref_i, T_j = +-q_j ref_j with
// T_i.T_j >= 0, as in timoshenko_bond_loads()):
//   s = T_i + T_j, n2 = |s|^2, T_m = s/|s|; d = conj(T_i) T_j; h = conj(T_m) T_j = (1 + d)/|s| and
//   conj(T_m) T_i = conj(h).
//   With R_m = R(T_m) = [t0 t1 t2] and e_loc = R_m^T e, the smallest rotation taking x onto e_loc is
//   a = (1 + e_loc.x, 0, -e_loc.z, e_loc.y)/sqrt(2(1 + e_loc.x)) and the bond frame is
//   q_b = align T_m = T_m a. Hence conj(q_b) T_i = conj(a) conj(h), conj(q_b) T_j = conj(a) h, and
//   R(q_b) = [e, t1 - (e_loc.y/c)(t0 + e), t2 - (e_loc.z/c)(t0 + e)] with c = 1 + e_loc.x
//   (parallel transport of the mid triad onto the chord).
//   Unnormalised: R_m = R_u(s)/n2 (R_u: the quaternion matrix with n2 for 1), g = n2 c = n2 + e.R_u0,
//   |n2 a| |1 + d| = n2 sqrt(2 g) =: D, so one square root and one division give every scale.
#include "core/bond_kernel.h"

#include <cmath>
#include <stdexcept>
#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#define STALK_HAVE_X86_VARIANTS 1
#endif

namespace stalk {

namespace {

inline __attribute__((always_inline)) double mx(double a, double b) { return a < b ? b : a; }  // std::max semantics

// Rows of the gathered particle data G[row][lane].
enum GatherRow : std::size_t {
    kGxi = 0,
    kGxj = 3,
    kGqi = 6,
    kGqj = 10,  // positions (x, y, z), orientations (x, y, z, w)
    kGvi = 14,
    kGvj = 17,
    kGwi = 20,
    kGwj = 23,  // velocities, angular velocities (damping only)
    kGathered = 26
};

// Portable: baseline x86-64 (SSE2 has no gathers: the body runs as scalar code, the same for every bond).
namespace portable {
constexpr std::size_t kLanes = 2;
inline void gather(const BondKernelArgs& a, const std::uint64_t* pi, const std::uint64_t* pj, bool damping,
                   double (*G)[kLanes]) {
    for (std::size_t l = 0; l < kLanes; ++l) {
        const std::size_t i = pi[l], j = pj[l];
        for (std::size_t k = 0; k < 3; ++k) G[kGxi + k][l] = a.x[3 * i + k], G[kGxj + k][l] = a.x[3 * j + k];
        for (std::size_t k = 0; k < 4; ++k) G[kGqi + k][l] = a.q[4 * i + k], G[kGqj + k][l] = a.q[4 * j + k];
        if (damping) {
            for (std::size_t k = 0; k < 3; ++k) {
                G[kGvi + k][l] = a.v[3 * i + k], G[kGvj + k][l] = a.v[3 * j + k];
                G[kGwi + k][l] = a.w[3 * i + k], G[kGwj + k][l] = a.w[3 * j + k];
            }
        }
    }
}
inline void store_records(const double (*R)[kLanes], double* rec) {
    for (std::size_t l = 0; l < kLanes; ++l)
        for (std::size_t k = 0; k < kBondRecord; ++k) rec[l * kBondRecord + k] = R[k][l];
}
#include "core/bond_kernel_impl.h"

inline void gather_one(const double* rec, const std::uint32_t* offset, const std::uint32_t* entries, std::size_t p,
                       double* f, double* t) {
    const std::uint32_t e0 = offset[p], e1 = offset[p + 1];
    if (e0 == e1) return;
    double fx = 0, fy = 0, fz = 0, mx = 0, my = 0, mz = 0;
    for (std::uint32_t e = e0; e < e1; ++e) {
        const double* r = rec + entries[e];
        fx += r[kRecForce], fy += r[kRecForce + 1], fz += r[kRecForce + 2];
        mx += r[kRecMoment], my += r[kRecMoment + 1], mz += r[kRecMoment + 2];
    }
    f[3 * p] += fx, f[3 * p + 1] += fy, f[3 * p + 2] += fz;
    t[3 * p] += mx, t[3 * p + 1] += my, t[3 * p + 2] += mz;
}
#include "core/bond_gather_impl.h"
}  // namespace portable

#ifdef STALK_HAVE_X86_VARIANTS
#pragma GCC push_options
#pragma GCC target("avx2,fma")
namespace avx2 {
constexpr std::size_t kLanes = 4;
/// rows of 4 particles' 4-vectors P0..P3
inline void transpose_rows(__m256d P0, __m256d P1, __m256d P2, __m256d P3, double* r0, double* r1, double* r2,
                           double* r3) {
    const __m256d t0 = _mm256_unpacklo_pd(P0, P1);  // P0c0 P1c0 P0c2 P1c2
    const __m256d t1 = _mm256_unpackhi_pd(P0, P1);  // c1, c3
    const __m256d t2 = _mm256_unpacklo_pd(P2, P3);
    const __m256d t3 = _mm256_unpackhi_pd(P2, P3);
    _mm256_store_pd(r0, _mm256_permute2f128_pd(t0, t2, 0x20));
    _mm256_store_pd(r1, _mm256_permute2f128_pd(t1, t3, 0x20));
    _mm256_store_pd(r2, _mm256_permute2f128_pd(t0, t2, 0x31));
    if (r3) _mm256_store_pd(r3, _mm256_permute2f128_pd(t1, t3, 0x31));
}
inline void load3(const double* base, const std::uint64_t* idx, double (*G)[kLanes], std::size_t row) {
    const __m256i m = _mm256_set_epi64x(0, -1, -1, -1);  // 3 doubles each, no read past them
    transpose_rows(_mm256_maskload_pd(base + 3 * idx[0], m), _mm256_maskload_pd(base + 3 * idx[1], m),
                   _mm256_maskload_pd(base + 3 * idx[2], m), _mm256_maskload_pd(base + 3 * idx[3], m), G[row],
                   G[row + 1], G[row + 2], nullptr);
}
inline void load4(const double* base, const std::uint64_t* idx, double (*G)[kLanes], std::size_t row) {
    transpose_rows(_mm256_loadu_pd(base + 4 * idx[0]), _mm256_loadu_pd(base + 4 * idx[1]),
                   _mm256_loadu_pd(base + 4 * idx[2]), _mm256_loadu_pd(base + 4 * idx[3]), G[row], G[row + 1],
                   G[row + 2], G[row + 3]);
}
inline void gather(const BondKernelArgs& a, const std::uint64_t* pi, const std::uint64_t* pj, bool damping,
                   double (*G)[kLanes]) {
    load3(a.x, pi, G, kGxi);
    load3(a.x, pj, G, kGxj);
    load4(a.q, pi, G, kGqi);
    load4(a.q, pj, G, kGqj);
    if (damping) {
        load3(a.v, pi, G, kGvi);
        load3(a.v, pj, G, kGvj);
        load3(a.w, pi, G, kGwi);
        load3(a.w, pj, G, kGwj);
    }
}
inline void store_records(const double (*R)[kLanes], double* rec) {
    for (std::size_t k = 0; k < kBondRecord; k += 4) {
        // rows k..k+3 (4 lanes each) -> 4 records' components k..k+3: the 4x4 transpose is its own inverse
        alignas(32) double T[4][4];
        transpose_rows(_mm256_load_pd(R[k]), _mm256_load_pd(R[k + 1]), _mm256_load_pd(R[k + 2]),
                       _mm256_load_pd(R[k + 3]), T[0], T[1], T[2], T[3]);
        for (std::size_t l = 0; l < 4; ++l) _mm256_storeu_pd(rec + l * kBondRecord + k, _mm256_load_pd(T[l]));
    }
}
#include "core/bond_kernel_impl.h"

/// 4-wide sums (the fourth lane is 0); also used by the AVX-512 variant
inline void gather_one(const double* rec, const std::uint32_t* offset, const std::uint32_t* entries, std::size_t p,
                       double* f, double* t) {
    const std::uint32_t e0 = offset[p], e1 = offset[p + 1];
    if (e0 == e1) return;
    __m256d F = _mm256_setzero_pd(), M = _mm256_setzero_pd();
    for (std::uint32_t e = e0; e < e1; ++e) {
        const double* r = rec + entries[e];
        F = _mm256_add_pd(F, _mm256_loadu_pd(r + kRecForce));
        M = _mm256_add_pd(M, _mm256_loadu_pd(r + kRecMoment));
    }
    const __m128d flo = _mm256_castpd256_pd128(F), fhi = _mm256_extractf128_pd(F, 1);
    const __m128d mlo = _mm256_castpd256_pd128(M), mhi = _mm256_extractf128_pd(M, 1);
    _mm_storeu_pd(f + 3 * p, _mm_add_pd(_mm_loadu_pd(f + 3 * p), flo));
    _mm_store_sd(f + 3 * p + 2, _mm_add_sd(_mm_load_sd(f + 3 * p + 2), fhi));
    _mm_storeu_pd(t + 3 * p, _mm_add_pd(_mm_loadu_pd(t + 3 * p), mlo));
    _mm_store_sd(t + 3 * p + 2, _mm_add_sd(_mm_load_sd(t + 3 * p + 2), mhi));
}
#include "core/bond_gather_impl.h"
}  // namespace avx2
#pragma GCC pop_options

#pragma GCC push_options
#pragma GCC target("avx512f,avx512vl,avx512dq,fma,prefer-vector-width=512")
namespace avx512 {
constexpr std::size_t kLanes = 8;
/// rows of 8 particles' 4-vectors: lanes in slot order
inline void transpose_rows(__m512d A0, __m512d A1, __m512d A2, __m512d A3, double* r0, double* r1, double* r2,
                           double* r3) {
    // A0 = [P0 | P4], A1 = [P1 | P5], A2 = [P2 | P6], A3 = [P3 | P7] (P = 4 components)
    const __m512d t0 = _mm512_unpacklo_pd(A0, A1);  // P0c0 P1c0 P0c2 P1c2 | P4c0 P5c0 P4c2 P5c2
    const __m512d t1 = _mm512_unpackhi_pd(A0, A1);  // c1, c3
    const __m512d t2 = _mm512_unpacklo_pd(A2, A3);
    const __m512d t3 = _mm512_unpackhi_pd(A2, A3);
    const __m512i lo = _mm512_set_epi64(13, 12, 5, 4, 9, 8, 1, 0);
    const __m512i hi = _mm512_set_epi64(15, 14, 7, 6, 11, 10, 3, 2);
    _mm512_store_pd(r0, _mm512_permutex2var_pd(t0, lo, t2));
    _mm512_store_pd(r1, _mm512_permutex2var_pd(t1, lo, t3));
    _mm512_store_pd(r2, _mm512_permutex2var_pd(t0, hi, t2));
    if (r3) _mm512_store_pd(r3, _mm512_permutex2var_pd(t1, hi, t3));
}
inline __m512d pair4(const double* p, const double* q) {
    return _mm512_insertf64x4(_mm512_castpd256_pd512(_mm256_loadu_pd(p)), _mm256_loadu_pd(q), 1);
}
inline __m512d pair3(const double* p, const double* q) {  // 3 doubles each, no read past them
    return _mm512_insertf64x4(_mm512_castpd256_pd512(_mm256_maskz_loadu_pd(7, p)), _mm256_maskz_loadu_pd(7, q), 1);
}
inline void load3(const double* base, const std::uint64_t* idx, double (*G)[kLanes], std::size_t row) {
    const double* p[8];
    for (int l = 0; l < 8; ++l) p[l] = base + 3 * idx[l];
    transpose_rows(pair3(p[0], p[4]), pair3(p[1], p[5]), pair3(p[2], p[6]), pair3(p[3], p[7]), G[row], G[row + 1],
                   G[row + 2], nullptr);
}
inline void load4(const double* base, const std::uint64_t* idx, double (*G)[kLanes], std::size_t row) {
    const double* p[8];
    for (int l = 0; l < 8; ++l) p[l] = base + 4 * idx[l];
    transpose_rows(pair4(p[0], p[4]), pair4(p[1], p[5]), pair4(p[2], p[6]), pair4(p[3], p[7]), G[row], G[row + 1],
                   G[row + 2], G[row + 3]);
}
inline void gather(const BondKernelArgs& a, const std::uint64_t* pi, const std::uint64_t* pj, bool damping,
                   double (*G)[kLanes]) {
    load3(a.x, pi, G, kGxi);
    load3(a.x, pj, G, kGxj);
    load4(a.q, pi, G, kGqi);
    load4(a.q, pj, G, kGqj);
    if (damping) {
        load3(a.v, pi, G, kGvi);
        load3(a.v, pj, G, kGvj);
        load3(a.w, pi, G, kGwi);
        load3(a.w, pj, G, kGwj);
    }
}
inline void store_records(const double (*R)[kLanes], double* rec) {
    for (std::size_t k = 0; k < kBondRecord; k += 4) {
        // rows k..k+3 (8 lanes) -> [record l | record l+4] components k..k+3 (transpose_rows is its own inverse)
        alignas(64) double T[4][8];
        transpose_rows(_mm512_load_pd(R[k]), _mm512_load_pd(R[k + 1]), _mm512_load_pd(R[k + 2]),
                       _mm512_load_pd(R[k + 3]), T[0], T[1], T[2], T[3]);
        for (std::size_t l = 0; l < 4; ++l) {
            const __m512d v = _mm512_load_pd(T[l]);
            _mm256_storeu_pd(rec + l * kBondRecord + k, _mm512_castpd512_pd256(v));
            _mm256_storeu_pd(rec + (l + 4) * kBondRecord + k, _mm512_extractf64x4_pd(v, 1));
        }
    }
}
#include "core/bond_kernel_impl.h"
}  // namespace avx512
#pragma GCC pop_options
#endif

bool cpu_has(BondKernelIsa isa) {
    switch (isa) {
        case BondKernelIsa::Portable:
            return true;
#ifdef STALK_HAVE_X86_VARIANTS
        case BondKernelIsa::Avx2Fma:
            __builtin_cpu_init();
            return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
        case BondKernelIsa::Avx512:
            __builtin_cpu_init();
            return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vl") &&
                   __builtin_cpu_supports("avx512dq") && __builtin_cpu_supports("fma");
#else
        default:
            return false;
#endif
    }
    return false;
}

BondKernelIsa best_isa() {
    if (cpu_has(BondKernelIsa::Avx512)) return BondKernelIsa::Avx512;
    if (cpu_has(BondKernelIsa::Avx2Fma)) return BondKernelIsa::Avx2Fma;
    return BondKernelIsa::Portable;
}

BondKernelIsa& current_isa() {
    static BondKernelIsa isa = best_isa();
    return isa;
}

}  // namespace

std::size_t evaluate_bond_blocks(const BondKernelArgs& a, std::size_t block_begin, std::size_t block_end) {
    if (block_begin >= block_end) return 0;
    switch (current_isa()) {
#ifdef STALK_HAVE_X86_VARIANTS
        case BondKernelIsa::Avx512:
            return avx512::run(a, block_begin, block_end);
        case BondKernelIsa::Avx2Fma:
            return avx2::run(a, block_begin, block_end);
#endif
        default:
            return portable::run(a, block_begin, block_end);
    }
}

void gather_bond_records(const double* rec, const std::uint32_t* offset, const std::uint32_t* entries, std::size_t p0,
                         std::size_t p1, double* f, double* t) {
#ifdef STALK_HAVE_X86_VARIANTS
    if (current_isa() != BondKernelIsa::Portable) return avx2::gather_records(rec, offset, entries, p0, p1, f, t);
#endif
    portable::gather_records(rec, offset, entries, p0, p1, f, t);
}

void gather_bond_records_listed(const double* rec, const std::uint32_t* offset, const std::uint32_t* entries,
                                const std::uint32_t* particles, std::size_t count, const std::uint32_t* first_block,
                                std::size_t block_begin, std::size_t p_begin, std::size_t p_end, double* f, double* t) {
#ifdef STALK_HAVE_X86_VARIANTS
    if (current_isa() != BondKernelIsa::Portable)
        return avx2::gather_listed(rec, offset, entries, particles, count, first_block, block_begin, p_begin, p_end, f,
                                   t);
#endif
    portable::gather_listed(rec, offset, entries, particles, count, first_block, block_begin, p_begin, p_end, f, t);
}

void gather_bond_records_rest(const double* rec, const std::uint32_t* offset, const std::uint32_t* entries,
                              const std::uint32_t* first_block, const std::uint32_t* last_block, std::size_t block_begin,
                              std::size_t block_end, std::size_t p_begin, std::size_t p_end, double* f, double* t) {
#ifdef STALK_HAVE_X86_VARIANTS
    if (current_isa() != BondKernelIsa::Portable)
        return avx2::gather_rest(rec, offset, entries, first_block, last_block, block_begin, block_end, p_begin, p_end,
                                 f, t);
#endif
    portable::gather_rest(rec, offset, entries, first_block, last_block, block_begin, block_end, p_begin, p_end, f, t);
}

BondKernelIsa bond_kernel_isa() { return current_isa(); }

bool bond_kernel_isa_supported(BondKernelIsa isa) { return cpu_has(isa); }

void set_bond_kernel_isa(BondKernelIsa isa) {
    if (!cpu_has(isa))
        throw std::invalid_argument("bond kernel variant " + to_string(isa) + " is not supported by this CPU");
    current_isa() = isa;
}

std::string to_string(BondKernelIsa isa) {
    switch (isa) {
        case BondKernelIsa::Avx512:
            return "avx512";
        case BondKernelIsa::Avx2Fma:
            return "avx2_fma";
        default:
            return "portable";
    }
}

}  // namespace stalk
