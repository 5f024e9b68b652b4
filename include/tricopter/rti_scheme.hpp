// The order of the real-time iteration's two phases in the flight loop
// (tricopter/flight_loop.hpp), and its names in scenario files and on command
// lines: "prepare_then_feedback", "feedback_first".
#pragma once

#include <cstring>

namespace tricopter {

enum class RtiScheme {
  kPrepareThenFeedback,  // on a measurement: prepare every solver, then feed back
  kFeedbackFirst,        // on a measurement: feed back only; prepare after the command left
};

inline const char* to_string(RtiScheme s) {
  return s == RtiScheme::kFeedbackFirst ? "feedback_first" : "prepare_then_feedback";
}

// false (and `out` unchanged) for an unknown name.
inline bool parse_rti_scheme(const char* name, RtiScheme* out) {
  for (RtiScheme s : {RtiScheme::kPrepareThenFeedback, RtiScheme::kFeedbackFirst}) {
    if (std::strcmp(name, to_string(s)) == 0) {
      *out = s;
      return true;
    }
  }
  return false;
}

}  // namespace tricopter
