#pragma once
// Internal to core/refine: the NLopt algorithm behind each RefineAlgorithm.
#include <nlopt.hpp>

#include "core/refine/refine.hpp"

namespace safetymap::detail {

inline nlopt::algorithm nlopt_algorithm(RefineAlgorithm algorithm) {
  switch (algorithm) {
    case RefineAlgorithm::kSlsqp:
      return nlopt::LD_SLSQP;
    case RefineAlgorithm::kMma:
      return nlopt::LD_MMA;
    case RefineAlgorithm::kCcsaq:
      return nlopt::LD_CCSAQ;
    case RefineAlgorithm::kCobyla:
      return nlopt::LN_COBYLA;
  }
  return nlopt::LD_SLSQP;
}

inline bool uses_gradient(RefineAlgorithm algorithm) {
  return algorithm != RefineAlgorithm::kCobyla;
}

}  // namespace safetymap::detail
