// libct's one small error hierarchy. The library throws; apps/ turn an error into a message and a non-zero exit.
//   InputError      — a file or its content is wrong (truncated, mis-sized, wrong dtype, NaN, garbage)
//   ParameterError  — a parameter is out of range or inconsistent (negative d, L < d, box size 0, ...)
//   ResourceError   — the machine cannot do it (out of memory, cannot write the output folder, ...)
// Every message names the culprit: the file, or the parameter, with the expected and the found value.
#pragma once
#include <stdexcept>
#include <string>

namespace ct {

struct Error : std::runtime_error {
  using std::runtime_error::runtime_error;
};
struct InputError : Error {
  using Error::Error;
};
struct ParameterError : Error {
  using Error::Error;
};
struct ResourceError : Error {
  using Error::Error;
};

}  // namespace ct
