// UTF-8 validity of untrusted text: TOML strings, JSON answers and protobuf
// string fields must be UTF-8, so values from flags and URLs are checked
// before they reach one. Pure; thread-safe.
#pragma once

#include <string_view>

namespace semmap::server {

// Well-formed UTF-8 (Unicode 15, table 3-7): no overlong forms, surrogates
// or code points past U+10FFFF.
bool isUtf8(std::string_view text);

}  // namespace semmap::server
