#include "uq/ensemble.h"

#include "core/seeding.h"
#include "core/validation.h"
#include "uq/mpi_env.h"

#include <cstring>
#include <stdexcept>

namespace stalk {

namespace {
const char* const kTests[3] = {"bending", "compression", "cutting"};
/// A rank's failure text when its runs were cancelled (SIGINT/SIGTERM): every rank then throws Cancelled.
const char* const kCancelledTag = "\x01" "cancelled";

/// What a member contributes to the statistics of one test (raw, before any averaging).
struct MemberTest {
    std::vector<double> x, force;
    std::vector<int> branch;
    double peak_force = 0, peak_x = 0, cutting_work = 0, area = 0, broken = 0, from_start = 0;
};

MemberTest extract(const TestRun& r) {
    MemberTest m;
    for (const CurveSample& s : r.curve) {
        m.x.push_back(s.x);
        m.force.push_back(s.force);
        m.branch.push_back(s.branch);
    }
    m.peak_force = r.peak_force;
    m.peak_x = r.peak_x;
    m.cutting_work = r.cutting_work;
    for (std::size_t k = 1; k < r.curve.size(); ++k)
        if (r.curve[k].branch == 0 && r.curve[k - 1].branch == 0)
            m.area += 0.5 * (r.curve[k].x - r.curve[k - 1].x) * (r.curve[k].force + r.curve[k - 1].force);
    m.broken = static_cast<double>(r.breaks.size());
    m.from_start = static_cast<double>(r.specimen.strengths.broken_from_start);
    return m;
}

// --- byte packing of member results for the MPI gather (exact: raw bytes of the doubles) ---
struct Writer {
    std::string buf;
    template <class T> void put(const T& v) { buf.append(reinterpret_cast<const char*>(&v), sizeof(T)); }
    template <class T> void put_vec(const std::vector<T>& v) {
        put<std::uint64_t>(v.size());
        buf.append(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(T));
    }
    void put_str(const std::string& s) {
        put<std::uint64_t>(s.size());
        buf.append(s);
    }
};
struct Reader {
    const std::string& buf;
    std::size_t pos = 0;
    void need(std::size_t n) {
        if (pos + n > buf.size()) throw std::runtime_error("ensemble: truncated member buffer from another rank");
    }
    template <class T> T get() {
        need(sizeof(T));
        T v;
        std::memcpy(&v, buf.data() + pos, sizeof(T));
        pos += sizeof(T);
        return v;
    }
    template <class T> std::vector<T> get_vec() {
        const auto n = get<std::uint64_t>();
        need(n * sizeof(T));
        std::vector<T> v(n);
        if (n) std::memcpy(v.data(), buf.data() + pos, n * sizeof(T));
        pos += n * sizeof(T);
        return v;
    }
    std::string get_str() {
        const auto n = get<std::uint64_t>();
        need(n);
        std::string s = buf.substr(pos, n);
        pos += n;
        return s;
    }
};

void put_member(Writer& w, const MemberTest& m) {
    w.put_vec(m.x);
    w.put_vec(m.force);
    w.put_vec(m.branch);
    for (double v : {m.peak_force, m.peak_x, m.cutting_work, m.area, m.broken, m.from_start}) w.put(v);
}
MemberTest get_member(Reader& r) {
    MemberTest m;
    m.x = r.get_vec<double>();
    m.force = r.get_vec<double>();
    m.branch = r.get_vec<int>();
    for (double* v : {&m.peak_force, &m.peak_x, &m.cutting_work, &m.area, &m.broken, &m.from_start}) *v = r.get<double>();
    return m;
}

Curve measured_grid(const MeasuredCurve& mc, double diameter, bool compression) {
    Curve c;
    c.x = mc.x;
    if (compression && mc.x_unit == "m") {
        require_positive("measured.specimen.diameter_m", diameter);
        for (double& x : c.x) x /= diameter;
    }
    c.branch = mc.branch.empty() ? std::vector<int>(c.x.size(), 0) : mc.branch;
    c.force.assign(c.x.size(), 0.0);
    return c;
}

TestEnsemble summarise(int t, const std::vector<MemberTest>& ms, const EnsembleOptions& o, const MeasuredSet* meas) {
    TestEnsemble te;
    te.test = kTests[t];
    te.enabled = true;
    if (t < 2) {
        const std::optional<MeasuredCurve>* mc = nullptr;
        if (meas) mc = t == 0 ? &meas->bending : &meas->compression;
        Curve grid;
        if (mc && mc->has_value()) {
            grid = measured_grid(**mc, meas->specimen.diameter_m, t == 1);
            te.grid_source = "measured";
        } else {
            grid.x = ms[0].x;
            grid.branch = ms[0].branch;
            grid.force.assign(grid.x.size(), 0.0);
            te.grid_source = "member0";
        }
        std::vector<std::vector<double>> curves;
        curves.reserve(ms.size());
        for (const MemberTest& m : ms) curves.push_back(resample(Curve{m.x, m.force, m.branch}, grid));
        te.band = compute_band(grid.x, grid.branch, curves, band_options(o, te.test));
        te.band.test = te.test;
        te.has_band = true;
    }
    auto column = [&](double MemberTest::*field) {
        std::vector<double> v;
        for (const MemberTest& m : ms) v.push_back(m.*field);
        return v;
    };
    const char* xu = t == 0 ? "m" : t == 1 ? "1" : "s";
    const char* au = t == 0 ? "N m" : t == 1 ? "N" : "N s";
    te.scalars.push_back(scalar_stats("peak_force", "N", column(&MemberTest::peak_force), o.confidence));
    te.scalars.push_back(scalar_stats("x_at_peak", xu, column(&MemberTest::peak_x), o.confidence));
    te.scalars.push_back(scalar_stats("loading_area", au, column(&MemberTest::area), o.confidence));
    if (t == 2) te.scalars.push_back(scalar_stats("cutting_work", "J", column(&MemberTest::cutting_work), o.confidence));
    te.scalars.push_back(scalar_stats("broken_bonds", "1", column(&MemberTest::broken), o.confidence));
    te.scalars.push_back(scalar_stats("broken_from_start", "1", column(&MemberTest::from_start), o.confidence));
    return te;
}
}  // namespace

void validate(const EnsembleOptions& o) {
    if (o.members < 2) fail_field("ensemble.members", ">= 2", o.members);
    BandOptions b;
    b.quantiles = o.quantiles;
    b.confidence = o.confidence;
    b.bootstrap = o.bootstrap;
    validate(b);
    if (!(o.bending || o.compression || o.cutting))
        throw std::invalid_argument("ensemble.tests must enable at least one of bending, compression, cutting (got none)");
}

nlohmann::json to_json(const EnsembleOptions& o) {
    return {{"members", o.members},     {"base_seed", o.base_seed}, {"quantiles", o.quantiles},
            {"confidence", o.confidence}, {"bootstrap", o.bootstrap}, {"bootstrap_seed", o.bootstrap_seed},
            {"bending", o.bending},     {"compression", o.compression}, {"cutting", o.cutting}};
}

EnsembleOptions ensemble_options_from_json(const nlohmann::json& j) {
    EnsembleOptions o;
    o.members = j.at("members").get<int>();
    o.base_seed = j.at("base_seed").get<std::uint64_t>();
    o.quantiles = j.at("quantiles").get<std::vector<double>>();
    o.confidence = j.at("confidence").get<double>();
    o.bootstrap = j.at("bootstrap").get<int>();
    o.bootstrap_seed = j.at("bootstrap_seed").get<std::uint64_t>();
    o.bending = j.at("bending").get<bool>();
    o.compression = j.at("compression").get<bool>();
    o.cutting = j.at("cutting").get<bool>();
    return o;
}

int test_index(const std::string& test) {
    for (int t = 0; t < 3; ++t)
        if (test == kTests[t]) return t;
    throw std::invalid_argument("test must be one of bending, compression, cutting (got \"" + test + "\")");
}

const ScalarStats* TestEnsemble::scalar(const std::string& name) const {
    for (const ScalarStats& s : scalars)
        if (s.name == name) return &s;
    return nullptr;
}

const TestEnsemble& EnsembleResult::test(const std::string& name) const {
    const int t = test_index(name);
    return t == 0 ? bending : t == 1 ? compression : cutting;
}

std::vector<const TestEnsemble*> EnsembleResult::enabled() const {
    std::vector<const TestEnsemble*> out;
    for (const TestEnsemble* t : {&bending, &compression, &cutting})
        if (t->enabled) out.push_back(t);
    return out;
}

std::vector<std::uint64_t> member_seeds(const EnsembleOptions& o) {
    std::vector<std::uint64_t> s;
    for (int k = 0; k < o.members; ++k) s.push_back(derive_seed(o.base_seed, static_cast<std::uint64_t>(k)));
    return s;
}

BandOptions band_options(const EnsembleOptions& o, const std::string& test) {
    BandOptions b;
    b.quantiles = o.quantiles;
    b.confidence = o.confidence;
    b.bootstrap = o.bootstrap;
    b.bootstrap_seed = derive_seed(o.bootstrap_seed, static_cast<std::uint64_t>(test_index(test)), kBootstrapTag);
    return b;
}

EnsembleResult run_ensemble(const LabSetup& lab, const MaterialSpec& material, const EnsembleOptions& o,
                            const MeasuredSet* measured) {
    validate(o);
    EnsembleResult res;
    res.options = o;
    res.seeds = member_seeds(o);
    const int rank = mpi_rank(), size = mpi_size();
    res.mpi_ranks = size;
    const bool on[3] = {o.bending, o.compression, o.cutting};

    // this rank's members: k % size == rank
    std::vector<std::uint64_t> mine;
    std::vector<std::uint64_t> mine_index;
    for (int k = rank; k < o.members; k += size) {
        mine.push_back(res.seeds[k]);
        mine_index.push_back(static_cast<std::uint64_t>(k));
    }
    Writer w;
    {
        // any error is passed to every rank (throwing here alone would leave the others in the gather)
        ModelRuns runs;
        try {
            if (!mine.empty()) runs = run_model(lab, material, mine, on[0], on[1], on[2]);
        } catch (const std::exception& e) {
            runs.failure = std::string("rank ") + std::to_string(rank) + ": " + e.what();
            mine.clear();
        } catch (const Cancelled&) {  // passed to every rank too, so that none waits in the gather
            runs.failure = kCancelledTag;
            mine.clear();
        }
        w.put_str(runs.failure);
        w.put<std::uint64_t>(mine.size());
        for (std::size_t i = 0; i < mine.size(); ++i) {
            w.put(mine_index[i]);
            if (on[0]) put_member(w, extract(runs.bending[i]));
            if (on[1]) put_member(w, extract(runs.compression[i]));
            if (on[2]) put_member(w, extract(runs.cutting[i]));
        }
    }
    const std::vector<std::string> parts = mpi_allgather_bytes(w.buf);

    std::vector<MemberTest> members[3];
    for (auto& m : members) m.resize(static_cast<std::size_t>(o.members));
    std::vector<char> seen(static_cast<std::size_t>(o.members), 0);
    std::string failure;
    bool cancelled = false;
    for (const std::string& p : parts) {
        Reader r{p};
        const std::string f = r.get_str();
        if (f == kCancelledTag) cancelled = true;
        else if (!f.empty()) failure += (failure.empty() ? "" : "; ") + f;
        const auto count = r.get<std::uint64_t>();
        for (std::uint64_t i = 0; i < count; ++i) {
            const auto k = r.get<std::uint64_t>();
            if (k >= seen.size() || seen[k]) throw std::runtime_error("ensemble: bad member index from another rank");
            seen[k] = 1;
            for (int t = 0; t < 3; ++t)
                if (on[t]) members[t][k] = get_member(r);
        }
    }
    if (cancelled) throw Cancelled{};
    if (!failure.empty()) throw std::runtime_error("ensemble: simulation failed: " + failure);
    for (std::size_t k = 0; k < seen.size(); ++k)
        if (!seen[k]) throw std::runtime_error("ensemble: member " + std::to_string(k) + " was not run");

    TestEnsemble* out[3] = {&res.bending, &res.compression, &res.cutting};
    for (int t = 0; t < 3; ++t) {
        out[t]->test = kTests[t];
        if (on[t]) *out[t] = summarise(t, members[t], o, measured);
    }
    return res;
}

}  // namespace stalk
