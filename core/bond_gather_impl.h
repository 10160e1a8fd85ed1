// Included once per instruction-set namespace of bond_kernel.cpp, after that namespace's
// gather_one(rec, offset, entries, p, f, t) (the loads of one particle, summed in CSR order).
// Not a header of its own: no include guard, no namespace.

inline void gather_records(const double* rec, const std::uint32_t* offset, const std::uint32_t* entries,
                           std::size_t p0, std::size_t p1, double* f, double* t) {
    for (std::size_t p = p0; p < p1; ++p) gather_one(rec, offset, entries, p, f, t);
}

inline void gather_listed(const double* rec, const std::uint32_t* offset, const std::uint32_t* entries,
                          const std::uint32_t* particles, std::size_t count, const std::uint32_t* first_block,
                          std::size_t block_begin, std::size_t p_begin, std::size_t p_end, double* f, double* t) {
    for (std::size_t k = 0; k < count; ++k) {
        const std::uint32_t p = particles[k];
        if (first_block[p] >= block_begin && p >= p_begin && p < p_end) gather_one(rec, offset, entries, p, f, t);
    }
}

inline void gather_rest(const double* rec, const std::uint32_t* offset, const std::uint32_t* entries,
                        const std::uint32_t* first_block, const std::uint32_t* last_block, std::size_t block_begin,
                        std::size_t block_end, std::size_t p_begin, std::size_t p_end, double* f, double* t) {
    for (std::size_t p = p_begin; p < p_end; ++p)
        if (offset[p] != offset[p + 1] && (first_block[p] < block_begin || last_block[p] >= block_end))
            gather_one(rec, offset, entries, p, f, t);
}
