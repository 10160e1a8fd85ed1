#include "core/csv_table.h"

#include "core/atomic_file.h"

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <stdexcept>

namespace stalk {

std::vector<std::string> split_commas(const std::string& line) {
    std::vector<std::string> out;
    std::string cell;
    std::istringstream ss(line);
    while (std::getline(ss, cell, ',')) out.push_back(cell);
    if (!line.empty() && line.back() == ',') out.emplace_back();
    return out;
}

namespace {

void strip_cr(std::string& s) {
    if (!s.empty() && s.back() == '\r') s.pop_back();
}

}  // namespace

void write_csv(const std::filesystem::path& file, const CsvTable& table,
               const std::vector<std::string>& comment_lines) {
    if (table.columns.empty())
        throw std::runtime_error("write_csv: '" + file.string() + "': table has no columns");
    for (const auto& c : table.columns) {
        if (c.find_first_of(",\"\n\r") != std::string::npos)
            throw std::runtime_error("write_csv: '" + file.string() + "': invalid column name '" + c + "'");
    }
    for (std::size_t r = 0; r < table.rows.size(); ++r) {
        if (table.rows[r].size() != table.columns.size())
            throw std::runtime_error("write_csv: '" + file.string() + "': row " + std::to_string(r) + " has " +
                                     std::to_string(table.rows[r].size()) + " values, expected " +
                                     std::to_string(table.columns.size()));
    }
    write_file_atomically(file, [&](std::ostream& out) {
        for (const auto& c : comment_lines) {
            // Multi-line comments: prefix every line.
            std::istringstream ss(c);
            std::string line;
            bool any = false;
            while (std::getline(ss, line)) {
                out << "# " << line << '\n';
                any = true;
            }
            if (!any) out << "#\n";
        }
        for (std::size_t k = 0; k < table.columns.size(); ++k) out << (k ? "," : "") << table.columns[k];
        out << '\n';
        char buf[64];
        for (const auto& row : table.rows) {
            for (std::size_t k = 0; k < row.size(); ++k) {
                std::snprintf(buf, sizeof buf, "%.10g", row[k]);
                if (k) out << ',';
                out << buf;
            }
            out << '\n';
        }
    });
}

CsvTable read_csv(const std::filesystem::path& file) {
    const std::string text = read_file(file);
    std::istringstream in(text);
    std::string line;
    CsvTable table;
    bool have_header = false;
    std::size_t line_no = 0;
    while (std::getline(in, line)) {
        ++line_no;
        strip_cr(line);
        if (line.empty() || line[0] == '#') continue;
        if (!have_header) {
            table.columns = split_commas(line);
            have_header = true;
            continue;
        }
        std::vector<double> row;
        for (const auto& cell : split_commas(line)) {
            errno = 0;
            char* end = nullptr;
            const double v = std::strtod(cell.c_str(), &end);
            if (end == cell.c_str() || *end != '\0')
                throw std::runtime_error("read_csv: '" + file.string() + "' line " + std::to_string(line_no) +
                                         ": not a number: '" + cell + "'");
            row.push_back(v);
        }
        if (row.size() != table.columns.size())
            throw std::runtime_error("read_csv: '" + file.string() + "' line " + std::to_string(line_no) + ": " +
                                     std::to_string(row.size()) + " values, expected " +
                                     std::to_string(table.columns.size()));
        table.rows.push_back(std::move(row));
    }
    if (!have_header) throw std::runtime_error("read_csv: '" + file.string() + "': no header line");
    return table;
}

}  // namespace stalk
