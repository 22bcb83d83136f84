// odm's header-only core in one include, as Eigen's <Eigen/Dense>: the autodiff graph and every
// op, the kernels and the thread pool, the layers, the optimizers and schedules, checkpoints.
// The environments (odm/env/...) and reinforcement learning (odm/rl/...) are included on their
// own, as their own layers above this one.
#pragma once

#include "odm/core/arena.hpp"
#include "odm/core/eigen.hpp"
#include "odm/core/error.hpp"
#include "odm/core/thread_pool.hpp"
#include "odm/kernels/gemm.hpp"
#include "odm/kernels/threads.hpp"
#include "odm/ad.hpp"
#include "odm/ad/gradient_check.hpp"
#include "odm/nn/attention.hpp"
#include "odm/nn/embedding.hpp"
#include "odm/nn/init.hpp"
#include "odm/nn/layer_norm.hpp"
#include "odm/nn/linear.hpp"
#include "odm/nn/mlp.hpp"
#include "odm/nn/module.hpp"
#include "odm/nn/parameters.hpp"
#include "odm/nn/transformer.hpp"
#include "odm/optim/adam.hpp"
#include "odm/optim/clip.hpp"
#include "odm/optim/schedule.hpp"
#include "odm/io/checkpoint.hpp"
#include "odm/io/safetensors.hpp"
