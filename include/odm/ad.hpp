// odm's reverse-mode autodiff: include this for the graph and every op.
#pragma once

#include "odm/ad/expression.hpp"
#include "odm/ad/graph.hpp"
#include "odm/ad/ops/broadcast.hpp"
#include "odm/ad/ops/elementwise.hpp"
#include "odm/ad/ops/gather.hpp"
#include "odm/ad/ops/gaussian.hpp"
#include "odm/ad/ops/layer_norm.hpp"
#include "odm/ad/ops/matmul.hpp"
#include "odm/ad/ops/mse.hpp"
#include "odm/ad/ops/reduce.hpp"
#include "odm/ad/ops/shape.hpp"
#include "odm/ad/ops/softmax.hpp"
#include "odm/ad/ops/transcendental.hpp"
#include "odm/ad/slot.hpp"
#include "odm/ad/var.hpp"
