#include "graph/loader.h"

#include "autograd/random.h"
#include "graph/transform.h"

#include <omp.h>

#include <algorithm>
#include <stdexcept>

namespace hn::graph {

namespace {

void check_options(const char* who, const HeteroGraph& g, size_t n, const std::vector<std::vector<int>>& fanouts,
                   const LoaderOptions& opt) {
    g.require_built(who);
    if (n == 0) throw std::invalid_argument(std::string(who) + ": nothing to iterate over (no ids)");
    if (opt.batch_size < 1)
        throw std::invalid_argument(std::string(who) + ": batch_size = " + std::to_string(opt.batch_size) +
                                    " is not allowed (at least 1)");
    const size_t R = size_t(g.schema().num_edge_types());
    for (size_t h = 0; h < fanouts.size(); ++h)
        if (fanouts[h].size() != R)
            throw std::invalid_argument(std::string(who) + ": fanouts[" + std::to_string(h) + "] has " +
                                        std::to_string(fanouts[h].size()) + " entries, the schema has " +
                                        std::to_string(R) + " edge types");
}

void check_ids(const char* who, const std::vector<int>& ids, int n, const std::string& what) {
    for (size_t i = 0; i < ids.size(); ++i)
        if (ids[i] < 0 || ids[i] >= n)
            throw std::invalid_argument(std::string(who) + ": " + what + "[" + std::to_string(i) + "] = " +
                                        std::to_string(ids[i]) + " is outside [0, " + std::to_string(n) + ")");
}

int batches_of(size_t n, const LoaderOptions& opt) {
    const size_t b = size_t(opt.batch_size);
    return int(opt.drop_last ? n / b : (n + b - 1) / b);
}

// Epoch e's order of n items.
std::vector<int> epoch_order(size_t n, const LoaderOptions& opt, int epoch) {
    std::vector<int> order(n);
    for (size_t i = 0; i < n; ++i) order[i] = int(i);
    if (opt.shuffle) {
        Rng rng(mix64(opt.seed ^ mix64(uint64_t(int64_t(epoch)) + 0x5EEDULL)));
        for (size_t i = n; i > 1; --i) std::swap(order[i - 1], order[size_t(rng.below(i))]);
    }
    return order;
}

// The generator of batch `index` of epoch `epoch`.
Rng batch_rng(const LoaderOptions& opt, int epoch, int index) {
    return Rng(mix64(mix64(opt.seed ^ 0x10ADE5ULL) ^ mix64((uint64_t(uint32_t(epoch)) << 32) | uint32_t(index))));
}

// The items of batch `index` in `order`.
std::pair<size_t, size_t> batch_range(size_t n, const LoaderOptions& opt, int index) {
    const size_t lo = size_t(index) * size_t(opt.batch_size);
    return {lo, std::min(n, lo + size_t(opt.batch_size))};
}

}  // namespace

// ---------------------------------------------------------------- BatchQueue
namespace detail {

template <class Batch>
BatchQueue<Batch>::BatchQueue(const char* who, size_t n, const LoaderOptions& opt, Make make)
    : who_(who), n_(n), opt_(opt), make_(std::move(make)) {}

template <class Batch>
BatchQueue<Batch>::~BatchQueue() {
    if (ahead_.valid()) ahead_.wait();
}

template <class Batch>
int BatchQueue<Batch>::batches_per_epoch() const {
    return batches_of(n_, opt_);
}

template <class Batch>
void BatchQueue<Batch>::start_epoch(int epoch) {
    if (ahead_.valid()) ahead_.wait(), ahead_ = {};  // it reads order_
    epoch_ = epoch;
    index_ = 0;
    order_ = epoch_order(n_, opt_, epoch);
}

template <class Batch>
std::optional<Batch> BatchQueue<Batch>::next() {
    if (epoch_ < 0) throw std::logic_error(std::string(who_) + ": next() before start_epoch()");
    const int batches = batches_per_epoch();
    if (index_ >= batches) return std::nullopt;
    // the batch at index_ (from the thread when it was drawn ahead), then the one after it
    // started on the thread
    Batch b = ahead_.valid() ? ahead_.get() : make_(epoch_, index_, order_);
    ++index_;
    // The batch ahead is sampled serially on its thread: a thread of its own would otherwise
    // start an OpenMP team of every core for each batch, which competes with the training
    // thread it is meant to overlap (the sample is the same at any thread count).
    if (opt_.prefetch && index_ < batches)
        ahead_ = std::async(std::launch::async, [this, epoch = epoch_, index = index_] {
            omp_set_num_threads(1);
            return make_(epoch, index, order_);
        });
    return b;
}

template <class Batch>
Batch BatchQueue<Batch>::batch(int epoch, int index) const {
    if (index < 0 || index >= batches_per_epoch())
        throw std::invalid_argument(std::string(who_) + ": batch " + std::to_string(index) + " is outside [0, " +
                                    std::to_string(batches_per_epoch()) + ")");
    return make_(epoch, index, epoch_order(n_, opt_, epoch));
}

template class BatchQueue<NodeBatch>;
template class BatchQueue<EdgeBatch>;

}  // namespace detail

bool has_edge(const HeteroGraph& g, int r, int u, int v) {
    const Relation& rel = g.relation(r);
    for (int p = rel.out_ptr[size_t(u)]; p < rel.out_ptr[size_t(u) + 1]; ++p)
        if (rel.out_dst[size_t(p)] == v) return true;
    return false;
}

// ---------------------------------------------------------------- NodeLoader
NodeLoader::NodeLoader(const HeteroGraph& g, const std::string& type, std::vector<int> ids,
                       std::vector<std::vector<int>> fanouts, LoaderOptions opt)
    : g_(g), type_(type), ids_(std::move(ids)), fanouts_(std::move(fanouts)), opt_(opt),
      queue_("NodeLoader", ids_.size(), opt_, [this](int e, int i, const std::vector<int>& o) { return make(e, i, o); }) {
    check_options("NodeLoader", g_, ids_.size(), fanouts_, opt_);
    const int t = g_.schema().find_node_type(type_);
    if (t < 0) throw std::invalid_argument("NodeLoader: no node type '" + type_ + "' in the schema");
    check_ids("NodeLoader", ids_, g_.num_nodes(t), "ids");
    std::vector<int> sorted = ids_;
    std::sort(sorted.begin(), sorted.end());
    const auto dup = std::adjacent_find(sorted.begin(), sorted.end());
    if (dup != sorted.end()) throw std::invalid_argument("NodeLoader: id " + std::to_string(*dup) + " is given twice");
}

NodeBatch NodeLoader::make(int epoch, int index, const std::vector<int>& order) const {
    NodeBatch b;
    b.epoch = epoch;
    b.index = index;
    const auto [lo, hi] = batch_range(ids_.size(), opt_, index);
    for (size_t k = lo; k < hi; ++k) b.seeds.push_back(ids_[size_t(order[k])]);
    Rng rng = batch_rng(opt_, epoch, index);
    if (!fanouts_.empty()) b.blocks = sample_blocks(g_, {{type_, b.seeds}}, fanouts_, rng);
    return b;
}

// ---------------------------------------------------------------- EdgeLoader
EdgeLoader::EdgeLoader(const HeteroGraph& g, int relation, std::vector<int> src, std::vector<int> dst,
                       std::vector<std::vector<int>> fanouts, EdgeLoaderOptions opt)
    : g_(g), rel_(relation), src_(std::move(src)), dst_(std::move(dst)), fanouts_(std::move(fanouts)), opt_(opt),
      queue_("EdgeLoader", src_.size(), opt_, [this](int e, int i, const std::vector<int>& o) { return make(e, i, o); }) {
    check_options("EdgeLoader", g_, src_.size(), fanouts_, opt_);
    g_.schema().check_edge_type("EdgeLoader", rel_);
    if (src_.size() != dst_.size())
        throw std::invalid_argument("EdgeLoader: " + std::to_string(src_.size()) + " sources but " +
                                    std::to_string(dst_.size()) + " destinations");
    if (opt_.negatives < 0)
        throw std::invalid_argument("EdgeLoader: negatives = " + std::to_string(opt_.negatives) +
                                    " is not allowed (0 or more per positive)");
    const Relation& rel = g_.relation(rel_);
    check_ids("EdgeLoader", src_, g_.num_nodes(rel.src_type), "src");
    check_ids("EdgeLoader", dst_, g_.num_nodes(rel.dst_type), "dst");
}

EdgeBatch EdgeLoader::make(int epoch, int index, const std::vector<int>& order) const {
    EdgeBatch b;
    b.epoch = epoch;
    b.index = index;
    b.positives.edge_type = b.negatives.edge_type = rel_;
    const auto [lo, hi] = batch_range(src_.size(), opt_, index);
    for (size_t k = lo; k < hi; ++k) {
        b.positives.src.push_back(src_[size_t(order[k])]);
        b.positives.dst.push_back(dst_[size_t(order[k])]);
    }
    Rng rng = batch_rng(opt_, epoch, index);
    const Relation& rel = g_.relation(rel_);
    const int n_src = g_.num_nodes(rel.src_type), n_dst = g_.num_nodes(rel.dst_type);
    const std::string rel_name = g_.schema().edge_type_str(rel_);
    for (size_t i = 0; i < b.positives.src.size(); ++i) {
        const int u = b.positives.src[i], v = b.positives.dst[i];
        for (int k = 0; k < opt_.negatives; ++k) {
            int nu = u, nv = -1;
            // a few draws find a non-edge in any sparse graph; past them, the candidates are listed
            for (int tries = 0; tries < 64 && nv < 0; ++tries) {
                if (opt_.mode == Negatives::uniform) nu = int(rng.below(uint64_t(n_src)));
                const int c = int(rng.below(uint64_t(n_dst)));
                if (!(nu == u && c == v) && !has_edge(g_, rel_, nu, c)) nv = c;
            }
            if (nv < 0) {
                if (opt_.mode == Negatives::uniform)
                    throw std::invalid_argument("EdgeLoader: " + rel_name +
                                                " is too dense for uniform negatives (64 draws found no non-edge)");
                std::vector<int> free;
                for (int c = 0; c < n_dst; ++c)
                    if (c != v && !has_edge(g_, rel_, u, c)) free.push_back(c);
                if (free.empty())
                    throw std::invalid_argument("EdgeLoader: source " + std::to_string(u) + " of " + rel_name +
                                                " is linked to every destination: no tail to corrupt");
                nv = free[size_t(rng.below(free.size()))];
            }
            b.negatives.src.push_back(nu);
            b.negatives.dst.push_back(nv);
        }
    }
    b.seeds = pair_seeds(g_, {b.positives, b.negatives});
    std::vector<EdgeList> exclude;
    if (opt_.exclude_positives) {
        EdgeList present{rel_, {}, {}};  // held-out positives are no edges of g: nothing to leave out
        for (size_t i = 0; i < b.positives.src.size(); ++i)
            if (has_edge(g_, rel_, b.positives.src[i], b.positives.dst[i])) {
                present.src.push_back(b.positives.src[i]);
                present.dst.push_back(b.positives.dst[i]);
            }
        if (!present.src.empty()) exclude = with_reverses(g_, {present});
    }
    if (!fanouts_.empty()) b.blocks = sample_blocks(g_, b.seeds.seeds, fanouts_, rng, exclude);
    return b;
}

}  // namespace hn::graph
