#pragma once
// The checks for the failure path every test suite has. expect_input_error: `f()` throws vasculab::InputError whose
// subject is `subject` (the option, file or "FILE:LINE") and whose detail contains `part`.
#include <gtest/gtest.h>

#include <string>

#include "vasculab/common/error.h"

namespace vasculab::test {

template <class F>
void expect_input_error(F&& f, const std::string& subject, const std::string& part) {
  try {
    f();
    ADD_FAILURE() << "no InputError; expected " << subject << ": ..." << part;
  } catch (const InputError& e) {
    EXPECT_EQ(e.subject(), subject) << e.what();
    EXPECT_NE(e.detail().find(part), std::string::npos) << e.what();
  }
}

/// The subject of the InputError `f()` throws ("" when none), and its detail in `*detail`.
template <class F>
std::string input_error_subject(F&& f, std::string* detail = nullptr) {
  try {
    f();
  } catch (const InputError& e) {
    if (detail) *detail = e.detail();
    return e.subject();
  }
  return "";
}

}  // namespace vasculab::test
