// The class-policy table: synonyms for queries, association groups for
// merging, support classes for table tops. All case-insensitive.
#include <gtest/gtest.h>

#include "semmap/core/label_policy.h"

namespace semmap {
namespace {

TEST(LabelPolicyDefaults, CupFindsMugAndCoffeeCup) {
  const LabelPolicy p = LabelPolicy::defaults();
  EXPECT_TRUE(p.matchesQuery("cup", "Mug"));
  EXPECT_TRUE(p.matchesQuery("cup", "Coffee cup"));
  EXPECT_TRUE(p.matchesQuery("cup", "Cup"));
  EXPECT_FALSE(p.matchesQuery("cup", "Table"));
  EXPECT_FALSE(p.matchesQuery("cup", "Coffeemaker"));
}

TEST(LabelPolicyDefaults, SynonymsAreOneDirectional) {
  const LabelPolicy p = LabelPolicy::defaults();
  EXPECT_TRUE(p.matchesQuery("seat", "Couch"));
  EXPECT_FALSE(p.matchesQuery("couch", "Chair")) << "a narrower term does not find the broader class";
  EXPECT_FALSE(p.matchesQuery("mug", "Cup"));
}

TEST(LabelPolicyDefaults, ALabelAlwaysFindsItself) {
  const LabelPolicy p = LabelPolicy::defaults();
  EXPECT_TRUE(p.matchesQuery("Refrigerator", "Refrigerator"));
  EXPECT_FALSE(p.matchesQuery("Refrigerator", "Oven"));
}

TEST(LabelPolicyDefaults, ChairAssociatesWithCouchButNotWithTable) {
  const LabelPolicy p = LabelPolicy::defaults();
  EXPECT_TRUE(p.canAssociate("Chair", "Couch"));
  EXPECT_TRUE(p.canAssociate("Couch", "Chair"));
  EXPECT_TRUE(p.canAssociate("Chair", "Chair"));
  EXPECT_FALSE(p.canAssociate("Chair", "Table"));
  EXPECT_TRUE(p.canAssociate("Mug", "Coffee cup"));
  EXPECT_FALSE(p.canAssociate("Mug", "Chair"));
}

TEST(LabelPolicyDefaults, UnknownLabelsAssociateOnlyWithThemselves) {
  const LabelPolicy p = LabelPolicy::defaults();
  EXPECT_TRUE(p.canAssociate("Plant", "plant"));
  EXPECT_FALSE(p.canAssociate("Plant", "Lamp"));
}

TEST(LabelPolicyDefaults, TableAndDeskAreSupportClasses) {
  const LabelPolicy p = LabelPolicy::defaults();
  EXPECT_TRUE(p.isSupportClass("Table"));
  EXPECT_TRUE(p.isSupportClass("Desk"));
  EXPECT_FALSE(p.isSupportClass("Chair"));
  EXPECT_FALSE(p.isSupportClass("Mug"));
}

TEST(LabelPolicyDefaults, ComparisonsIgnoreCaseAndSurroundingSpace) {
  const LabelPolicy p = LabelPolicy::defaults();
  EXPECT_TRUE(p.matchesQuery("CUP", "mug"));
  EXPECT_TRUE(p.matchesQuery(" Cup ", "MUG"));
  EXPECT_TRUE(p.canAssociate("chair", "COUCH"));
  EXPECT_TRUE(p.isSupportClass("table"));
  EXPECT_TRUE(p.isSupportClass("  TABLE"));
  EXPECT_EQ(LabelPolicy::normalize("  Coffee Cup\t"), "coffee cup");
}

TEST(LabelPolicy, NormalizesAsciiLettersAndSpaceOnly) {
  EXPECT_EQ(LabelPolicy::normalize("\r\n\v\f Z@[`{ \t"), "z@[`{");
  EXPECT_EQ(LabelPolicy::normalize("CAF\xC3\x89"), "caf\xC3\x89") << "UTF-8 bytes stay as they are";
  const LabelQuery q = LabelPolicy().resolveQuery("Caf\xC3\xA9");
  EXPECT_TRUE(q.matches("\tCAF\xC3\xA9\n"));
  EXPECT_FALSE(q.matches("CAF\xC3\x89")) << "no case folding beyond ASCII";
  EXPECT_FALSE(q.matches("caf\xC3\xA9x"));
}

TEST(LabelFingerprint, IsTheNormalizedLabels) {
  EXPECT_EQ(labelFingerprint(" Coffee CUP\t"), labelFingerprint("coffee cup"));
  EXPECT_EQ(labelFingerprint("coffee cup"), labelFingerprint(LabelPolicy::normalize("  Coffee Cup ")));
  EXPECT_NE(labelFingerprint("mug"), labelFingerprint("cup"));
  EXPECT_NE(labelFingerprint("mug"), labelFingerprint("mugs"));
  const LabelQuery cup = LabelPolicy::defaults().resolveQuery("cup");
  for (const char* label : {"Mug", "Coffee cup", "CUP"}) {
    EXPECT_TRUE(cup.mayMatch(labelFingerprint(label))) << label;
    EXPECT_TRUE(cup.matches(label)) << label;
  }
  EXPECT_FALSE(cup.mayMatch(labelFingerprint("Chair")));
}

TEST(LabelPolicy, AssociationGroupsAreTransitive) {
  LabelPolicy p;
  p.addAssociationGroup({"A", "B"});
  p.addAssociationGroup({"B", "C"});
  EXPECT_TRUE(p.canAssociate("A", "C"));
  EXPECT_TRUE(p.canAssociate("c", "a"));
  EXPECT_FALSE(p.canAssociate("A", "D"));
}

TEST(LabelPolicy, SupportClassCanBeCleared) {
  LabelPolicy p = LabelPolicy::defaults();
  p.setSupportClass("table", false);
  EXPECT_FALSE(p.isSupportClass("Table"));
  EXPECT_TRUE(p.isSupportClass("Desk"));
}

TEST(LabelPolicy, ValidateRejectsEmptyLabels) {
  EXPECT_TRUE(LabelPolicy::defaults().validate().ok());
  LabelPolicy empty_term;
  empty_term.addSynonyms("  ", {"Mug"});
  EXPECT_EQ(empty_term.validate().code(), StatusCode::kInvalidArgument);
  LabelPolicy empty_label;
  empty_label.addSynonyms("cup", {""});
  EXPECT_EQ(empty_label.validate().code(), StatusCode::kInvalidArgument);
  LabelPolicy empty_group;
  empty_group.addAssociationGroup({"Chair", ""});
  EXPECT_EQ(empty_group.validate().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace semmap
