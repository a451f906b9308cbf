#include "autograd/random.h"

#include <cmath>
#include <cstdlib>
#include <sstream>
#include <stdexcept>
#include <vector>

namespace hn {

std::string state_text(const Rng& r) {
    const Rng::State s = r.state();
    std::ostringstream os;
    os << std::hex << s.s[0] << ":" << s.s[1] << ":" << s.s[2] << ":" << s.s[3] << ":" << (s.has_spare ? 1 : 0) << ":"
       << std::hexfloat << s.spare;
    return os.str();
}

// The inverse of state_text: four 64-bit words in hex (not all zero: the generator would be
// stuck), the spare flag 0 or 1, and the spare normal as a finite hexfloat.
void set_state_text(Rng& r, const std::string& text) {
    auto bad = [&]() -> void {
        throw std::invalid_argument("malformed random-generator state '" + text.substr(0, 120) + "'");
    };
    std::vector<std::string> f;
    for (size_t at = 0;;) {
        const size_t next = text.find(':', at);
        f.push_back(text.substr(at, next == std::string::npos ? std::string::npos : next - at));
        if (next == std::string::npos) break;
        at = next + 1;
    }
    if (f.size() != 6) bad();
    Rng::State s{};
    for (int k = 0; k < 4; ++k) {
        const std::string& w = f[size_t(k)];
        if (w.empty() || w.size() > 16 || w.find_first_not_of("0123456789abcdef") != std::string::npos) bad();
        s.s[k] = std::strtoull(w.c_str(), nullptr, 16);
    }
    if ((s.s[0] | s.s[1] | s.s[2] | s.s[3]) == 0) bad();
    if (f[4] != "0" && f[4] != "1") bad();
    char* end = nullptr;
    s.spare = std::strtod(f[5].c_str(), &end);
    if (f[5].empty() || *end != '\0' || !std::isfinite(s.spare)) bad();
    s.has_spare = f[4] == "1";
    r.set_state(s);
}

}  // namespace hn
