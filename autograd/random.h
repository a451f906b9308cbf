// autograd/random.h — the project's one random number generator.
//
// A small, fully specified generator (SplitMix64 seeding a xoshiro256**
// stream) with its own uniform and normal transforms, so that the same seed
// gives the same numbers on every compiler and standard library (the
// distributions of <random> are implementation-defined). Not thread-safe:
// give each thread or each environment its own Rng, seeded from a base seed.
#pragma once

#include <cmath>
#include <cstdint>
#include <string>

namespace hn {

class Rng {
public:
    explicit Rng(uint64_t seed = 0) { reseed(seed); }

    void reseed(uint64_t seed) {
        for (uint64_t& w : s_) w = splitmix(seed);
        has_spare_ = false;
    }

    uint64_t next_u64() {
        const uint64_t result = rotl(s_[1] * 5, 7) * 9;
        const uint64_t t = s_[1] << 17;
        s_[2] ^= s_[0];
        s_[3] ^= s_[1];
        s_[1] ^= s_[2];
        s_[0] ^= s_[3];
        s_[2] ^= t;
        s_[3] = rotl(s_[3], 45);
        return result;
    }

    // Uniform in [0, 1), 53 random bits.
    double uniform() { return static_cast<double>(next_u64() >> 11) * 0x1.0p-53; }
    double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }

    // Uniform integer in [0, n) (n > 0), by rejection so it has no modulo bias.
    uint64_t below(uint64_t n) {
        const uint64_t limit = UINT64_MAX - UINT64_MAX % n;
        uint64_t x;
        do x = next_u64();
        while (x >= limit);
        return x % n;
    }

    // Standard normal (Box-Muller, both values used).
    double normal() {
        if (has_spare_) {
            has_spare_ = false;
            return spare_;
        }
        double u1;
        do u1 = uniform();
        while (u1 <= 0.0);
        const double u2 = uniform();
        const double r = std::sqrt(-2.0 * std::log(u1));
        spare_ = r * std::sin(6.283185307179586 * u2);
        has_spare_ = true;
        return r * std::cos(6.283185307179586 * u2);
    }

    // The whole state, for checkpoints (resume continues the same stream);
    // as text with state_text / set_state_text below.
    struct State {
        uint64_t s[4];
        double spare;
        bool has_spare;
    };
    State state() const { return {{s_[0], s_[1], s_[2], s_[3]}, spare_, has_spare_}; }
    void set_state(const State& st) {
        for (int i = 0; i < 4; ++i) s_[i] = st.s[i];
        spare_ = st.spare;
        has_spare_ = st.has_spare;
    }

private:
    static uint64_t rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
    static uint64_t splitmix(uint64_t& x) {
        uint64_t z = (x += 0x9e3779b97f4a7c15ULL);
        z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
        z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
        return z ^ (z >> 31);
    }
    uint64_t s_[4];
    double spare_ = 0.0;
    bool has_spare_ = false;
};

// Counter-based draws: the same (key, index) gives the same number in any order, on any
// thread and in any process, with no state to carry (noise that a later pass must see again,
// such as a PPO pass replaying a rollout's binary messages). mix64 is SplitMix64's finaliser.
inline uint64_t mix64(uint64_t x) {
    x += 0x9e3779b97f4a7c15ULL;
    x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
    x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
    return x ^ (x >> 31);
}
// Uniform in (0, 1), never 0 or 1: 53 bits of mix64(key ^ mix64(index)), offset by half a step.
inline double hashed_uniform(uint64_t key, uint64_t index) {
    return (static_cast<double>(mix64(key ^ mix64(index)) >> 11) + 0.5) * 0x1.0p-53;
}
// A standard logistic draw, log(u / (1 - u)): the difference of two standard Gumbel draws,
// which is all a two-class Gumbel-Softmax sample needs (gumbel_bits in ops.h).
inline double hashed_logistic(uint64_t key, uint64_t index) {
    const double u = hashed_uniform(key, index);
    return std::log(u) - std::log1p(-u);
}

// The state as one line of text, "s0:s1:s2:s3:spare_flag:spare" (hex words, a
// hexfloat), exact both ways; set_state_text refuses anything else (all-zero
// words, a non-finite spare, extra fields) with std::invalid_argument.
std::string state_text(const Rng& r);
void set_state_text(Rng& r, const std::string& text);

}  // namespace hn
