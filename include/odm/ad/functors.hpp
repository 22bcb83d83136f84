// Vectorized selections for adjoints. Eigen 3.4 evaluates comparisons and select() one scalar at a
// time (scalar_cmp_op has no packet path), which made relu's backward the slowest pass of an MLP.
// These functors do the same selections with packet compares and bit masks, and, being masks,
// never let a NaN in an unselected lane through (NaN * 0 would).
#pragma once

#include "odm/core/eigen.hpp"

namespace odm::ad::fn {

namespace ei = Eigen::internal;

// g where c > 0, else 0 (relu's backward; kept entries of a 0/1 weight mask).
template <class S>
struct where_positive {
  S operator()(const S& g, const S& c) const { return c > S(0) ? g : S(0); }
  template <class P>
  P packetOp(const P& g, const P& c) const {
    return ei::pand(g, ei::pcmp_lt(ei::pzero(c), c));
  }
};

// g where lo <= a <= hi, else 0 (clamp's backward, inclusive as PyTorch).
template <class S>
struct where_between {
  S lo, hi;
  S operator()(const S& g, const S& a) const { return (a >= lo && a <= hi) ? g : S(0); }
  template <class P>
  P packetOp(const P& g, const P& a) const {
    return ei::pand(g, ei::pand(ei::pcmp_le(ei::pset1<P>(lo), a), ei::pcmp_le(a, ei::pset1<P>(hi))));
  }
};

// min(a, b)'s adjoint share for a, from d = a - b: g if d < 0, g/2 if d == 0, else 0.
// max's share is the same function of d = b - a.
template <class S>
struct smaller_share {
  S operator()(const S& g, const S& d) const {
    return d < S(0) ? g : (d == S(0) ? S(0.5) * g : S(0));
  }
  template <class P>
  P packetOp(const P& g, const P& d) const {
    const P zero = ei::pzero(d);
    return ei::por(ei::pand(g, ei::pcmp_lt(d, zero)),
                   ei::pand(ei::pmul(ei::pset1<P>(S(0.5)), g), ei::pcmp_eq(d, zero)));
  }
};

}  // namespace odm::ad::fn

namespace Eigen::internal {
template <class S>
struct functor_traits<odm::ad::fn::where_positive<S>> {
  enum { Cost = 2 * NumTraits<S>::AddCost, PacketAccess = packet_traits<S>::HasCmp };
};
template <class S>
struct functor_traits<odm::ad::fn::where_between<S>> {
  enum { Cost = 3 * NumTraits<S>::AddCost, PacketAccess = packet_traits<S>::HasCmp };
};
template <class S>
struct functor_traits<odm::ad::fn::smaller_share<S>> {
  enum { Cost = 5 * NumTraits<S>::AddCost, PacketAccess = packet_traits<S>::HasCmp };
};
}  // namespace Eigen::internal
