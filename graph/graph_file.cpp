#include "graph/graph_file.h"

#include "io/checksum.h"
#include "io/file.h"

#include <charconv>
#include <limits>
#include <stdexcept>
#include <string_view>
#include <vector>

namespace hn::graph {
namespace {

constexpr const char* kMagic = "hetnet-graph";
constexpr int kVersion = 1;

bool has_space(const std::string& s) {
    for (char c : s)
        if (c == ' ' || c == '\t' || c == '\n' || c == '\r') return true;
    return false;
}

void check_name(const std::string& path, const std::string& what, const std::string& name) {
    if (name.empty() || has_space(name) || name[0] == '#')
        throw std::invalid_argument("save_graph '" + path + "': " + what + " name '" + name +
                                    "' cannot be written (empty, starts with '#' or contains white space)");
}

constexpr std::string_view kChecksum = "checksum fnv1a64 ";
// save_graph's second line: a file that has it and lacks the checksum line was cut short
constexpr std::string_view kSavedMark = "# saved by save_graph: the last line is the checksum of the lines above it";

// When the text's last line is "checksum fnv1a64 HEX", checks it against the bytes
// before it and drops it; a text without one (written by hand) is returned whole.
std::string verified(const std::string& path, std::string text) {
    size_t end = text.size();
    while (end > 0 && (text[end - 1] == '\n' || text[end - 1] == '\r' || text[end - 1] == ' ')) --end;
    const size_t start = text.rfind('\n', end == 0 ? 0 : end - 1);
    const size_t line = start == std::string::npos ? 0 : start + 1;
    const std::string_view last(text.data() + line, end - line);
    if (last.substr(0, kChecksum.size()) != kChecksum) {
        if (text.find(kSavedMark) != std::string::npos)
            throw std::runtime_error(path + ": its checksum line is missing, though save_graph wrote it: the file was cut "
                                            "short (or edited); it is refused rather than read as a smaller graph");
        return text;  // written by hand
    }
    const std::string want(last.substr(kChecksum.size()));
    if (want != io::hex(io::fnv1a64(text.data(), line), 16))
        throw std::runtime_error(path + ": the checksum line does not match the content above it (fnv1a64 " +
                                 io::hex(io::fnv1a64(text.data(), line), 16) + ", the line says " +
                                 want.substr(0, 40) + "): the file was edited or damaged after it was saved");
    text.resize(line);
    return text;
}

// The lines of a file, split into white-space separated fields.
class Lines {
public:
    Lines(std::string path, std::string text) : path_(std::move(path)), text_(std::move(text)) {}

    // The next line that is not blank or a comment; false at the end of the file.
    bool next(std::vector<std::string_view>& fields) {
        while (pos_ < text_.size()) {
            size_t end = text_.find('\n', pos_);
            if (end == std::string::npos) end = text_.size();
            std::string_view line(text_.data() + pos_, end - pos_);
            pos_ = end + 1;
            ++line_no_;
            if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
            fields.clear();
            size_t i = 0;
            while (i < line.size()) {
                while (i < line.size() && (line[i] == ' ' || line[i] == '\t')) ++i;
                size_t j = i;
                while (j < line.size() && line[j] != ' ' && line[j] != '\t') ++j;
                if (j > i) fields.push_back(line.substr(i, j - i));
                i = j;
            }
            if (fields.empty() || fields[0][0] == '#') continue;
            return true;
        }
        return false;
    }

    [[noreturn]] void fail(const std::string& what) const {
        throw std::runtime_error(path_ + ":" + std::to_string(line_no_) + ": " + what);
    }

