#include "io/safetensors.h"

#include "io/checksum.h"
#include "io/file.h"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <cstring>
#include <set>
#include <stdexcept>
#include <tuple>
#include <utility>

namespace hn::io {
namespace {

[[noreturn]] void bad(const std::string& path, const std::string& what) {
    throw std::runtime_error("checkpoint '" + path + "': " + what);
}

// A tensor a model is to take: a valid checksum says the bytes are as written, not that they are numbers.
void check_finite(const NamedTensor& t, const std::string& path) {
    if (!t.value.allFinite())
        bad(path, "tensor '" + t.name + "' holds a value that is not finite (NaN or infinite): it cannot be used");
}

}  // namespace

void save_safetensors(const std::string& path, const std::vector<NamedTensor>& tensors,
                      const std::map<std::string, std::string>& metadata) {
    nlohmann::ordered_json header = nlohmann::ordered_json::object();
    size_t offset = 0;
    for (const NamedTensor& t : tensors) {
        const size_t bytes = static_cast<size_t>(t.value.size()) * sizeof(float);
        header[t.name] = {{"dtype", "F32"},
                          {"shape", {t.value.rows(), t.value.cols()}},
                          {"data_offsets", {offset, offset + bytes}}};
        offset += bytes;
    }
    auto bytes_of = [](const NamedTensor& t) {  // row-major Mat: data() is already C order; x86 is little-endian
        return std::pair{reinterpret_cast<const char*>(t.value.data()), static_cast<size_t>(t.value.size()) * sizeof(float)};
    };
    uint32_t crc = 0;
    for (const NamedTensor& t : tensors) {
        const auto [p, n] = bytes_of(t);
        crc = crc32(p, n, crc);
    }
    std::map<std::string, std::string> meta = metadata;
    meta[kDataChecksumKey] = hex(crc, 8);
    header["__metadata__"] = meta;
    std::string json = header.dump();
    while ((8 + json.size()) % 8 != 0) json += ' ';  // align the data to 8 bytes, as the reference writer does
    std::string out(8, '\0');
    uint64_t n = json.size();
    for (int i = 0; i < 8; ++i) out[static_cast<size_t>(i)] = static_cast<char>((n >> (8 * i)) & 0xff);
    out += json;
    out.reserve(out.size() + offset);
    for (const NamedTensor& t : tensors) {
        const auto [p, n] = bytes_of(t);
        out.append(p, n);
    }
    write_file_atomic(path, out);
}

const NamedTensor* SafetensorsFile::find(const std::string& name) const {
    for (const NamedTensor& t : tensors)
        if (t.name == name) return &t;
    return nullptr;
}

SafetensorsFile load_safetensors(const std::string& path) {
    const std::string raw = read_file(path);
    if (raw.size() < 8) bad(path, "too short to be a safetensors file (" + std::to_string(raw.size()) + " bytes)");
    uint64_t n = 0;
    for (int i = 0; i < 8; ++i) n |= static_cast<uint64_t>(static_cast<unsigned char>(raw[static_cast<size_t>(i)])) << (8 * i);
    if (n > raw.size() - 8) bad(path, "header length " + std::to_string(n) + " runs past the end of the file (truncated?)");
    nlohmann::ordered_json header;
    std::vector<std::set<std::string>> keys;  // the keys seen in each open object: a repeated one is refused
    std::string repeated;
    auto no_repeats = [&](int, nlohmann::ordered_json::parse_event_t ev, nlohmann::ordered_json& parsed) {
        using E = nlohmann::ordered_json::parse_event_t;
        if (ev == E::object_start) keys.emplace_back();
        else if (ev == E::object_end && !keys.empty()) keys.pop_back();
        else if (ev == E::key && !keys.empty() && !keys.back().insert(parsed.get<std::string>()).second && repeated.empty())
            repeated = parsed.get<std::string>();
        return true;
    };
    try {
        header = nlohmann::ordered_json::parse(raw.begin() + 8, raw.begin() + 8 + static_cast<std::ptrdiff_t>(n), no_repeats);
    } catch (const nlohmann::json::parse_error& e) {
        bad(path, "header is not valid JSON (the parser stopped at byte " + std::to_string(std::min<uint64_t>(e.byte, n)) +
                      " of its " + std::to_string(n) + ")");
    } catch (const std::exception&) {
        bad(path, "header is not valid JSON");
    }
    if (!repeated.empty()) bad(path, "header names '" + repeated + "' twice");
    if (!header.is_object()) bad(path, "header is not a JSON object");
    const size_t data_start = 8 + static_cast<size_t>(n);
    const size_t data_size = raw.size() - data_start;
    SafetensorsFile file;
    size_t expected_begin = 0;
    for (auto it = header.begin(); it != header.end(); ++it) {
        const std::string& name = it.key();
        const auto& v = it.value();
        if (name == "__metadata__") {
            if (!v.is_object()) bad(path, "__metadata__ is not an object");
            for (auto m = v.begin(); m != v.end(); ++m) {
                if (!m.value().is_string()) bad(path, "metadata '" + m.key() + "' is not a string");
                file.metadata[m.key()] = m.value().get<std::string>();
            }
            continue;
        }
        try {
            if (v.at("dtype").get<std::string>() != "F32")
                bad(path, "tensor '" + name + "' has dtype " + v.at("dtype").get<std::string>() + "; only F32 is supported");
            const auto& shape = v.at("shape");
            const auto& off = v.at("data_offsets");
            if (!shape.is_array() || shape.size() > 2 || !off.is_array() || off.size() != 2)
                bad(path, "tensor '" + name + "' needs a shape of at most 2 sizes and 2 data offsets");
            for (const auto& x : shape)
                if (!x.is_number_integer()) bad(path, "tensor '" + name + "' has a shape entry that is not a whole number");
            for (const auto& x : off)
                if (!x.is_number_unsigned()) bad(path, "tensor '" + name + "' has a data offset that is not a whole number");
            int64_t rows = 1, cols = 1;
            if (shape.size() == 2) {
                rows = shape[0].get<int64_t>();
                cols = shape[1].get<int64_t>();
            } else if (shape.size() == 1) {
                cols = shape[0].get<int64_t>();
            }
            const uint64_t begin = off[0].get<uint64_t>(), end = off[1].get<uint64_t>();
            if (rows < 0 || cols < 0 || (cols > 0 && rows > (int64_t(1) << 40) / cols))
                bad(path, "tensor '" + name + "' has an impossible shape");
            if (begin != expected_begin || end < begin || end > data_size)
                bad(path, "tensor '" + name + "' data offsets [" + std::to_string(begin) + ", " + std::to_string(end) +
                              ") do not follow the previous tensor or lie outside the " + std::to_string(data_size) +
                              " data bytes (truncated?)");
            if (end - begin != static_cast<uint64_t>(rows * cols) * sizeof(float))
                bad(path, "tensor '" + name + "' holds " + std::to_string(end - begin) + " bytes, its shape needs " +
                              std::to_string(rows * cols * 4));
            NamedTensor t{name, Matf(rows, cols)};
            if (end > begin) std::memcpy(t.value.data(), raw.data() + data_start + begin, end - begin);
            expected_begin = end;
            file.tensors.push_back(std::move(t));
        } catch (const nlohmann::json::exception& e) {
            bad(path, "tensor '" + name + "' has a malformed entry (" + e.what() + ")");
        }
    }
    if (expected_begin != data_size)
        bad(path, std::to_string(data_size - expected_begin) + " bytes after the last tensor belong to none");
    auto sum = file.metadata.find(kDataChecksumKey);
    if (sum != file.metadata.end()) {
        const std::string got = hex(crc32(raw.data() + data_start, data_size), 8);
        if (got != sum->second)
            bad(path, "its tensor data does not match the checksum in its metadata (crc32 " + got + ", recorded " +
                          sum->second + "): the file is damaged");
        file.checksum_verified = true;
        file.metadata.erase(sum);  // a property of the file, not of what it holds
    }
    return file;
}

void save_params(const std::string& path, const ParamStore<float>& params,
                 const std::map<std::string, std::string>& metadata) {
    std::vector<NamedTensor> ts;
    for (const Parameter<float>& p : params) ts.push_back({p.name, p.value});
    save_safetensors(path, ts, metadata);
}

std::map<std::string, std::string> load_params(const std::string& path, ParamStore<float>& params,
                                               const std::string& ignore_prefix) {
    return load_params(load_safetensors(path), path, params, ignore_prefix);
}

std::map<std::string, std::string> load_params(const SafetensorsFile& f, const std::string& path,
                                               ParamStore<float>& params, const std::string& ignore_prefix) {
    for (const Parameter<float>& p : params) {  // check everything before changing anything
        const NamedTensor* t = f.find(p.name);
        if (!t) bad(path, "has no tensor '" + p.name + "' that the model needs (does it belong to another model or env?)");
        if (t->value.rows() != p.value.rows() || t->value.cols() != p.value.cols())
            bad(path, "tensor '" + p.name + "' is " + shape_str(t->value) + " but the model's is " + shape_str(p.value));
        check_finite(*t, path);
    }
    if (f.tensors.size() != params.size())
        for (const NamedTensor& t : f.tensors) {
            if (!ignore_prefix.empty() && t.name.rfind(ignore_prefix, 0) == 0) continue;
            if (!params.find(t.name)) bad(path, "tensor '" + t.name + "' is not a parameter of this model");
        }
    for (Parameter<float>& p : params) p.value = f.find(p.name)->value;
    return f.metadata;
}

std::string MatchedParams::summary() const {
    auto names = [](const std::vector<std::string>& v) {
        std::string out;
        for (size_t i = 0; i < v.size() && i < 6; ++i) out += (i ? ", " : "") + v[i];
        if (v.size() > 6) out += ", ... (" + std::to_string(v.size()) + ")";
        return out;
    };
    std::string s = std::to_string(copied) + " of " + std::to_string(total) + " tensors (" +
                    std::to_string(values_copied) + " of " + std::to_string(values_total) + " values)";
    if (!missing.empty()) s += "; not in it: " + names(missing);
    if (!reshaped.empty()) s += "; another shape there: " + names(reshaped);
    if (!mapped.empty()) s += "; rows mapped from the other game's observations: " + names(mapped);
    return s;
}

MatchedParams load_matching_params(const SafetensorsFile& f, const std::string& path, ParamStore<float>& params,
                                   const std::map<std::string, std::vector<int>>& row_maps) {
    MatchedParams m;
    std::vector<std::pair<Parameter<float>*, const NamedTensor*>> copy;
    std::vector<std::tuple<Parameter<float>*, const NamedTensor*, const std::vector<int>*>> map_rows;
    for (Parameter<float>& p : params) {  // check everything before changing anything
        ++m.total;
        m.values_total += p.value.size();
        const NamedTensor* t = f.find(p.name);
        const auto rows = row_maps.find(p.name);
        if (!t) {
            m.missing.push_back(p.name);
        } else if (rows != row_maps.end() && t->value.cols() == p.value.cols() && t->value.rows() != p.value.rows()) {
            const std::vector<int>& map = rows->second;
            if (Eigen::Index(map.size()) != p.value.rows())
                bad(path, "the row map of '" + p.name + "' has " + std::to_string(map.size()) + " entries for " +
                              std::to_string(p.value.rows()) + " rows");
            for (int r : map)
                if (r < -1 || r >= t->value.rows())
                    bad(path, "the row map of '" + p.name + "' names row " + std::to_string(r) + " of a tensor of " +
                                  std::to_string(t->value.rows()));
            check_finite(*t, path);
            map_rows.emplace_back(&p, t, &map);
            ++m.copied;
            for (int r : map) m.values_copied += r >= 0 ? p.value.cols() : 0;
            m.mapped.push_back(p.name + " " + shape_str(t->value) + " -> " + shape_str(p.value));
        } else if (t->value.rows() != p.value.rows() || t->value.cols() != p.value.cols()) {
            m.reshaped.push_back(p.name + " " + shape_str(t->value) + " for " + shape_str(p.value));
        } else {
            check_finite(*t, path);
            copy.emplace_back(&p, t);
            ++m.copied;
            m.values_copied += p.value.size();
        }
    }
    if (copy.empty() && map_rows.empty())
        bad(path, "shares no parameter tensor (same name and shape) with this model: is it a checkpoint of another "
                  "kind of model?");
    for (auto& [p, t] : copy) p->value = t->value;
    for (auto& [p, t, map] : map_rows)
        for (size_t i = 0; i < map->size(); ++i)
            if ((*map)[i] >= 0) p->value.row(Eigen::Index(i)) = t->value.row((*map)[i]);
    return m;
}

}  // namespace hn::io
