#include "mt/talker/sentences.h"

#include <gtest/gtest.h>

#include <set>
#include <sstream>

namespace mt::talker {
namespace {

class SentenceTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    auto w = WordList::load();
    ASSERT_TRUE(w.ok()) << w.error().to_string();
    words_ = std::move(w).value();
  }
  static std::shared_ptr<const WordList> words_;
};
std::shared_ptr<const WordList> SentenceTest::words_;

int word_count(const std::string& s) {
  std::istringstream in(s);
  std::string w;
  int n = 0;
  while (in >> w) ++n;
  return n;
}

TEST_F(SentenceTest, WordListIsFilteredToLowercaseWords) {
  EXPECT_GT(words_->size(), 20000u);
  for (const auto* cls : {&words_->nouns(), &words_->plurals(), &words_->adjectives(),
                          &words_->adverbs(), &words_->gerunds(), &words_->past()}) {
    ASSERT_FALSE(cls->empty());
    for (const std::string& w : *cls) {
      ASSERT_GE(w.size(), 3u);
      ASSERT_LE(w.size(), 10u);
      for (char c : w) ASSERT_TRUE(c >= 'a' && c <= 'z') << w;
    }
  }
}

TEST_F(SentenceTest, SameSeedGivesSameSentences) {
  SentenceGenerator a(42, Split::kTrain, words_), b(42, Split::kTrain, words_);
  SentenceGenerator c(43, Split::kTrain, words_);
  int differ = 0;
  for (int i = 0; i < 200; ++i) {
    const std::string s = a.next();
    EXPECT_EQ(s, b.next());
    differ += s != c.next() ? 1 : 0;
  }
  EXPECT_GT(differ, 190);
}

TEST_F(SentenceTest, SentencesHave4To14WordsAndPunctuation) {
  SentenceGenerator sut(7, Split::kVal, words_);
  std::set<std::string> distinct;
  for (int i = 0; i < 1000; ++i) {
    const std::string s = sut.next();
    const int n = word_count(s);
    EXPECT_GE(n, 4) << s;
    EXPECT_LE(n, 14) << s;
    ASSERT_FALSE(s.empty());
    EXPECT_TRUE(s.back() == '.' || s.back() == '?') << s;
    EXPECT_TRUE(s[0] >= 'A' && s[0] <= 'Z') << s;
    distinct.insert(s);
  }
  EXPECT_GT(distinct.size(), 990u);
}

TEST_F(SentenceTest, SplitsAreDisjoint) {
  std::set<std::string> by_split[3];
  const Split splits[3] = {Split::kTrain, Split::kVal, Split::kTest};
  for (int k = 0; k < 3; ++k) {
    // The same seed for every split: disjointness must not depend on seeds.
    SentenceGenerator sut(1234, splits[k], words_);
    for (int i = 0; i < 2000; ++i) {
      const std::string s = sut.next();
      EXPECT_EQ(sentence_split(s), splits[k]) << s;
      by_split[k].insert(s);
    }
  }
  for (int a = 0; a < 3; ++a) {
    for (int b = a + 1; b < 3; ++b) {
      for (const std::string& s : by_split[a]) EXPECT_FALSE(by_split[b].count(s)) << s;
    }
  }
}

TEST(SentenceGeneratorCreate, MissingWordListNamesThePath) {
  SentenceOptions options;
  options.word_list_path = "/nonexistent/words.txt";
  const auto sut = SentenceGenerator::create(1, Split::kTrain, options);
  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kNotFound);
  EXPECT_NE(sut.error().message().find("/nonexistent/words.txt"), std::string::npos);
}

TEST(SentenceGeneratorCreate, DefaultWordListWorks) {
  auto sut = SentenceGenerator::create(1, Split::kTest);
  ASSERT_TRUE(sut.ok()) << sut.error().to_string();
  EXPECT_EQ(sentence_split(sut->next()), Split::kTest);
}

TEST(SplitName, RoundTrips) {
  for (Split s : {Split::kTrain, Split::kVal, Split::kTest}) {
    auto sut = parse_split(split_name(s));
    ASSERT_TRUE(sut.ok());
    EXPECT_EQ(*sut, s);
  }
  EXPECT_FALSE(parse_split("training").ok());
}

}  // namespace
}  // namespace mt::talker
