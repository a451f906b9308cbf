#include "bench/harness.h"

#include <Eigen/Core>
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <stdexcept>

namespace hn::bench {

Timing time_runs(const std::function<void()>& run, const TimingOptions& opt) {
    using clock = std::chrono::steady_clock;
    auto seconds = [](clock::duration d) { return std::chrono::duration<double>(d).count(); };
    Timing t;
    auto t0 = clock::now();
    run();
    t.cold_s = seconds(clock::now() - t0);
    std::vector<double> warm;
    double total = 0;
    while ((static_cast<int>(warm.size()) < opt.min_runs || total < opt.min_seconds) &&
           static_cast<int>(warm.size()) < opt.max_runs) {
        auto s = clock::now();
        run();
        double d = seconds(clock::now() - s);
        warm.push_back(d);
        total += d;
    }
    std::sort(warm.begin(), warm.end());
    t.runs = static_cast<int>(warm.size());
    t.min_s = warm.front();
    const size_t n = warm.size();
    t.median_s = n % 2 ? warm[n / 2] : 0.5 * (warm[n / 2 - 1] + warm[n / 2]);
    return t;
}

void Report::print_table(const std::string& suite) const {
    std::vector<const Row*> rows;
    for (const Row& r : rows_)
        if (r.suite == suite) rows.push_back(&r);
    if (rows.empty()) return;
    // columns: name, then the union of parameter and value keys in first-seen order
    std::vector<std::string> pkeys, vkeys;
    auto note = [](std::vector<std::string>& keys, const std::string& k) {
        if (std::find(keys.begin(), keys.end(), k) == keys.end()) keys.push_back(k);
    };
    for (const Row* r : rows) {
        for (auto& [k, v] : r->params) note(pkeys, k);
        for (auto& [k, v] : r->values) note(vkeys, k);
    }
    std::vector<std::string> header = {"case"};
    header.insert(header.end(), pkeys.begin(), pkeys.end());
    header.insert(header.end(), vkeys.begin(), vkeys.end());
    std::vector<std::vector<std::string>> cells;
    for (const Row* r : rows) {
        std::vector<std::string> line = {r->name};
        for (auto& k : pkeys) {
            std::string s = "";
            for (auto& [kk, v] : r->params)
                if (kk == k) s = v;
            line.push_back(s);
        }
        for (auto& k : vkeys) {
            std::string s = "";
            for (auto& [kk, v] : r->values)
                if (kk == k) {
                    char buf[32];
                    std::snprintf(buf, sizeof buf, "%.4g", v);
                    s = buf;
                }
            line.push_back(s);
        }
        cells.push_back(line);
    }
    std::vector<size_t> width(header.size());
    for (size_t c = 0; c < header.size(); ++c) {
        width[c] = header[c].size();
        for (auto& line : cells) width[c] = std::max(width[c], line[c].size());
    }
    std::printf("\n== %s ==\n", suite.c_str());
    auto print_line = [&](const std::vector<std::string>& line) {
        for (size_t c = 0; c < line.size(); ++c)
            std::printf(c == 0 ? "%-*s" : "  %*s", static_cast<int>(width[c]), line[c].c_str());
        std::printf("\n");
    };
    print_line(header);
    for (auto& line : cells) print_line(line);
    std::fflush(stdout);
}

namespace {
std::string json_str(const std::string& s) {
    std::string out = "\"";
    for (char ch : s) {
        if (ch == '"' || ch == '\\') out += '\\';
        if (static_cast<unsigned char>(ch) < 0x20) {
            char buf[8];
            std::snprintf(buf, sizeof buf, "\\u%04x", ch);
            out += buf;
            continue;
        }
        out += ch;
    }
    return out + "\"";
}
}  // namespace

void Report::write_json(const std::string& path, const std::map<std::string, std::string>& config) const {
    const std::string tmp = path + ".tmp";
    {
        std::ofstream f(tmp);
        if (!f) throw std::runtime_error("cannot write '" + tmp + "'");
        f << "{\n  \"config\": {";
        bool first = true;
        for (auto& [k, v] : config) {
            f << (first ? "" : ",") << "\n    " << json_str(k) << ": " << json_str(v);
            first = false;
        }
        f << "\n  },\n  \"results\": [";
        for (size_t i = 0; i < rows_.size(); ++i) {
            const Row& r = rows_[i];
            f << (i ? "," : "") << "\n    {\"suite\": " << json_str(r.suite) << ", \"case\": " << json_str(r.name);
            for (auto& [k, v] : r.params) f << ", " << json_str(k) << ": " << json_str(v);
            for (auto& [k, v] : r.values) {
                char buf[40];
                std::snprintf(buf, sizeof buf, "%.9g", v);
                f << ", " << json_str(k) << ": " << buf;
            }
            f << "}";
        }
        f << "\n  ]\n}\n";
        if (!f) throw std::runtime_error("failed writing '" + tmp + "'");
    }
    std::filesystem::rename(tmp, path);
}

void set_threads(int n) {
    omp_set_num_threads(n);
    Eigen::setNbThreads(n);
}

}  // namespace hn::bench
