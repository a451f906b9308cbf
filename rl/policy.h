// rl/policy.h — what every policy (HetNet, CommNet, IC3Net) hands the
// trainer: its recurrent memory between steps and one step's outputs.
#pragma once

#include "autograd/nn.h"

#include <vector>

namespace hn::rl {

// Recurrent state, as Vars on the step's tape. HetNet: one LSTMState per
// class, (B*n_c, H). CommNet / IC3Net: one shared LSTMState over all agents
// (class-major rows) in lstm[0], and IC3Net's last gate actions in gates.
struct PolicyMemory {
    std::vector<LSTMState<float>> lstm;
    std::vector<float> gates;  // IC3Net: (sum_c B*n_c), 1 = the agent communicates
};

struct PolicyOutput {
    std::vector<Var<float>> log_probs;  // per class: (B*n_c, n_actions_c)
    std::vector<Var<float>> values;     // HetNet: see rl/hetnet.h's critic table; CommNet: per class (B*n_c, 1)
    Var<float> gate_log_probs;          // IC3Net only: (sum_c B*n_c, 2), class-major rows
};

}  // namespace hn::rl
