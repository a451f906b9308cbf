// autograd/module.h — what a model built from modules needs besides its parameters:
// state dicts, a summary, and one training / evaluation switch for its dropouts.
//
// A module's children are the dotted prefixes of its parameters' names (the registry
// names them so: "gat1.src.W" is the parameter W of the child "src" of the module "gat1"),
// so these work on any ParamStore, whatever built it:
//
//   auto sd = hn::state_dict(params);                 // every parameter's value, by name
//   auto enc = hn::state_dict(params, "encoder");     // the module "encoder" alone
//   hn::load_state_dict(other, sd);                   // strict: the same names and shapes
//   std::puts(hn::summary(params).c_str());           // parameters per module
//
//   hn::Mode mode;                                    // one switch for every dropout
//   hn::Dropout<float> drop(0.5, mode, rng);
//   auto y = drop.forward(x);                         // dropped while mode.training()
//   mode.eval();                                      // from here: the identity
#pragma once

#include "autograd/nn.h"

#include <map>
#include <string>
#include <vector>

namespace hn {

template <class T>
using StateDict = std::map<std::string, Mat<T>>;

// The values of the parameters named `prefix` or `prefix.*` (every parameter: ""), by name.
template <class T>
StateDict<T> state_dict(const ParamStore<T>& params, const std::string& prefix = "");

struct LoadReport {
    std::vector<std::string> missing;     // parameters of the store the dict has no value for
    std::vector<std::string> unexpected;  // names of the dict the store has no parameter of
};

// Copies the dict's values into the parameters of the same names. strict: a parameter without
// a value or a name without a parameter is refused; not strict: both are reported and the
// rest is loaded. A shape that differs is refused either way. A refusal
// (std::invalid_argument naming the first of each kind) changes nothing.
template <class T>
LoadReport load_state_dict(ParamStore<T>& params, const StateDict<T>& dict, bool strict = true);

// One line per module at `depth` (1: the top-level prefixes "gat1", "gat2"; 2: "gat1.src",
// ...), its tensors and scalars, in the order registered; then the total.
template <class T>
std::string summary(const ParamStore<T>& params, int depth = 1);

// Training or evaluation, for every module holding a reference to it.
class Mode {
public:
    void train(bool on = true) { training_ = on; }
    void eval() { training_ = false; }
    bool training() const { return training_; }

private:
    bool training_ = true;
};

// dropout(x, p) while the mode trains, the identity while it evaluates.
template <class T>
class Dropout {
public:
    Dropout(double p, const Mode& mode, Rng& rng);
    Var<T> forward(const Var<T>& x) const { return dropout(x, p_, *rng_, mode_->training()); }

private:
    double p_;
    const Mode* mode_;
    Rng* rng_;
};

extern template StateDict<float> state_dict(const ParamStore<float>&, const std::string&);
extern template StateDict<double> state_dict(const ParamStore<double>&, const std::string&);
extern template LoadReport load_state_dict(ParamStore<float>&, const StateDict<float>&, bool);
extern template LoadReport load_state_dict(ParamStore<double>&, const StateDict<double>&, bool);
extern template std::string summary(const ParamStore<float>&, int);
extern template std::string summary(const ParamStore<double>&, int);
extern template class Dropout<float>;
extern template class Dropout<double>;

}  // namespace hn