    // A whole non-negative number below `bound` (what names it in the error).
    int number(std::string_view field, const std::string& what, long long bound) const {
        long long v = 0;
        const char* end = field.data() + field.size();
        auto [p, ec] = std::from_chars(field.data(), end, v);
        if (ec != std::errc() || p != end)
            fail(what + " '" + std::string(field) + "' is not a whole number");
        if (v < 0 || v >= bound)
            fail(what + " " + std::string(field) + " is outside [0, " + std::to_string(bound) + ")");
        return static_cast<int>(v);
    }

private:
    std::string path_, text_;
    size_t pos_ = 0;
    int line_no_ = 0;
};

}  // namespace

void save_graph(const std::string& path, const HeteroGraph& g) {
    require_graph(g, "save_graph");
    const Schema& s = g.schema();
    std::string out = std::string(kMagic) + " " + std::to_string(kVersion) + "\n" + std::string(kSavedMark) + "\n";
    for (int t = 0; t < s.num_node_types(); ++t) {
        check_name(path, "node type", s.node_type_name(t));
        out += "node " + s.node_type_name(t) + " " + std::to_string(g.num_nodes(t)) + "\n";
    }
    for (int r = 0; r < s.num_edge_types(); ++r) {
        const EdgeType& et = s.edge_type(r);
        check_name(path, "relation", et.name);
        const EdgeList el = given_edges(g, r);  // in the order the edges were given
        out += "edge " + s.node_type_name(et.src) + " " + et.name + " " + s.node_type_name(et.dst) + " " +
               std::to_string(el.src.size()) + "\n";
        for (size_t e = 0; e < el.src.size(); ++e) {
            out += std::to_string(el.src[e]);
            out += ' ';
            out += std::to_string(el.dst[e]);
            out += '\n';
        }
    }
    out += std::string(kChecksum) + io::hex(io::fnv1a64(out.data(), out.size()), 16) + "\n";
    io::write_file_atomic(path, out);
}

HeteroGraph load_graph(const std::string& path) {
    Lines in(path, verified(path, io::read_file(path)));
    std::vector<std::string_view> f;
    if (!in.next(f) || f.size() != 2 || f[0] != kMagic)
        in.fail(std::string("not a graph file: the first line must be '") + kMagic + " " + std::to_string(kVersion) + "'");
    if (f[1] != std::to_string(kVersion))
        in.fail("graph file version " + std::string(f[1]) + ", this program reads version " + std::to_string(kVersion));
    auto schema = std::make_shared<Schema>();
    std::vector<int> counts;
    std::vector<EdgeList> edges;
    constexpr long long kMaxCount = std::numeric_limits<int>::max();
    bool more = in.next(f);
    while (more) {
        if (f[0] == "node") {
            if (f.size() != 3) in.fail("a node line is 'node NAME COUNT', got " + std::to_string(f.size()) + " fields");
            const std::string name(f[1]);
            if (schema->find_node_type(name) >= 0) in.fail("node type '" + name + "' is declared twice");
            if (!edges.empty()) in.fail("node type '" + name + "' is declared after the first edge type");
            const int count = in.number(f[2], "the node count of '" + name + "'", kMaxCount);
            schema->add_node_type(name);
            counts.push_back(count);
            more = in.next(f);
        } else if (f[0] == "edge") {
            if (f.size() != 5)
                in.fail("an edge line is 'edge SOURCE RELATION DESTINATION COUNT', got " + std::to_string(f.size()) +
                        " fields");
            const std::string src(f[1]), name(f[2]), dst(f[3]);
            const int ts = schema->find_node_type(src), td = schema->find_node_type(dst);
            if (ts < 0) in.fail("edge type (" + src + ", " + name + ", " + dst + "): no node type '" + src + "' above it");
            if (td < 0) in.fail("edge type (" + src + ", " + name + ", " + dst + "): no node type '" + dst + "' above it");
            int r = -1;
            try {
                r = schema->add_edge_type(src, name, dst);
            } catch (const std::invalid_argument& e) {
                in.fail(e.what());
            }
            const int E = in.number(f[4], "the edge count of (" + src + ", " + name + ", " + dst + ")", kMaxCount);
            EdgeList el;
            el.edge_type = r;
            el.src.reserve(static_cast<size_t>(E));
            el.dst.reserve(static_cast<size_t>(E));
            const int ns = counts[static_cast<size_t>(ts)], nd = counts[static_cast<size_t>(td)];
            for (int e = 0; e < E; ++e) {
                if (!in.next(f) || f[0] == "node" || f[0] == "edge")
                    in.fail("(" + src + ", " + name + ", " + dst + ") declares " + std::to_string(E) +
                            " edges, the file has " + std::to_string(e));
                if (f.size() != 2) in.fail("an edge is 'SOURCE DESTINATION', got " + std::to_string(f.size()) + " fields");
                el.src.push_back(in.number(f[0], "source " + src, ns));
                el.dst.push_back(in.number(f[1], "destination " + dst, nd));
            }
            edges.push_back(std::move(el));
            more = in.next(f);
            if (more && f[0] != "node" && f[0] != "edge")
                in.fail("(" + src + ", " + name + ", " + dst + ") declares " + std::to_string(E) +
                        " edges, the file has more");
        } else {
            in.fail("unknown line '" + std::string(f[0]) + "' (allowed: node, edge, and edge lines after an edge)");
        }
    }
    return HeteroGraph(schema, std::move(counts), std::move(edges));
}

}  // namespace hn::graph
