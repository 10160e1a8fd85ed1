#include "core/vtk_writer.h"

#include "core/atomic_file.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <ostream>
#include <stdexcept>

namespace stalk {
namespace {

constexpr int kPerLine = 6;  // values per text line inside a DataArray

void put_double(std::ostream& out, double v) {
    char buf[40];
    std::snprintf(buf, sizeof buf, "%.9g", v);
    out << buf;
}

[[noreturn]] void refuse(const std::filesystem::path& file, const std::string& what, std::size_t index,
                         const std::string& field) {
    throw std::runtime_error("VTK writer: refusing to write '" + file.string() + "': non-finite " + field +
                             " of " + what + " " + std::to_string(index));
}

template <class Vecs>
void check_vec(const std::filesystem::path& file, const Vecs& a, const char* field) {
    for (std::size_t k = 0; k < a.size(); ++k)
        if (!a[k].allFinite()) refuse(file, "particle", k, field);
}

void check_scalar(const std::filesystem::path& file, const std::vector<double>& a, const char* field) {
    for (std::size_t k = 0; k < a.size(); ++k)
        if (!std::isfinite(a[k])) refuse(file, "particle", k, field);
}

void check_sizes(const std::filesystem::path& file, const ParticleState& s) {
    const std::size_t n = s.size();
    if (s.v.size() != n || s.w.size() != n || s.radius.size() != n || s.group.size() != n)
        throw std::runtime_error("VTK writer: '" + file.string() + "': inconsistent ParticleState array sizes");
}

template <class Fn>
void data_array(std::ostream& out, const char* type, const char* name, int components, std::size_t count,
                Fn&& emit_value) {
    out << "        <DataArray type=\"" << type << "\" Name=\"" << name << "\"";
    if (components > 1) out << " NumberOfComponents=\"" << components << "\"";
    out << " format=\"ascii\">\n";
    for (std::size_t k = 0; k < count; ++k) {
        out << ((k % kPerLine == 0) ? "          " : " ");
        emit_value(out, k);
        if (k % kPerLine == kPerLine - 1 || k + 1 == count) out << '\n';
    }
    out << "        </DataArray>\n";
}

template <class Vecs>
void vec_array(std::ostream& out, const char* name, const Vecs& a) {
    data_array(out, "Float64", name, 3, a.size() * 3,
               [&](std::ostream& o, std::size_t k) { put_double(o, a[k / 3][static_cast<Eigen::Index>(k % 3)]); });
}

void header(std::ostream& out) {
    out << "<?xml version=\"1.0\"?>\n"
           "<VTKFile type=\"PolyData\" version=\"0.1\" byte_order=\"LittleEndian\">\n"
           "  <PolyData>\n";
}

void footer(std::ostream& out) {
    out << "    </Piece>\n"
           "  </PolyData>\n"
           "</VTKFile>\n";
}

void points(std::ostream& out, const ParticleState& s) {
    out << "      <Points>\n";
    vec_array(out, "Points", s.x);
    out << "      </Points>\n";
}

std::string xml_escape(const std::string& in) {
    std::string out;
    for (char c : in) {
        switch (c) {
            case '&': out += "&amp;"; break;
            case '<': out += "&lt;"; break;
            case '>': out += "&gt;"; break;
            case '"': out += "&quot;"; break;
            default: out += c;
        }
    }
    return out;
}

}  // namespace

void write_particles_vtp(const std::filesystem::path& file, const ParticleState& s,
                         const std::vector<double>& damage) {
    const std::size_t n = s.size();
    check_sizes(file, s);
    if (!damage.empty() && damage.size() != n)
        throw std::runtime_error("write_particles_vtp: '" + file.string() + "': damage has " +
                                 std::to_string(damage.size()) + " entries, expected " + std::to_string(n));
    check_vec(file, s.x, "position");
    check_vec(file, s.v, "velocity");
    check_vec(file, s.w, "angular velocity");
    check_scalar(file, s.radius, "radius");
    check_scalar(file, damage, "damage");

    write_file_atomically(file, [&](std::ostream& out) {
        header(out);
        out << "    <Piece NumberOfPoints=\"" << n << "\" NumberOfVerts=\"" << n
            << "\" NumberOfLines=\"0\" NumberOfStrips=\"0\" NumberOfPolys=\"0\">\n";
        out << "      <PointData Scalars=\"radius\" Vectors=\"velocity\">\n";
        data_array(out, "Float64", "radius", 1, n, [&](std::ostream& o, std::size_t k) { put_double(o, s.radius[k]); });
        vec_array(out, "velocity", s.v);
        vec_array(out, "angular_velocity", s.w);
        data_array(out, "Float64", "damage", 1, n,
                   [&](std::ostream& o, std::size_t k) { put_double(o, damage.empty() ? 0.0 : damage[k]); });
        data_array(out, "Int32", "group", 1, n, [&](std::ostream& o, std::size_t k) { o << s.group[k]; });
        out << "      </PointData>\n";
        points(out, s);
        out << "      <Verts>\n";
        data_array(out, "Int64", "connectivity", 1, n, [](std::ostream& o, std::size_t k) { o << k; });
        data_array(out, "Int64", "offsets", 1, n, [](std::ostream& o, std::size_t k) { o << k + 1; });
        out << "      </Verts>\n";
        footer(out);
    });
}

void write_bonds_vtp(const std::filesystem::path& file, const ParticleState& s,
                     const std::vector<VtkBondLine>& bonds) {
    const std::size_t n = s.size();
    const std::size_t nb = bonds.size();
    check_vec(file, s.x, "position");
    for (std::size_t b = 0; b < nb; ++b) {
        if (bonds[b].i >= n || bonds[b].j >= n)
            throw std::runtime_error("write_bonds_vtp: '" + file.string() + "': bond " + std::to_string(b) +
                                     " references particle " + std::to_string(std::max(bonds[b].i, bonds[b].j)) +
                                     " but there are only " + std::to_string(n));
        if (!std::isfinite(bonds[b].stress_ratio)) refuse(file, "bond", b, "stress_ratio");
    }

    write_file_atomically(file, [&](std::ostream& out) {
        header(out);
        out << "    <Piece NumberOfPoints=\"" << n << "\" NumberOfVerts=\"0\" NumberOfLines=\"" << nb
            << "\" NumberOfStrips=\"0\" NumberOfPolys=\"0\">\n";
        out << "      <CellData Scalars=\"stress_ratio\">\n";
        data_array(out, "Float64", "stress_ratio", 1, nb,
                   [&](std::ostream& o, std::size_t k) { put_double(o, bonds[k].stress_ratio); });
        data_array(out, "Int32", "state", 1, nb, [&](std::ostream& o, std::size_t k) { o << bonds[k].state; });
        data_array(out, "Int32", "mode", 1, nb, [&](std::ostream& o, std::size_t k) { o << bonds[k].mode; });
        out << "      </CellData>\n";
        points(out, s);
        out << "      <Lines>\n";
        data_array(out, "Int64", "connectivity", 1, 2 * nb,
                   [&](std::ostream& o, std::size_t k) { o << (k % 2 == 0 ? bonds[k / 2].i : bonds[k / 2].j); });
        data_array(out, "Int64", "offsets", 1, nb, [](std::ostream& o, std::size_t k) { o << 2 * (k + 1); });
        out << "      </Lines>\n";
        footer(out);
    });
}

PvdSeries::PvdSeries(std::filesystem::path pvd_file) : pvd_file_(std::move(pvd_file)) {}

void PvdSeries::add(double time, const std::filesystem::path& vtp_file_relative_to_pvd_dir, int part) {
    if (!std::isfinite(time))
        throw std::runtime_error("PvdSeries: '" + pvd_file_.string() + "': non-finite time for '" +
                                 vtp_file_relative_to_pvd_dir.string() + "'");
    entries_.push_back(Entry{time, vtp_file_relative_to_pvd_dir.generic_string(), part});
    write();
}

void PvdSeries::write() const {
    write_file_atomically(pvd_file_, [&](std::ostream& out) {
        out << "<?xml version=\"1.0\"?>\n"
               "<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n"
               "  <Collection>\n";
        for (const auto& e : entries_) {
            out << "    <DataSet timestep=\"";
            put_double(out, e.time);
            out << "\" group=\"\" part=\"" << e.part << "\" file=\"" << xml_escape(e.file) << "\"/>\n";
        }
        out << "  </Collection>\n"
               "</VTKFile>\n";
    });
}

}  // namespace stalk
