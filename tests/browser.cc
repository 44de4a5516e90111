#include "tests/browser.h"

#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <memory>

#include "absl/status/status.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "tests/subprocess.h"

namespace visforce::testing {
namespace {

constexpr char kChromium[] = "/usr/bin/chromium";

// One chromium run; its stdout and stderr.
absl::StatusOr<std::pair<std::string, std::string>> RunChromium(
    const std::vector<std::string>& extra, const std::string& url) {
  const std::string profile = absl::StrCat(
      std::filesystem::temp_directory_path().string(), "/visforce_chromium_",
      getpid());
  std::vector<std::string> argv = {
      kChromium, "--headless=new", "--no-sandbox", "--disable-gpu",
      "--no-first-run", "--disable-extensions", "--hide-scrollbars",
      absl::StrCat("--user-data-dir=", profile), "--enable-logging=stderr",
      "--v=0"};
  argv.insert(argv.end(), extra.begin(), extra.end());
  argv.push_back(url);
  absl::StatusOr<std::unique_ptr<Subprocess>> p = Subprocess::Start(argv);
  if (!p.ok()) return p.status();
  absl::StatusOr<int> status = (*p)->Wait(absl::Seconds(60));
  std::error_code ec;
  if (!status.ok()) {
    std::filesystem::remove_all(profile, ec);
    return status.status();
  }
  std::filesystem::remove_all(profile, ec);
  if (!WIFEXITED(*status) || WEXITSTATUS(*status) != 0) {
    return absl::InternalError(absl::StrCat("chromium exited with status ",
                                            *status, ": ", (*p)->Stderr()));
  }
  return std::pair{(*p)->Stdout(), (*p)->Stderr()};
}

}  // namespace

absl::StatusOr<RenderedPage> RenderInChromium(
    const std::string& html_path, const std::string& screenshot_path) {
  if (access(kChromium, X_OK) != 0) {
    return absl::UnavailableError(
        absl::StrCat(kChromium, " is not installed; run scripts/setup"));
  }
  const std::string url =
      absl::StrCat("file://", std::filesystem::absolute(html_path).string());
  RenderedPage page;
  absl::StatusOr<std::pair<std::string, std::string>> dom =
      RunChromium({"--dump-dom"}, url);
  if (!dom.ok()) return dom.status();
  page.dom = dom->first;
  for (absl::string_view line : absl::StrSplit(dom->second, '\n')) {
    if (absl::StrContains(line, ":CONSOLE")) page.console.emplace_back(line);
  }
  if (!screenshot_path.empty()) {
    absl::StatusOr<std::pair<std::string, std::string>> shot = RunChromium(
        {"--window-size=1000,3600", absl::StrCat("--screenshot=", screenshot_path)},
        url);
    if (!shot.ok()) return shot.status();
    for (absl::string_view line : absl::StrSplit(shot->second, '\n')) {
      if (absl::StrContains(line, ":CONSOLE")) page.console.emplace_back(line);
    }
    if (!std::filesystem::exists(screenshot_path)) {
      return absl::InternalError(
          absl::StrCat("chromium wrote no screenshot to ", screenshot_path));
    }
    page.screenshot_path = screenshot_path;
  }
  return page;
}

int CountIn(const std::string& text, const std::string& needle, size_t from,
            size_t to) {
  int n = 0;
  for (size_t p = text.find(needle, from); p != std::string::npos && p < to;
       p = text.find(needle, p + 1)) {
    ++n;
  }
  return n;
}

std::string ElementText(const std::string& dom, const std::string& open_tag_prefix,
                        const std::string& close_tag) {
  const size_t begin = dom.find(open_tag_prefix);
  if (begin == std::string::npos) return "";
  const size_t end = dom.find(close_tag, begin);
  return dom.substr(begin, end == std::string::npos ? std::string::npos
                                                    : end + close_tag.size() - begin);
}

}  // namespace visforce::testing
