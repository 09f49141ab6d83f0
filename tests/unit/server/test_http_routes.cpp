// The HTTP API's request targets: %-decoding and the text rules that keep
// the HTTP API's answers the same as gRPC's (protobuf strings are UTF-8).
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <string>

#include "http_routes.h"
#include "utf8.h"

namespace semmap::server {
namespace {

using ::testing::HasSubstr;

TEST(ParseTarget, DecodesPathAndRepeatedParameters) {
  auto t = parseTarget("/v1/maps/default/objects?label=Coffee+cup&label=K%C3%BCche&limit=%33&flag");
  ASSERT_TRUE(t.ok()) << t.status();
  EXPECT_EQ(t->path, "/v1/maps/default/objects");
  EXPECT_EQ(t->params.at("label"), (std::vector<std::string>{"Coffee cup", "K\xC3\xBC" "che"}));
  EXPECT_EQ(t->params.at("limit"), std::vector<std::string>{"3"});
  EXPECT_EQ(t->params.at("flag"), std::vector<std::string>{""});
}

TEST(ParseTarget, RefusesTextThatIsNotUtf8) {
  // Found by tests/fuzz (http_query): %FF decoded to a byte that protobuf
  // dropped from JSON answers ("unknown query parameter ''") and that gRPC
  // would have refused; a label of it silently matched nothing.
  for (const std::string target : {"/v1/maps/default/objects?%FF=1", "/v1/maps/default/objects?label=%FF",
                                   "/v1/maps/%C3%28", "/v1/maps/default/objects?label=%ED%A0%80"}) {
    auto t = parseTarget(target);
    EXPECT_EQ(t.status().code(), StatusCode::kInvalidArgument) << target;
    EXPECT_THAT(t.status().message(), HasSubstr("is not UTF-8 text once its %-escapes are decoded")) << target;
    EXPECT_TRUE(isUtf8(t.status().message())) << target;
  }
  auto raw = parseTarget("/v1/maps/default/objects?label=\xFF");
  EXPECT_EQ(raw.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(raw.status().message(), HasSubstr("the request target is not UTF-8 text"));
}

TEST(ParseTarget, RefusesMalformedEscapes) {
  for (const std::string target : {"/v1/maps?x=%4", "/v1/maps?x=%G1", "/v1/maps%"}) {
    EXPECT_THAT(parseTarget(target).status().message(), HasSubstr("malformed %-escape")) << target;
  }
}

TEST(IsUtf8, FollowsTheUnicodeTable) {
  EXPECT_TRUE(isUtf8(""));
  EXPECT_TRUE(isUtf8("plain ASCII"));
  EXPECT_TRUE(isUtf8("K\xC3\xBC" "che \xE2\x82\xAC \xF0\x9F\x8D\xB5"));  // 2-, 3- and 4-byte forms
  EXPECT_TRUE(isUtf8("\xF4\x8F\xBF\xBF"));                                // U+10FFFF
  EXPECT_FALSE(isUtf8("\xFF"));
  EXPECT_FALSE(isUtf8("\xC0\xAF"));              // overlong '/'
  EXPECT_FALSE(isUtf8("\xE0\x80\xAF"));          // overlong, 3 bytes
  EXPECT_FALSE(isUtf8("\xED\xA0\x80"));          // a surrogate
  EXPECT_FALSE(isUtf8("\xF4\x90\x80\x80"));      // past U+10FFFF
  EXPECT_FALSE(isUtf8("\xE2\x82"));              // cut short
  EXPECT_FALSE(isUtf8("\x80"));                  // a continuation byte alone
}

}  // namespace
}  // namespace semmap::server
